"""The localiser's pipeline: frames in, a solved chain out.

frames → detections → triplets → P3P links (camchain.vision, per camera) → consensus
start, robust between-factor solve, outlier loop, sheath fallback (camchain.graph) →
[each span's bend from its sheath, `LocaliserConfig.sheath_spans`] → per-LED refinement
(camchain.graph.bundle) → `Localisation`, with the localiser's own
reason for every unused link. Nothing here knows whether the frames were rendered or
recorded.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from camchain import constants
from camchain.errors import CamchainError, ConfigError
from camchain.frames import Frame
from camchain.graph.bundle import LedObservation, refine_with_leds
from camchain.graph.mirror import MirrorRoot, resolve_mirrors
from camchain.graph.outliers import solve_rejecting_outliers
from camchain.graph.solve import ChainEstimate, ExtraFactors, Link
from camchain.graph.tether_prior import CURVATURE_LENGTH_M, CURVATURE_RMS_PER_M, bend_sigma_for_span
from camchain.graph.visibility import diagnose_unseen
from camchain.partial_views import PartialViews, find_partial_views
from camchain.spec import ChainSpec
from camchain.verdicts import (  # noqa: F401 (re-exported)
    INCONSISTENT_LINK_CHI2,
    MAX_SECOND_OPINIONS,
    REACH_SLACK_M,
    first_contradiction,
    flag_beyond_reach,
    flag_inconsistent,
    second_opinion_holds,
)
from camchain.vision.detect import DetectorConfig, FrameDetections
from camchain.vision.observe import CameraObservation, observe_camera, observe_detections, other_roots
from camchain.vision.pnp import PnpSolution
from camchain.vision.sheath import fit_sheath
from camchain.vision.sheath_span import fit_span
from camchain.vision.triplets import Triplet, TripletConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LocaliserConfig:
    """How the localiser works; the defaults are the measured best (see the README)."""

    detector: DetectorConfig = field(default_factory=DetectorConfig)
    triplets: TripletConfig = field(default_factory=TripletConfig)
    robust: bool = True
    joint_leds: bool = True  # refine with one reprojection factor per LED (camchain.graph.bundle)
    sheath_fallback: bool = True  # place the next node from the yellow sheath at corners
    # σ of the tether's smooth-bend prior between consecutive nodes (rad per span; None
    # = off; camchain.graph.tether_prior). "physics" (the default): from the tether's
    # bending, σ = κ_rms·s²/(6ℓ) for span s (`bend_sigma_for_span`; 0.33° at 1 m with
    # κ_rms = 0.12 /m and ℓ = 3.5 m); a number: that σ for one span. Across a missing
    # node the σ grows as the span squared. Beyond 5σ the loss is linear (Huber), so a
    # real kink is not forced straight. (Until 0.1 the default was a fixed 1°, chosen on
    # the s-curve: 3× pessimistic on random shapes, mean robot NEES 0.75.)
    bend_sigma_rad: float | str | None = "physics"
    curvature_rms_per_m: float = CURVATURE_RMS_PER_M
    curvature_length_m: float = CURVATURE_LENGTH_M
    reach_slack: float = 0.10  # allowed range: k·spacing·(1 + slack) + 0.2 m
    # The tightest bend the tether takes between nodes (1/m): with it, node k ahead is no
    # nearer than the chord (2/κ)·sin(κ·k·s/2) of an arc of that curvature.
    max_curvature_per_m: float = 0.6
    # Use the LEDs of nodes seen without a whole triplet, matched where the refined
    # chain predicts them (camchain.partial_views): one dead or hidden LED no longer
    # drops a node.
    partial_views: bool = True
    # Measure every span's bend from its own camera's view of the yellow sheath
    # (camchain.vision.sheath_span), a between-factor beside the smooth-bend prior in the
    # per-LED refinement. Off: on the tuning shapes it changed nothing measurable (the
    # sheath is seen end-on, its end tangent only to 1–20°; README, "The sheath on every span").
    sheath_spans: bool = False
    # Test each triplet's other physical P3P roots (a face-on triangle seen obliquely has
    # a mirror root that fits its pixels alike) in the joint refinement: follow one the
    # data prefer, widen the σ where they cannot tell (camchain.graph.mirror).
    mirror_roots: bool = True

    def span_bend_sigma_rad(self, spacing_m: float) -> float | None:
        """The smooth-bend prior's σ for one span of ``spacing_m`` (None: no prior)."""
        if self.bend_sigma_rad == "physics":
            return bend_sigma_for_span(spacing_m, self.curvature_rms_per_m, self.curvature_length_m)
        return None if self.bend_sigma_rad is None else float(self.bend_sigma_rad)

    def __post_init__(self) -> None:
        bend = self.bend_sigma_rad
        if isinstance(bend, str):
            if bend != "physics":
                raise ConfigError(f"bend_sigma_rad must be 'physics', a σ > 0 in rad or None (no prior), got {bend!r}")
        elif bend is not None and not (np.isfinite(bend) and bend > 0):
            raise ConfigError(f"bend_sigma_rad must be > 0 (or None: no prior), got {bend}")
        for name in ("curvature_rms_per_m", "curvature_length_m"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be > 0, got {value}")
        if not (np.isfinite(self.reach_slack) and 0 <= self.reach_slack <= 1):
            raise ConfigError(f"reach_slack must be in [0, 1], got {self.reach_slack}")
        if not (np.isfinite(self.max_curvature_per_m) and self.max_curvature_per_m > 0):
            raise ConfigError(f"max_curvature_per_m must be > 0, got {self.max_curvature_per_m}")


@dataclass
class LinkReport:
    """One candidate link: camera of node ``from_id`` looking for node ``to_id``."""

    from_id: int
    to_id: int
    leds_detected: int = 0
    candidates: int = 0  # triplets whose colour code read as this node
    partial: bool = False  # no triplet: LEDs matched where the chain predicts them
    used: bool = False
    reason: str = ""
    solution: PnpSolution | None = None


@dataclass
class Localisation:
    """Everything the localiser produced for one set of frames."""

    estimate: ChainEstimate
    links: list[LinkReport]
    detections: dict[int, FrameDetections]
    triplets: dict[int, list[Triplet]]
    failed_frames: dict[int, str]
    timings_s: dict[str, float]
    # What the final estimate was solved from (the Cramér–Rao bound, camchain.graph.bound,
    # rebuilds the same graph at the true poses): the LED pixels kept by the joint
    # refinement and the sheath-only relative poses.
    led_observations: list[LedObservation] = field(default_factory=list)
    pose_links: list[Link] = field(default_factory=list)


def candidate_pairs(chain: ChainSpec, camera_id: int) -> list[int]:
    """Node ids camera ``camera_id`` looks for: the next VIEWS_AHEAD that exist."""
    return [j for j in range(camera_id + 1, camera_id + constants.VIEWS_AHEAD + 1) if j < chain.node_count]


def localise(
    frames: list[Frame],
    chain: ChainSpec,
    config: LocaliserConfig | None = None,
    *,
    progress: bool = False,
    extra_factors: ExtraFactors | None = None,
    detections: dict[int, FrameDetections] | None = None,
) -> Localisation:
    """Localise every node of ``chain`` that the frames connect to the base.

    ``detections``: camera node id -> its blobs, for cameras that sent detections
    instead of a frame (the bus message, `camchain.vision.decode_detections`, detected
    on the node); they have no image, so no sheath fit.

    A frame the localiser cannot use (a `CamchainError` from detection: a bad image) is
    recorded in ``failed_frames`` and its links reported as unused; the sequence goes
    on. Any other exception is a bug and propagates. ``extra_factors`` adds factors of
    the caller's (aiding sensors) to every solve: see `camchain.graph.solve.ExtraFactors`.
    """
    cfg = config or LocaliserConfig()
    timings = {"detect": 0.0, "pnp": 0.0, "solve": 0.0}
    by_node = {f.node_id: f for f in frames}
    reports: dict[tuple[int, int], LinkReport] = {}
    observations, failed = _observe_all(chain, by_node, cfg, reports, timings, progress, detections or {})
    links = _links_from(observations, reports)
    t0 = time.perf_counter()
    # The reports as the solve finds them (it sets only their reasons and use; the P3P
    # solutions are shared, never changed): where a second solve starts from.
    fresh = {key: dataclasses.replace(r) for key, r in reports.items()}
    solved = _solve_all(chain, links, observations, by_node, reports, cfg, extra_factors, timings)
    # A second opinion where the chain contradicts a link it kept (`verdicts.second_opinion_holds`).
    banned: dict[tuple[int, int], float] = {}
    while len(banned) < MAX_SECOND_OPINIONS and (culprit := first_contradiction(solved[0], reports)) is not None:
        banned[culprit[0]] = culprit[1]
        trial_reports = {key: dataclasses.replace(r) for key, r in fresh.items()}
        trial = _solve_all(chain, [ln for ln in links if (ln.from_id, ln.to_id) not in banned], observations,
                           by_node, trial_reports, cfg, extra_factors, timings, set(banned))
        if not second_opinion_holds(solved[0], reports, trial[0], trial_reports, culprit[0]):
            break
        log.info("link %d->%d contradicted the chain (χ² = %.0f): solved again without it, the chain agrees "
                 "with its other links", *culprit[0], culprit[1])
        for key, chi2 in banned.items():
            trial_reports[key].reason = (f"rejected: the chain solved without it agrees with its other links (it "
                                         f"contradicted the first solve, χ² = {chi2:.0f})")
        solved, reports = trial, trial_reports
    estimate, leds_used, pose_links = solved
    timings["solve"] += time.perf_counter() - t0
    flag_inconsistent(estimate, reports)
    flag_beyond_reach(chain, estimate)
    detections = {cam_id: obs.detections for cam_id, obs in observations.items()}
    triplets = {cam_id: obs.triplets for cam_id, obs in observations.items()}
    return Localisation(estimate, list(reports.values()), detections, triplets, failed, timings, leds_used,
                        pose_links)


def _solve_all(
    chain: ChainSpec,
    links: list[Link],
    observations: dict[int, CameraObservation],
    by_node: dict[int, Frame],
    reports: dict[tuple[int, int], LinkReport],
    cfg: LocaliserConfig,
    extra: ExtraFactors | None,
    timings: dict[str, float],
    banned: set[tuple[int, int]] | None = None,
) -> tuple[ChainEstimate, list[LedObservation], list[Link]]:
    """From the links to the finished reports: coarse solve and outlier loop, sheath
    fallback, per-LED refinement (without the pixels of ``banned`` links). Returns the
    estimate, the LEDs it kept and the pose-only links."""
    estimate, rejected = _solve(chain, links, cfg, extra)
    for key, why in rejected.items():
        reports[key].reason = why if isinstance(why, str) else f"rejected: inconsistent with the chain (χ² = {why:.0f})"
    sheath_links: list[Link] = []
    leds_used: list[LedObservation] = []
    if cfg.sheath_fallback:
        t_sheath = time.perf_counter()
        estimate, sheath_links = _sheath_fallback(chain, estimate, links, by_node, reports, rejected, cfg, extra)
        timings["sheath"] = timings.get("sheath", 0.0) + time.perf_counter() - t_sheath  # also in "solve"
    pose_links = list(sheath_links)
    if cfg.sheath_spans and cfg.joint_leds:
        t_spans = time.perf_counter()
        pose_links += sheath_span_links(chain, estimate, by_node, sheath_links, cfg)
        timings["sheath_spans"] = timings.get("sheath_spans", 0.0) + time.perf_counter() - t_spans
    if cfg.joint_leds and estimate.world_from_node:
        seen = {cam: dataclasses.replace(obs, triplets=[t for t in obs.triplets if (cam, t.node_id) not in banned])
                for cam, obs in observations.items()} if banned else observations
        estimate, leds_used = _refine(chain, estimate, seen, pose_links, reports, rejected, cfg, extra)
        if cfg.partial_views:
            estimate, leds_used = _refine_with_partial_views(
                chain, (estimate, leds_used), seen, by_node, pose_links, reports, rejected, cfg, extra
            )
    _finish_reports(chain, estimate, sheath_links, reports, observations, by_node)
    return estimate, leds_used, pose_links


def _observe_all(
    chain: ChainSpec,
    by_node: dict[int, Frame],
    cfg: LocaliserConfig,
    reports: dict[tuple[int, int], LinkReport],
    timings: dict[str, float],
    progress: bool,
    detections: dict[int, FrameDetections],
) -> tuple[dict[int, CameraObservation], dict[int, str]]:
    """Every camera's observation; a report per candidate link; the frames that failed."""
    observations: dict[int, CameraObservation] = {}
    failed: dict[int, str] = {}
    iterator = chain.camera_ids()
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="localise", unit="view", leave=False)
    for cam_id in iterator:
        for j in candidate_pairs(chain, cam_id):
            reports[(cam_id, j)] = LinkReport(cam_id, j)
        frame = by_node.get(cam_id)
        if frame is None and cam_id in detections:
            obs = observe_detections(detections[cam_id], chain.camera, chain, cam_id, triplets=cfg.triplets,
                                     reach_slack=cfg.reach_slack, max_curvature_per_m=cfg.max_curvature_per_m)
            timings["pnp"] += obs.timings_s["pnp"]
            observations[cam_id] = obs
            continue
        if frame is None:
            failed[cam_id] = "no frame"
            for j in candidate_pairs(chain, cam_id):
                reports[(cam_id, j)].reason = "no frame from this camera"
            continue
        try:
            obs = observe_camera(
                frame, chain, cam_id, detector=cfg.detector, triplets=cfg.triplets,
                reach_slack=cfg.reach_slack, max_curvature_per_m=cfg.max_curvature_per_m,
            )
        except CamchainError as exc:  # a bad frame does not kill the sequence; a bug does
            log.warning("frame of node %d failed: %s", cam_id, exc)
            failed[cam_id] = str(exc)
            for j in candidate_pairs(chain, cam_id):
                reports[(cam_id, j)].reason = f"frame failed: {exc}"
            continue
        for key in ("detect", "pnp"):
            timings[key] += obs.timings_s[key]
        observations[cam_id] = obs
    return observations, failed


def _links_from(observations: dict[int, CameraObservation], reports: dict[tuple[int, int], LinkReport]) -> list[Link]:
    """One relative-pose link per chosen triplet; the P3P failures noted in the reports."""
    links: list[Link] = []
    for cam_id, obs in observations.items():
        for j, count in obs.candidates.items():
            if (cam_id, j) in reports:
                reports[(cam_id, j)].candidates = count
        for j, why in obs.notes.items():
            reports[(cam_id, j)].reason = why
        for trip in obs.triplets:
            report = reports[(cam_id, trip.node_id)]
            report.leds_detected = 3
            report.solution = obs.solutions[trip.node_id]
            report.reason = "ambiguous (competing triplets; best used)" if trip.competitors else ""
            links.append(
                Link(cam_id, trip.node_id, report.solution.node_i_from_node_j, report.solution.covariance,
                     report.solution.alternatives, ambiguous=bool(trip.competitors))
            )
    return links


def _solve(
    chain: ChainSpec, links: list[Link], cfg: LocaliserConfig, extra: ExtraFactors | None,
    no_bend_prior: set[tuple[int, int]] | None = None,
) -> tuple[ChainEstimate, dict[tuple[int, int], float | str]]:
    return solve_rejecting_outliers(
        chain, links, robust=cfg.robust, bend_sigma_rad=cfg.span_bend_sigma_rad(chain.spacing_m),
        no_bend_prior=no_bend_prior,
        extra_factors=extra,
    )


def _sheath_fallback(
    chain: ChainSpec,
    estimate: ChainEstimate,
    links: list[Link],
    by_node: dict[int, Frame],
    reports: dict[tuple[int, int], LinkReport],
    rejected: dict[tuple[int, int], float | str],
    cfg: LocaliserConfig,
    extra: ExtraFactors | None,
) -> tuple[ChainEstimate, list[Link]]:
    """Where the chain ends before the robot, place the next node from the yellow
    sheath and solve again, until no camera at the chain's end can (no even-bend prior
    across a sheath span)."""
    sheath_links: list[Link] = []
    while True:
        link = _sheath_link(chain, estimate, by_node, reports, {ln.from_id for ln in sheath_links})
        if link is None:
            return estimate, sheath_links
        sheath_links.append(link)
        estimate, more = _solve(chain, links + sheath_links, cfg, extra, {(ln.from_id, ln.to_id) for ln in sheath_links})
        rejected.update(more)


def _refine(
    chain: ChainSpec,
    estimate: ChainEstimate,
    observations: dict[int, CameraObservation],
    sheath_links: list[Link],
    reports: dict[tuple[int, int], LinkReport],
    rejected: dict[tuple[int, int], float | str],
    cfg: LocaliserConfig,
    extra: ExtraFactors | None,
    partial: PartialViews | None = None,
) -> tuple[ChainEstimate, list[LedObservation]]:
    """The joint per-LED refinement (with the ``partial`` views found by prediction, if
    any); readmits links whose pixels agree with it. Returns it and the LEDs it kept."""
    leds = [
        LedObservation(cam_id, trip.node_id, k, trip.uv_px[k], float(trip.sigma_px[k]))
        for cam_id, obs in observations.items()
        for trip in obs.triplets  # every chosen triplet: pixels carry no P3P ambiguity
        for k in range(3)
    ]
    if partial is not None:
        leds += partial.observations
        estimate = dataclasses.replace(
            estimate, world_from_node={**estimate.world_from_node, **partial.initial_world_from_node},
            status={**estimate.status, **{n: "localised (partial LEDs)" for n in partial.initial_world_from_node}},
        )
    estimate, led_rejected = refine_with_leds(
        chain, estimate, leds, chain.camera, robust=cfg.robust, bend_sigma_rad=cfg.span_bend_sigma_rad(chain.spacing_m),
        pose_links=sheath_links, extra_factors=extra, suspects=set(rejected),
    )
    for key in rejected:
        if key not in led_rejected and key in estimate.link_chi2:
            reports[key].reason = ""  # readmitted: its pixels agree with the refined chain
    for key, chi2 in led_rejected.items():
        reports[key].reason = f"rejected: its LEDs disagree with the chain (χ² = {chi2:.0f})"
    in_graph = estimate.world_from_node
    kept = [o for o in leds if (o.cam_id, o.node_id) not in led_rejected and o.cam_id in in_graph
            and o.node_id in in_graph]
    if cfg.mirror_roots:
        estimate = _test_mirror_roots(chain, estimate, observations, kept, sheath_links, cfg, extra, reports)
    return estimate, kept


def _test_mirror_roots(
    chain: ChainSpec, estimate: ChainEstimate, observations: dict[int, CameraObservation],
    kept: list[LedObservation], pose_links: list[Link], cfg: LocaliserConfig, extra: ExtraFactors | None,
    reports: dict[tuple[int, int], LinkReport],
) -> ChainEstimate:
    """The refined chain tested against the other P3P roots of its triplets
    (`camchain.graph.mirror`): followed where the data prefer one, its σ widened where
    they cannot tell (and the link's report says so)."""
    roots = other_roots(observations, chain, reach_slack=cfg.reach_slack, max_curvature_per_m=cfg.max_curvature_per_m,
                        links={(o.cam_id, o.node_id) for o in kept})
    if not roots:
        return estimate
    candidates = [MirrorRoot(cam, node, pose) for (cam, node), poses in roots.items() for pose in poses]
    estimate, verdicts = resolve_mirrors(chain, estimate, kept, chain.camera, candidates, robust=cfg.robust,
                                         bend_sigma_rad=cfg.span_bend_sigma_rad(chain.spacing_m),
                                         pose_links=pose_links, extra_factors=extra)
    for v in verdicts:
        key = (v.root.cam_id, v.root.node_id)
        if v.outcome == "mixed" and key in reports:
            reports[key].reason = (f"ambiguous (its mirror P3P root fits within Δχ² = {v.chi2_difference:.1f}: "
                                   "the σ beyond it covers both)")
    return estimate


def _refine_with_partial_views(
    chain: ChainSpec,
    refined: tuple[ChainEstimate, list[LedObservation]],
    observations: dict[int, CameraObservation],
    by_node: dict[int, Frame],
    sheath_links: list[Link],
    reports: dict[tuple[int, int], LinkReport],
    rejected: dict[tuple[int, int], float | str],
    cfg: LocaliserConfig,
    extra: ExtraFactors | None,
) -> tuple[ChainEstimate, list[LedObservation]]:
    """Refine again with the LEDs of links that gave no triplet, found where the refined
    chain predicts them (camchain.partial_views); unchanged if none are found."""
    estimate = refined[0]
    unexplained = [key for key, r in reports.items() if r.solution is None and not r.reason.startswith("frame")]
    partial = find_partial_views(chain, estimate, observations, by_node, unexplained)
    if not partial.observations:
        return refined
    for key, count in partial.links.items():
        reports[key].leds_detected = count
        reports[key].partial = True
        reports[key].reason = ""
    return _refine(chain, estimate, observations, sheath_links, reports, rejected, cfg, extra, partial)


def _finish_reports(
    chain: ChainSpec,
    estimate: ChainEstimate,
    sheath_links: list[Link],
    reports: dict[tuple[int, int], LinkReport],
    observations: dict[int, CameraObservation],
    by_node: dict[int, Frame],
) -> None:
    """Mark links used or not, say why the unused ones are, and flag sheath-only nodes."""
    led_seen = {key[1] for key, r in reports.items() if r.solution is not None and key in estimate.link_chi2}
    for link in sheath_links:
        if link.to_id in estimate.world_from_node and link.to_id not in led_seen:
            estimate.status[link.to_id] = "localised (sheath)"
    for key, report in reports.items():
        if report.partial:
            report.used = key in estimate.link_chi2 and key not in estimate.rejected_links
            if report.used:
                report.reason = f"partial: {report.leds_detected} of 3 LEDs, found where the chain predicts them"
            elif not report.reason:
                report.reason = "rejected: its LEDs disagree with the chain"
        elif report.solution is not None and key not in estimate.rejected_links:
            report.used = key in estimate.link_chi2
            if not report.used and not report.reason:
                report.reason = "disconnected from the base"
            elif report.used and not report.reason.startswith("ambiguous"):
                report.reason = ""
        elif not report.reason and report.from_id in observations:
            blobs = observations[report.from_id].detections.blobs
            blob_uv = np.array([b.uv_px for b in blobs]) if blobs else np.zeros((0, 2))
            report.leds_detected, report.reason = diagnose_unseen(
                report.from_id, report.to_id, chain, estimate,
                by_node[report.from_id].camera if report.from_id in by_node else chain.camera, blob_uv
            )


def _sheath_link(
    chain: ChainSpec,
    estimate: ChainEstimate,
    by_node: dict[int, Frame],
    reports: dict[tuple[int, int], LinkReport],
    tried: set[int],
) -> Link | None:
    """The first camera whose chain ends (it is placed, nothing ahead is) fits the sheath."""
    for cam_id in sorted(estimate.world_from_node):
        nxt = cam_id + 1
        if cam_id in tried or nxt >= chain.node_count or cam_id not in by_node:
            continue
        ahead = [j for j in candidate_pairs(chain, cam_id)]
        if any(j in estimate.world_from_node for j in ahead):
            continue
        frame = by_node[cam_id]
        span = float(chain.arc_lengths_m[nxt] - chain.arc_lengths_m[cam_id])
        fit = fit_sheath(frame.image_rgb, frame.camera, chain.nodes[cam_id].node_from_cam, span)
        tried.add(cam_id)
        if fit is None:
            continue
        report = reports[(cam_id, nxt)]
        report.used = True
        report.reason = (
            f"sheath: no LEDs ahead; node placed from the yellow tether's shape "
            f"(arc κ = {fit.curvature_per_m:.2f} /m, fit {fit.score:.2f}), approximate"
        )
        log.info("camera %d sees no node ahead: node %d placed from the sheath", cam_id, nxt)
        return Link(cam_id, nxt, fit.node_i_from_node_j, fit.covariance)
    return None


def sheath_span_links(
    chain: ChainSpec, estimate: ChainEstimate, by_node: dict[int, Frame], sheath_links: list[Link],
    cfg: LocaliserConfig,
) -> list[Link]:
    """A sheath-span measurement (`camchain.vision.sheath_span.fit_span`) of every span
    i → i+1 whose two nodes are placed and whose camera's frame is there, started from
    the placed poses; not across a corner's sheath-fallback span (its camera's sheath
    already placed the node)."""
    fallback = {(ln.from_id, ln.to_id) for ln in sheath_links}
    out: list[Link] = []
    for cam_id in sorted(estimate.world_from_node):
        nxt = cam_id + 1
        node = chain.nodes[cam_id]
        if nxt not in estimate.world_from_node or cam_id not in by_node or (cam_id, nxt) in fallback \
                or node.node_from_cam is None:
            continue
        frame = by_node[cam_id]
        guess = np.linalg.inv(estimate.world_from_node[cam_id]) @ estimate.world_from_node[nxt]
        fit = fit_span(frame.image_rgb, frame.camera, node.node_from_cam,
                       float(chain.arc_lengths_m[nxt] - chain.arc_lengths_m[cam_id]), guess,
                       mount_sigma_rad=node.mount_rotation_sigma_rad(chain.camera), mount_sigma_m=node.mount_sigma_m,
                       max_curvature_per_m=cfg.max_curvature_per_m)
        if fit is not None:
            out.append(Link(cam_id, nxt, fit.node_i_from_node_j, fit.covariance, sheath_span=True))
    log.debug("sheath spans measured: %d", len(out))
    return out
