"""Mirror roots in the joint refinement: test a link's other P3P root against the data,
and where the data cannot tell the two apart, state a covariance that covers both.

A face-on LED triangle seen obliquely has two P3P roots, mirror images in tilt, that fit
its pixels alike (DOMAIN.md, "Observability of a node"); the P3P stage picks one by the
smooth-bend prior, and the per-LED refinement (`camchain.graph.bundle`) stays in the
valley it starts in. Here each such alternative becomes a hypothesis: the node it places
and every node beyond it are moved rigidly onto it, the same LED graph is optimised from
there, and the two optima's costs are compared. gtsam's error is −log of the likelihood
times the prior (up to one constant), so χ²_alt − χ²_chosen = 2·(E_alt − E_chosen) is the
log-likelihood ratio of the two hypotheses (same parameters, not nested: no dof to
subtract). The alternative replaces the choice only when the data prefer it by more than
`SWITCH_CHI2`; within that margin of each other the hypotheses are mixed, weights
w_h ∝ exp(−χ²_h / 2), and each node's covariance is the mixture's second moment about
the reported pose, Σ = Σ_h w_h (Σ_h + δ_h δ_hᵀ) (moment matching, Bar-Shalom, Li &
Kirubarajan 2001, §11.6.6; Runnalls 2007): a stated σ that covers both valleys.

Two choices keep it cheap and honest. Only a link that is the sole measurement across
its cut (no other link from a node before j to j or beyond, `sole_links`) is tested:
elsewhere the other links have already weighed the roots in the joint refinement. And
the hypotheses are judged with the smooth-bend prior at the loosest σ the refinement's
variance estimate may reach (`BEND_SCALE_RANGE`): across such a cut nothing but the
prior tells the roots apart, and its physics σ assumes an even bend that a tether kinked
at a wall does not keep. Off: `LocaliserConfig(mirror_roots=False)`.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from camchain.camera import CameraModel
from camchain.graph.bundle import BEND_SCALE_RANGE, GraphSetting, LedObservation, Solved, _read, _solve, refine_with_leds
from camchain.graph.solve import ChainEstimate, ExtraFactors, Link, pose3
from camchain.spec import ChainSpec

log = logging.getLogger(__name__)

#: Roots whose node poses differ by less are one hypothesis: the tilt σ of a face-on view
#: is several degrees (`camchain.vision.pnp.SAME_SOLUTION_RAD` is 2°), and a root this
#: close to the refined pose is the valley it is already in.
SAME_HYPOTHESIS_RAD = np.deg2rad(8.0)
#: The χ² margin by which the data must prefer a mirror root to replace the choice: a
#: likelihood ratio of e^(9/2) ≈ 90 (as far as 3σ of one Gaussian dof).
SWITCH_CHI2 = 9.0
#: Hypotheses whose χ² exceeds the best by more than this carry weight < e^-10: left out.
MIXTURE_CHI2 = 20.0


@dataclass(frozen=True)
class MirrorRoot:
    """Another physical P3P root of link ``cam_id`` → ``node_id``: node j's pose in node
    i's frame (4×4) under that hypothesis."""

    cam_id: int
    node_id: int
    node_i_from_node_j: np.ndarray


@dataclass(frozen=True)
class MirrorVerdict:
    """What the data said of one mirror root: ``chi2_difference`` = χ²(root) − χ²(the
    chain it was tested against); ``outcome`` "switched", "mixed", "rejected" or "same"
    (started there, the solve fell back into the chosen valley)."""

    root: MirrorRoot
    chi2_difference: float
    outcome: str


def resolve_mirrors(
    chain: ChainSpec,
    estimate: ChainEstimate,
    observations: list[LedObservation],
    camera: CameraModel,
    roots: list[MirrorRoot],
    *,
    robust: bool = True,
    bend_sigma_rad: float | None = None,
    pose_links: list[Link] | None = None,
    extra_factors: ExtraFactors | None = None,
) -> tuple[ChainEstimate, list[MirrorVerdict]]:
    """Test every mirror root against the refined ``estimate`` (nearest the base first);
    returns the estimate (re-refined from a root the data prefer by `SWITCH_CHI2`, its
    covariances widened over the roots they cannot rule out) and a verdict per root
    tested. The graph is `refine_with_leds`'s over the LEDs ``observations`` it kept, with
    the smooth-bend σ it settled on (``estimate.bend_sigma_rad``); ``bend_sigma_rad`` is
    the physics σ a re-refinement starts from."""
    reported = GraphSetting(chain, observations, camera, robust, estimate.bend_sigma_rad, pose_links or [],
                            extra_factors)  # the graph the estimate was solved on
    # The hypotheses are judged with the bend prior as loose as the refinement would let
    # the data make it (BEND_SCALE_RANGE): where the pixels cannot tell two roots apart,
    # the prior alone does, and its physics σ assumes an even bend that a tether kinked
    # at a wall does not keep (median bend asymmetry 17–35° over 2–4 spans on the dynamic
    # scenario, against a physics σ of 1.3–5.3°; on dynamic seed 8 frame 6 the true root
    # of link 0→3 lost by Δχ² = 59 at the σ the refinement settled on, all of it the prior's).
    loose = None if bend_sigma_rad is None else bend_sigma_rad * BEND_SCALE_RANGE[1]
    test = dataclasses.replace(reported, bend_sigma_rad=loose)
    verdicts: list[MirrorVerdict] = []
    roots = sole_links(roots, {(o.cam_id, o.node_id) for o in observations}
                       | {(ln.from_id, ln.to_id) for ln in pose_links or []})
    if not roots:
        return estimate, verdicts
    current = _solve(test, estimate.world_from_node)
    mixed: list[tuple[float, Solved]] = []
    for root in sorted(roots, key=lambda r: (r.node_id, r.cam_id)):
        start = _moved_start(current.result, root)
        if start is None:
            continue
        trial = _solve(test, start)
        if _same_valley(trial.result, current.result, root.node_id):
            verdicts.append(MirrorVerdict(root, 0.0, "same"))  # the data pulled it back into the chosen valley
            continue
        d = 2.0 * (trial.built.graph.error(trial.result) - current.built.graph.error(current.result))
        if d < -SWITCH_CHI2:
            verdicts.append(MirrorVerdict(root, float(d), "switched"))
            log.info("link %d->%d: its mirror root fits the data better (Δχ² = %.1f): the chain follows it",
                     root.cam_id, root.node_id, d)
            estimate = _refine_from(chain, estimate, observations, camera, trial, robust, bend_sigma_rad,
                                    pose_links, extra_factors)
            current = _solve(test, estimate.world_from_node)
            mixed = [(c - d, s) for c, s in mixed]  # now relative to the new choice
            continue
        outcome = "mixed" if d <= MIXTURE_CHI2 else "rejected"
        verdicts.append(MirrorVerdict(root, float(d), outcome))
        if outcome == "mixed":  # the hypothesis as it was judged, with its own (looser) σ
            mixed.append((float(d), trial))
    mixed = [(d, s) for d, s in mixed if d <= MIXTURE_CHI2]
    if mixed:
        estimate = _widened(estimate, mixed)
    return estimate, verdicts


def sole_links(roots: list[MirrorRoot], links: set[tuple[int, int]]) -> list[MirrorRoot]:
    """The roots of links that are the only measurement across their cut (no other link
    a → b with a < j ≤ b): where another link ties the nodes beyond j to those before
    it, the joint refinement has already weighed the two roots against it (on the nine
    confidently wrong frames of dynamic seeds 1–15 the filter changed no outcome but
    roots that fell back into the chosen valley, and cut the test's time by a fifth)."""
    def crossing(j: int) -> int:
        return sum(1 for a, b in links if a < j <= b)

    return [r for r in roots if (r.cam_id, r.node_id) in links and crossing(r.node_id) == 1]


def _poses(values: gtsam.Values) -> dict[int, np.ndarray]:
    return {int(gtsam.Symbol(k).index()): values.atPose3(k).matrix() for k in values.keys()
            if gtsam.Symbol(k).chr() == ord("x")}


def _moved_start(values: gtsam.Values, root: MirrorRoot) -> dict[int, np.ndarray] | None:
    """Every node's pose with node j and all beyond it moved rigidly so that j sits on
    the root (nodes before j unchanged); None when the root is the valley the chain is in."""
    poses = _poses(values)
    if root.cam_id not in poses or root.node_id not in poses:
        return None
    target = poses[root.cam_id] @ root.node_i_from_node_j
    now = poses[root.node_id]
    if _angle(now[:3, :3].T @ target[:3, :3]) < SAME_HYPOTHESIS_RAD:
        return None
    move = target @ np.linalg.inv(now)
    return {n: (move @ p if n >= root.node_id else p) for n, p in poses.items()}


def _angle(rotation: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))


def _same_valley(a: gtsam.Values, b: gtsam.Values, node: int) -> bool:
    """True when two optima put the root's node within `SAME_HYPOTHESIS_RAD` and 5 cm: a
    start that fell back into the chosen valley (a node nothing else pins, such as one
    seen through a partial view, may wander without making it another hypothesis)."""
    pa, pb = a.atPose3(X(node)).matrix(), b.atPose3(X(node)).matrix()
    return _angle(pa[:3, :3].T @ pb[:3, :3]) < SAME_HYPOTHESIS_RAD and np.linalg.norm(pa[:3, 3] - pb[:3, 3]) < 0.05


def _refine_from(chain: ChainSpec, estimate: ChainEstimate, observations: list[LedObservation],
                 camera: CameraModel, trial: Solved, robust: bool, bend_sigma_rad: float | None,
                 pose_links: list[Link] | None, extra_factors: ExtraFactors | None) -> ChainEstimate:
    """The joint refinement again, started from the mirror hypothesis' optimum."""
    start = dataclasses.replace(estimate, world_from_node={
        n: trial.result.atPose3(X(n)).matrix() for n in estimate.world_from_node})
    refined, _ = refine_with_leds(chain, start, observations, camera, robust=robust, bend_sigma_rad=bend_sigma_rad,
                                  pose_links=pose_links, extra_factors=extra_factors)
    refined.rejected_links |= estimate.rejected_links
    return refined


def _widened(estimate: ChainEstimate, mixed: list[tuple[float, Solved]]) -> ChainEstimate:
    """Each node's covariance as the second moment, about its reported pose, of the
    mixture of the chosen hypothesis and the ``mixed`` ones ((χ² difference, optimum)):
    Σ = w_0 Σ_0 + Σ_h w_h (Σ_h + δ_h δ_hᵀ), w_h ∝ exp(−Δχ²_h / 2). The alternative's
    tangent covariance is taken as is in the chosen pose's tangent (first order)."""
    odds = np.exp(-0.5 * np.array([d for d, _ in mixed]))
    w0 = 1.0 / (1.0 + odds.sum())
    nodes = sorted(estimate.world_from_node)
    alternatives = [_read(estimate, nodes, s) for _, s in mixed]
    out = dataclasses.replace(estimate, covariance=dict(estimate.covariance),
                              position_cov_world=dict(estimate.position_cov_world))
    for n in nodes:
        pose = pose3(estimate.world_from_node[n])
        cov6 = w0 * estimate.covariance[n]
        cov3 = w0 * estimate.position_cov_world[n]
        for w, alt in zip(odds * w0, alternatives):
            tangent = gtsam.Pose3.Logmap(pose.between(pose3(alt.world_from_node[n])))
            delta = alt.world_from_node[n][:3, 3] - estimate.world_from_node[n][:3, 3]
            cov6 = cov6 + w * (alt.covariance[n] + np.outer(tangent, tangent))
            cov3 = cov3 + w * (alt.position_cov_world[n] + np.outer(delta, delta))
        out.covariance[n], out.position_cov_world[n] = cov6, cov3
    return out
