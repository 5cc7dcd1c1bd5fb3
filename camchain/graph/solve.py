"""The chain as a gtsam factor graph: a prior on node 0, a between-factor for every
triplet seen by every camera, a robust loss, Levenberg–Marquardt, marginals.

Nodes that no link connects to node 0 are not in the graph: they are reported as
"not seen" (no camera saw them) or "disconnected" (seen only by cameras that are
themselves cut off from the base), and the solve goes on without them.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from camchain.errors import SolveError

log = logging.getLogger(__name__)

HUBER_K = 1.345  # Huber threshold in σ units (95 % efficiency for Gaussian noise)
CAUCHY_K = 2.3849  # Cauchy scale in σ units (95 % efficiency): redescending, so one wrong
# link cannot pull a weakly held stretch of the chain round (Huber's pull never fades)
# Floors on a link's stated uncertainty for this first, coarse solve: the P3P covariance
# is a linearisation at a near-frontal view, optimistic about tilt and far ranges; the
# joint per-LED refinement (camchain.graph.bundle) then weighs the pixels themselves.
LINK_MIN_SIGMA_ROT_RAD = np.deg2rad(2.0)
LINK_MIN_SIGMA_RANGE_FRACTION = 0.01
OUTLIER_CHI2_6DOF = 22.46  # χ²(6) at 99.9 %: a link beyond this after the solve is rejected
BASE_SIGMA = 1e-4  # the base's pose is known (m, rad)

#: More factors for the chain's graph (aiding sensors): called with the ids of the nodes
#: in the graph (pose keys X(id)), returns factors on those keys only.
ExtraFactors = Callable[[Sequence[int]], Iterable[gtsam.NonlinearFactor]]


@dataclass(frozen=True)
class Link:
    """A relative-pose measurement of node ``to_id`` by the camera of node ``from_id``.

    node_i_from_node_j : (4, 4) measured pose of node j in node i's frame
    covariance : (6, 6) gtsam tangent order (rotation, translation), right perturbation
    alternatives : every P3P solution (pose, covariance) when the choice is ambiguous
    ambiguous : another set of blobs made a triplet of the same node nearly as good (a
        reflection, a stray blob): trust it less where views disagree
    sheath_span : a measurement of the span's bend by its own camera's view of the sheath
        (`camchain.vision.sheath_span`): it adds to the smooth-bend prior, where a
        corner's sheath-fallback link replaces it
    """

    from_id: int
    to_id: int
    node_i_from_node_j: np.ndarray
    covariance: np.ndarray
    alternatives: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    ambiguous: bool = False
    sheath_span: bool = False


@dataclass
class ChainEstimate:
    """The solved chain.

    world_from_node : node id -> (4, 4) estimated pose (only nodes in the graph)
    covariance : node id -> (6, 6) marginal covariance, tangent at the node (rot, trans)
    position_cov_world : node id -> (3, 3) position covariance in the world frame, m²
    status : node id -> "base" | "localised" | "not seen" | "disconnected"
    link_chi2 : (from, to) -> whitened squared error after the solve
    rejected_links : links whose χ² exceeds OUTLIER_CHI2_6DOF
    """

    world_from_node: dict[int, np.ndarray] = field(default_factory=dict)
    covariance: dict[int, np.ndarray] = field(default_factory=dict)
    position_cov_world: dict[int, np.ndarray] = field(default_factory=dict)
    status: dict[int, str] = field(default_factory=dict)
    link_chi2: dict[tuple[int, int], float] = field(default_factory=dict)
    rejected_links: set[tuple[int, int]] = field(default_factory=set)
    iterations: int = 0
    final_error: float = 0.0
    bend_sigma_rad: float | None = None  # the smooth-bend σ per span the final solve used


def pose3(matrix: np.ndarray) -> gtsam.Pose3:
    return gtsam.Pose3(gtsam.Rot3(matrix[:3, :3]), gtsam.Point3(*matrix[:3, 3]))


def _best_paths(node_count: int, links: list[Link]) -> dict[int, tuple[int, Link | None]]:
    """Dijkstra from node 0 over links, cost = translation variance: initial guesses
    follow the most certain path, and the reachable set is what the graph can hold."""
    adjacency: dict[int, list[tuple[int, Link, bool]]] = {}
    for link in links:
        adjacency.setdefault(link.from_id, []).append((link.to_id, link, True))
        adjacency.setdefault(link.to_id, []).append((link.from_id, link, False))
    best: dict[int, float] = {0: 0.0}
    parent: dict[int, tuple[int, Link | None]] = {0: (0, None)}
    heap = [(0.0, 0)]
    while heap:
        cost, node = heapq.heappop(heap)
        if cost > best.get(node, np.inf):
            continue
        for other, link, forward in adjacency.get(node, []):
            step = float(np.trace(link.covariance[3:, 3:])) + 1e-12
            if cost + step < best.get(other, np.inf):
                best[other] = cost + step
                parent[other] = (node, link)
                heapq.heappush(heap, (cost + step, other))
    return parent


def marginals_of(graph: gtsam.NonlinearFactorGraph, result: gtsam.Values, keys: list[int]):  # type: ignore[no-untyped-def]
    """key -> marginal covariance: gtsam's Cholesky marginals, or the dense fallback."""
    try:
        marginals = gtsam.Marginals(graph, result)
    except RuntimeError:
        return DenseMarginals(graph, result, keys).marginal
    dense: list[DenseMarginals] = []

    def marginal(key: int) -> np.ndarray:
        # gtsam may also give up on one key only (seen with aiding factors on a nearly
        # indeterminate end node): then the dense fallback for every later key too.
        if not dense:
            try:
                return np.asarray(marginals.marginalCovariance(key))
            except RuntimeError:
                dense.append(DenseMarginals(graph, result, keys))
        return dense[0].marginal(key)

    return marginal


def worst_per_neighbourhood(chi2_by_link: dict[tuple[int, int], float]) -> list[tuple[int, int]]:
    """Outlier links to drop in one round: worst first, skipping any link whose span of
    nodes overlaps one already dropped this round. A bad link i→j bends every node
    between i and j out of shape through the bend prior, so the links over those
    nodes fail too; they are judged again after the next solve."""
    dropped: list[tuple[int, int]] = []
    spans: list[tuple[int, int]] = []
    for link in sorted(chi2_by_link, key=chi2_by_link.get, reverse=True):
        lo, hi = min(link), max(link)
        if all(hi < a or lo > b for a, b in spans):
            dropped.append(link)
            spans.append((lo, hi))
    return dropped


def floored_covariance(link: Link) -> np.ndarray:
    """The link's covariance with the coarse-solve floors added (independent terms)."""
    rng = float(np.linalg.norm(link.node_i_from_node_j[:3, 3]))
    floor = np.diag([LINK_MIN_SIGMA_ROT_RAD**2] * 3 + [(LINK_MIN_SIGMA_RANGE_FRACTION * rng) ** 2] * 3)
    return link.covariance + floor


def relative_chi2(measured: np.ndarray, covariance: np.ndarray, predicted: np.ndarray) -> float:
    """Whitened squared error ξᵀΣ⁻¹ξ, ξ = Log(measured⁻¹·predicted) (gtsam BetweenFactor)."""
    error = gtsam.Pose3.Logmap(pose3(measured).between(pose3(predicted)))
    return float(error @ np.linalg.solve(covariance, error))


class DenseMarginals:
    """Marginal covariances from the dense information matrix of the linearised graph.

    gtsam's Marginals factorises by Cholesky and gives up on badly conditioned chains
    (a node held by one nearly degenerate view); a symmetric eigen-decomposition with
    a relative floor on the eigenvalues always answers, and honestly large.
    """

    def __init__(self, graph: gtsam.NonlinearFactorGraph, result: gtsam.Values, keys: list[int]) -> None:
        ordering = gtsam.Ordering()
        self._index: dict[int, tuple[int, int]] = {}
        start = 0
        for key in keys:
            ordering.push_back(key)
            dim = 6 if _is_pose(key) else 3
            self._index[key] = (start, dim)
            start += dim
        jac, _ = graph.linearize(result).jacobian(ordering)
        info = jac.T @ jac
        vals, vecs = np.linalg.eigh(info)
        vals = np.maximum(vals, vals.max() * 1e-15)
        self._cov = (vecs / vals) @ vecs.T

    def marginal(self, key: int) -> np.ndarray:
        i, dim = self._index[key]
        return self._cov[i : i + dim, i : i + dim]


def _is_pose(key: int) -> bool:
    return gtsam.Symbol(key).chr() in (ord("x"), ord("c"))  # node poses X, camera poses C


def _optimize(graph, values, params):  # type: ignore[no-untyped-def]
    """gtsam's Levenberg–Marquardt with ``params``' limits, its iterates exactly, driven
    from Python (`camchain.graph.optimizers.lm_optimize`: 3x faster with the Python bend factor)."""
    from camchain.graph.optimizers import lm_optimize

    run, result = lm_optimize(graph, values, max_iterations=params.getMaxIterations(),
                              relative_tol=params.getRelativeErrorTol(), absolute_tol=params.getAbsoluteErrorTol())
    return run, result, None


def solve_chain(
    node_count: int,
    links: list[Link],
    world_from_base: np.ndarray,
    *,
    robust: bool = True,
    max_iterations: int = 100,
    bend_sigma_rad: float | None = None,
    marginals: bool = True,
    initial_world_from_node: dict[int, np.ndarray] | None = None,
    no_bend_prior: set[tuple[int, int]] | None = None,
    extra_factors: ExtraFactors | None = None,
) -> ChainEstimate:
    """Estimate every node reachable from the base. Never raises for missing links.

    ``bend_sigma_rad`` adds the tether's smooth-bend prior between consecutive nodes
    (`camchain.graph.tether_prior`), σ per span; None leaves it out. ``extra_factors``
    adds factors on the reachable nodes (aiding sensors).
    """
    estimate = ChainEstimate()
    parent = _best_paths(node_count, links)
    reachable = set(parent)
    _set_status(estimate, node_count, reachable, {link.to_id for link in links})
    initial_world = _initial_poses(world_from_base, parent, initial_world_from_node)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    graph.add(gtsam.PriorFactorPose3(X(0), pose3(world_from_base), gtsam.noiseModel.Isotropic.Sigma(6, BASE_SIGMA)))
    for node in sorted(reachable):
        values.insert(X(node), pose3(initial_world[node]))
    graph_links = [link for link in links if link.from_id in reachable and link.to_id in reachable]
    for link in graph_links:
        gaussian = gtsam.noiseModel.Gaussian.Covariance(floored_covariance(link))
        noise = (
            gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(CAUCHY_K), gaussian)
            if robust
            else gaussian
        )
        graph.add(gtsam.BetweenFactorPose3(X(link.from_id), X(link.to_id), pose3(link.node_i_from_node_j), noise))
    if bend_sigma_rad is not None:
        from camchain.graph.tether_prior import BendBatch, smooth_bend_factor

        ordered, batch = sorted(reachable), BendBatch()
        for a, b in zip(ordered[:-1], ordered[1:]):
            if (a, b) not in (no_bend_prior or set()):
                graph.add(smooth_bend_factor(X(a), X(b), bend_sigma_rad * (b - a) ** 2, batch=batch))  # σ grows as span²
    extras = list(extra_factors(sorted(reachable))) if extra_factors is not None else []
    if extras:
        # Warm start: solve the cameras' graph first, then add the aiding factors. From
        # a start composed of raw links (tilt poorly known), stiff gravity factors level
        # the nodes before the links have agreed, the robust loss lets a weakly viewed
        # stretch go, and LM runs off (seen on the corner scenario).
        cameras_only = gtsam.NonlinearFactorGraph()
        for i in range(graph.size()):
            cameras_only.add(graph.at(i))  # the same factors (CustomFactor cannot clone)
        _, values = _optimize_or_regularise(cameras_only, values, reachable, max_iterations)
        for factor in extras:
            graph.add(factor)
    optimizer, result = _optimize_or_regularise(graph, values, reachable, max_iterations)
    _read_solution(estimate, graph, result, reachable, graph_links, marginals)
    estimate.iterations = optimizer.iterations()
    return estimate


def _set_status(estimate: ChainEstimate, node_count: int, reachable: set[int], seen_by_any: set[int]) -> None:
    """base / localised (reachable from the base) / disconnected (seen, not reachable) /
    not seen."""
    for k in range(node_count):
        if k == 0:
            estimate.status[k] = "base"
        elif k in reachable:
            estimate.status[k] = "localised"
        elif k in seen_by_any:
            estimate.status[k] = "disconnected"
        else:
            estimate.status[k] = "not seen"


def _initial_poses(
    world_from_base: np.ndarray,
    parent: dict[int, tuple[int, Link | None]],
    given: dict[int, np.ndarray] | None,
) -> dict[int, np.ndarray]:
    """Initial values of every reachable node: as given (camchain.graph.consensus), else
    composed along the most certain paths from the base."""
    initial_world: dict[int, np.ndarray] = {0: world_from_base}
    for node, pose in (given or {}).items():
        if node in parent:
            initial_world[node] = pose

    def world_of(node: int) -> np.ndarray:
        if node not in initial_world:
            up, link = parent[node]
            base = world_of(up)
            assert link is not None
            step = link.node_i_from_node_j if link.to_id == node else np.linalg.inv(link.node_i_from_node_j)
            initial_world[node] = base @ step
        return initial_world[node]

    for node in sorted(parent):
        world_of(node)
    return initial_world


def _optimize_or_regularise(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, reachable: set[int], max_iterations: int
):  # type: ignore[no-untyped-def]
    """Levenberg–Marquardt; if the system is indeterminate, again with weak priors."""
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-12)
    try:
        optimizer, result, _ = _optimize(graph, values, params)
    except RuntimeError:
        # Nearly indeterminate (a node held only by down-weighted links): regularise every
        # node with a very weak prior at its initial guess (σ 100 m, 10 rad) and retry;
        # it changes well-determined nodes by nothing measurable.
        log.warning("indeterminate chain graph; retrying with weak regularising priors")
        weak = gtsam.noiseModel.Diagonal.Sigmas(np.array([10.0] * 3 + [100.0] * 3))
        for node in sorted(reachable):
            graph.add(gtsam.PriorFactorPose3(X(node), values.atPose3(X(node)), weak))
        try:
            optimizer, result, _ = _optimize(graph, values, params)
        except RuntimeError as exc:  # gtsam reports indeterminant systems as RuntimeError
            first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SolveError(f"the chain's factor graph could not be solved: {first_line}") from None
    return optimizer, result


def _read_solution(
    estimate: ChainEstimate,
    graph: gtsam.NonlinearFactorGraph,
    result: gtsam.Values,
    reachable: set[int],
    graph_links: list[Link],
    marginals: bool,
) -> None:
    """Poses, marginal covariances (NaN without ``marginals``), world position
    covariances and each link's χ² into ``estimate``."""
    marginal_of = marginals_of(graph, result, [X(n) for n in sorted(reachable)]) if marginals else None
    estimate.final_error = float(graph.error(result))
    for node in sorted(reachable):
        pose = result.atPose3(X(node)).matrix()
        cov = marginal_of(X(node)) if marginal_of else np.full((6, 6), np.nan)
        estimate.world_from_node[node] = pose
        estimate.covariance[node] = cov
        rotation = pose[:3, :3]
        estimate.position_cov_world[node] = rotation @ cov[3:, 3:] @ rotation.T
    for link in graph_links:
        relative = np.linalg.inv(estimate.world_from_node[link.from_id]) @ estimate.world_from_node[link.to_id]
        chi2 = relative_chi2(link.node_i_from_node_j, floored_covariance(link), relative)
        estimate.link_chi2[(link.from_id, link.to_id)] = chi2
        if chi2 > OUTLIER_CHI2_6DOF:
            estimate.rejected_links.add((link.from_id, link.to_id))
