"""The localiser: frames in, a solved chain out (detect → triplets → PnP → gtsam).

Nothing here knows whether the frames were rendered or recorded.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from camchain import constants
from camchain.bundle import LedObservation, refine_with_leds
from camchain.consensus import consensus_start
from camchain.detect import DetectorConfig, FrameDetections, detect_leds
from camchain.frames import Frame
from camchain.geometry import invert_pose, transform_points
from camchain.pnp import PnpSolution, solve_triplet
from camchain.sheath import fit_sheath
from camchain.solve import (
    OUTLIER_CHI2_6DOF,
    ChainEstimate,
    Link,
    floored_covariance,
    relative_chi2,
    solve_chain,
    worst_per_neighbourhood,
)
from camchain.spec import ChainSpec
from camchain.triplets import Triplet, TripletConfig, select_triplets, triplet_candidates

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LocaliserConfig:
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    triplets: TripletConfig = field(default_factory=TripletConfig)
    robust: bool = True
    joint_leds: bool = True  # refine with one reprojection factor per LED (camchain.bundle)
    sheath_fallback: bool = True  # place the next node from the yellow sheath at corners
    # σ of the tether's smooth-bend prior between consecutive nodes (rad per span; None
    # = off; camchain.tether_prior). The departure from an even bend over a span s is
    # about |dκ/ds|·s²/2: 0.5° on the s-curve, 0 on arcs and helices, ~3° where the
    # curvature changes by 0.1 /m per metre. 1° measured best on the s-curve (robot error
    # at c = 0.3 /m: 0.04 m vs 0.15 m at 3°; at c = 1 /m: 0.36 m vs 7 m); beyond 5σ the
    # loss is linear (Huber), so a real kink is not forced straight.
    bend_sigma_rad: float | None = float(np.deg2rad(1.0))
    reach_slack: float = 0.10  # allowed range: k·spacing·(1 + slack) + 0.2 m
    # The tightest bend the tether takes between nodes (1/m): with it, node k ahead is no
    # nearer than the chord (2/κ)·sin(κ·k·s/2) of an arc of that curvature.
    max_curvature_per_m: float = 0.6


@dataclass
class LinkReport:
    """One candidate link: camera of node ``from_id`` looking for node ``to_id``."""

    from_id: int
    to_id: int
    leds_detected: int = 0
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


def candidate_pairs(chain: ChainSpec, camera_id: int) -> list[int]:
    """Node ids camera ``camera_id`` looks for: the next VIEWS_AHEAD that exist."""
    return [j for j in range(camera_id + 1, camera_id + constants.VIEWS_AHEAD + 1) if j < chain.node_count]


def localise(
    frames: list[Frame],
    chain: ChainSpec,
    config: LocaliserConfig | None = None,
    *,
    progress: bool = False,
) -> Localisation:
    """Localise every node of ``chain`` that the frames connect to the base.

    A frame that fails (bad image, detection error) is recorded in ``failed_frames``
    and its links reported as unused; the sequence goes on.
    """
    cfg = config or LocaliserConfig()
    timings = {"detect": 0.0, "pnp": 0.0, "solve": 0.0}
    by_node = {f.node_id: f for f in frames}
    reports: dict[tuple[int, int], LinkReport] = {}
    detections: dict[int, FrameDetections] = {}
    triplets: dict[int, list[Triplet]] = {}
    failed: dict[int, str] = {}
    links: list[Link] = []
    iterator = chain.camera_ids()
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="localise", unit="view", leave=False)
    for cam_id in iterator:
        for j in candidate_pairs(chain, cam_id):
            reports[(cam_id, j)] = LinkReport(cam_id, j)
        frame = by_node.get(cam_id)
        if frame is None:
            failed[cam_id] = "no frame"
            for j in candidate_pairs(chain, cam_id):
                reports[(cam_id, j)].reason = "no frame from this camera"
            continue
        t0 = time.perf_counter()
        try:
            det = detect_leds(frame.image_rgb, cam_id, cfg.detector)
            candidates = triplet_candidates(det, frame.camera, chain, cam_id, cfg.triplets)
        except Exception as exc:  # a failed frame does not kill the sequence
            log.warning("frame of node %d failed: %s", cam_id, exc)
            failed[cam_id] = str(exc)
            for j in candidate_pairs(chain, cam_id):
                reports[(cam_id, j)].reason = f"frame failed: {exc}"
            continue
        timings["detect"] += time.perf_counter() - t0
        detections[cam_id] = det
        t0 = time.perf_counter()
        found, solutions, notes = _solve_candidates(candidates, chain, cam_id, frame, cfg)
        triplets[cam_id] = found
        for j, why in notes.items():
            reports[(cam_id, j)].reason = why
        for trip in found:
            report = reports[(cam_id, trip.node_id)]
            report.leds_detected = 3
            report.solution = solutions[trip.node_id]
            report.reason = "ambiguous (competing triplets; best used)" if trip.competitors else ""
            links.append(
                Link(cam_id, trip.node_id, report.solution.node_i_from_node_j, report.solution.covariance,
                     report.solution.alternatives)
            )
        timings["pnp"] += time.perf_counter() - t0

    t0 = time.perf_counter()
    estimate, rejected = _solve_rejecting_outliers(chain, links, cfg)
    for key, why in rejected.items():
        reports[key].reason = why if isinstance(why, str) else f"rejected: inconsistent with the chain (χ² = {why:.0f})"
    sheath_links: list[Link] = []
    if cfg.sheath_fallback:
        t_sheath = time.perf_counter()
        while True:
            link = _sheath_link(chain, estimate, by_node, reports, {ln.from_id for ln in sheath_links})
            if link is None:
                break
            sheath_links.append(link)
            estimate, more = _solve_rejecting_outliers(
                chain, links + sheath_links, cfg, no_bend_prior={(ln.from_id, ln.to_id) for ln in sheath_links}
            )
            rejected.update(more)
        timings["sheath"] = time.perf_counter() - t_sheath  # also counted in "solve"
    if cfg.joint_leds and estimate.world_from_node:
        observations = [
            LedObservation(cam_id, trip.node_id, k, trip.uv_px[k], float(trip.sigma_px[k]))
            for cam_id, found in triplets.items()
            for trip in found  # every chosen triplet: pixels carry no P3P ambiguity
            for k in range(3)
        ]
        estimate, led_rejected = refine_with_leds(
            chain, estimate, observations, chain.camera, robust=cfg.robust, bend_sigma_rad=cfg.bend_sigma_rad,
            pose_links=sheath_links,
        )
        for key in rejected:
            if key not in led_rejected and key in estimate.link_chi2:
                reports[key].reason = ""  # readmitted: its pixels agree with the refined chain
        for key, chi2 in led_rejected.items():
            reports[key].reason = f"rejected: its LEDs disagree with the chain (χ² = {chi2:.0f})"
    timings["solve"] += time.perf_counter() - t0

    led_seen = {key[1] for key, r in reports.items() if r.solution is not None and key in estimate.link_chi2}
    for link in sheath_links:
        if link.to_id in estimate.world_from_node and link.to_id not in led_seen:
            estimate.status[link.to_id] = "localised (sheath)"
    for key, report in reports.items():
        if report.solution is not None and key not in estimate.rejected_links:
            report.used = key in estimate.link_chi2
            if not report.used and not report.reason:
                report.reason = "disconnected from the base"
            elif report.used and report.reason.startswith("ambiguous"):
                pass
            elif report.used:
                report.reason = ""
        elif not report.reason and report.from_id in detections:
            count, reason = _diagnose(report, chain, estimate, detections[report.from_id], by_node)
            report.leds_detected = count
            report.reason = reason
    return Localisation(estimate, list(reports.values()), detections, triplets, failed, timings)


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


def _solve_candidates(
    candidates: list[Triplet], chain: ChainSpec, cam_id: int, frame: Frame, cfg: LocaliserConfig
) -> tuple[list[Triplet], dict[int, PnpSolution], dict[int, str]]:
    """PnP every candidate; keep the plausible; pick one per node by shape + prior cost.

    Returns the chosen triplets, their solutions, and for nodes whose candidates all
    failed the physical prior, the reason.
    """
    node_from_cam = chain.nodes[cam_id].node_from_cam
    plausible: list[Triplet] = []
    solved: dict[tuple[int, tuple[int, int, int]], PnpSolution] = {}
    failures: dict[int, str] = {}
    for trip in candidates:
        k = trip.node_id - cam_id
        reach = k * chain.spacing_m * (1 + cfg.reach_slack) + 0.2
        kappa = cfg.max_curvature_per_m
        arc = k * chain.spacing_m
        nearest = (2.0 / kappa) * np.sin(min(kappa * arc / 2.0, np.pi / 2)) - 0.1
        solution, why = solve_triplet(
            chain.nodes[trip.node_id].led_positions_in_node,
            trip.uv_px, trip.sigma_px, frame.camera, node_from_cam, reach, nearest,
        )
        if solution is None:
            failures.setdefault(trip.node_id, why)
            continue
        solved[(trip.node_id, trip.blob_index)] = solution
        plausible.append(
            Triplet(trip.node_id, trip.blob_index, trip.uv_px, trip.sigma_px, trip.range_guess_m,
                    trip.score + solution.prior_cost_rad)
        )
    chosen, _ = select_triplets(plausible)
    solutions = {t.node_id: solved[(t.node_id, t.blob_index)] for t in chosen}
    notes = {j: why for j, why in failures.items() if j not in solutions}
    return chosen, solutions, notes


def _solve_rejecting_outliers(
    chain: ChainSpec,
    links: list[Link],
    cfg: LocaliserConfig,
    max_rounds: int = 20,
    no_bend_prior: set[tuple[int, int]] | None = None,
) -> tuple[ChainEstimate, dict[tuple[int, int], float]]:
    """Consensus start, then solve, drop the worst link of each neighbourhood that
    fails the χ² test, and solve again; finally readmit what the estimate no longer
    contradicts.

    Only the worst per neighbourhood, because one wrong link (a swapped correspondence)
    drags its neighbours' residuals up too; removing the worst first spares the others.
    """
    alternatives = {(ln.from_id, ln.to_id): ln.alternatives for ln in links}
    start = consensus_start(chain.node_count, links, chain.world_from_base)
    rejected: dict[tuple[int, int], float | str] = dict(start.rejected)
    kept = list(start.links)

    def solve(with_marginals: bool) -> ChainEstimate:
        return solve_chain(
            chain.node_count, kept, chain.world_from_base, robust=cfg.robust,
            bend_sigma_rad=cfg.bend_sigma_rad, marginals=with_marginals,
            initial_world_from_node=start.world_from_node, no_bend_prior=no_bend_prior,
        )

    for _ in range(max_rounds):
        estimate = solve(False)
        switched = _switch_ambiguous(kept, alternatives, estimate)
        if switched:
            continue
        # Never drop the last link into a node: with nothing left to contradict it, a
        # link's χ² says more about the rest of the estimate than about the link.
        incoming: dict[int, int] = {}
        for ln in kept:
            incoming[ln.to_id] = incoming.get(ln.to_id, 0) + 1
        chi2 = {key: estimate.link_chi2[key] for key in estimate.rejected_links if incoming.get(key[1], 0) > 1}
        if not chi2:
            break
        for key in worst_per_neighbourhood(chi2):
            if incoming[key[1]] > 1:
                rejected[key] = chi2[key]
                incoming[key[1]] -= 1
        kept = [ln for ln in kept if (ln.from_id, ln.to_id) not in rejected]
    # Readmit what the final estimate no longer contradicts (it may have been dropped
    # while a worse link was still pulling its neighbourhood out of shape).
    if rejected:
        final = solve(False)
        by_key = {(ln.from_id, ln.to_id): ln for ln in links}
        back = []
        for key in list(rejected):
            ln = by_key[key]
            if ln.from_id in final.world_from_node and ln.to_id in final.world_from_node:
                predicted = invert_pose(final.world_from_node[ln.from_id]) @ final.world_from_node[ln.to_id]
                if relative_chi2(ln.node_i_from_node_j, floored_covariance(ln), predicted) < OUTLIER_CHI2_6DOF:
                    back.append(ln)
                    del rejected[key]
        kept.extend(back)
    estimate = solve(True)
    estimate.rejected_links = set(rejected)
    return estimate, rejected


def _switch_ambiguous(
    links: list[Link],
    alternatives: dict[tuple[int, int], tuple[tuple[np.ndarray, np.ndarray], ...]],
    estimate: ChainEstimate,
) -> bool:
    """Resolve P3P ambiguity with the chain: give each ambiguous link the solution that
    agrees best (least χ²) with the current estimate. True if any link changed."""
    changed = False
    for n, link in enumerate(links):
        alts = alternatives.get((link.from_id, link.to_id), ())
        if len(alts) < 2 or link.from_id not in estimate.world_from_node or link.to_id not in estimate.world_from_node:
            continue
        predicted = invert_pose(estimate.world_from_node[link.from_id]) @ estimate.world_from_node[link.to_id]
        costs = [relative_chi2(measured, floored_covariance(Link(0, 0, measured, cov)), predicted) for measured, cov in alts]
        best = int(np.argmin(costs))
        current = relative_chi2(link.node_i_from_node_j, floored_covariance(link), predicted)
        if costs[best] < 0.5 * current:
            links[n] = Link(link.from_id, link.to_id, alts[best][0], alts[best][1])
            changed = True
    return changed


def _diagnose(
    report: LinkReport,
    chain: ChainSpec,
    estimate: ChainEstimate,
    det: FrameDetections,
    by_node: dict[int, Frame],
) -> tuple[int, str]:
    """Why no triplet was found, predicted from the estimate alone (no ground truth)."""
    i, j = report.from_id, report.to_id
    if i not in estimate.world_from_node or j not in estimate.world_from_node:
        return 0, "not detected (no estimate to predict where it should be)"
    camera = by_node[i].camera
    world_from_cam = estimate.world_from_node[i] @ chain.nodes[i].node_from_cam
    cam_from_world = invert_pose(world_from_cam)
    leds_world = transform_points(estimate.world_from_node[j], chain.nodes[j].led_positions_in_node)
    leds_cam = transform_points(cam_from_world, leds_world)
    uv = camera.project(leds_cam)
    inside = camera.in_image(uv) & (leds_cam[:, 2] > 0)
    if not inside.any():
        return 0, "out of view"
    near = 0
    blob_uv = np.array([b.uv_px for b in det.blobs]) if det.blobs else np.zeros((0, 2))
    for p in uv[inside]:
        if len(blob_uv) and np.min(np.linalg.norm(blob_uv - p, axis=1)) < 6.0:
            near += 1
    if _hidden_by_chain(world_from_cam[:3, 3], leds_world, i, j, chain, estimate):
        return near, "occluded (behind a nearer node)"
    if inside.sum() < 3:
        return near, "partly out of view"
    return near, "too faint" if near > 0 else "too faint or occluded"


def _hidden_by_chain(
    camera_world: np.ndarray,
    leds_world: np.ndarray,
    i: int,
    j: int,
    chain: ChainSpec,
    estimate: ChainEstimate,
) -> bool:
    """True if every LED's line of sight passes through an intermediate node's body."""
    blocked = np.zeros(len(leds_world), dtype=bool)
    for m in range(i + 1, j):
        pose = estimate.world_from_node.get(m)
        if pose is None:
            continue
        spec = chain.nodes[m]
        # Closest approach of each sight line to the node's centre, vs the body radius.
        for k, led in enumerate(leds_world):
            d = led - camera_world
            t = np.clip(np.dot(pose[:3, 3] - camera_world, d) / np.dot(d, d), 0.0, 1.0)
            gap = np.linalg.norm(camera_world + t * d - pose[:3, 3])
            if gap < spec.body_radius_m:
                blocked[k] = True
    return bool(blocked.all())
