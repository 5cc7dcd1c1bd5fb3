"""Joint refinement with one reprojection factor per detected LED (DOMAIN.md: use every
LED seen by every camera in one estimate, not only per-triplet PnP results).

A relative pose from one triplet leaves its tilt almost unobservable; summarising it as
a Gaussian between-factor linearised at a near-frontal view throws away what the other
cameras' views of the same LEDs pin down. Here every LED is a 3D point variable tied
rigidly (to its calibrated position, with the spec's stated σ, `NodeSpec.led_sigma_m`)
to its node's pose by a bearing-range factor, and every detection is a
`GenericProjectionFactorCal3DS2` from the observing node's pose through its camera mount
(body_P_sensor = node_from_cam). A mount known only to a stated σ
(`NodeSpec.mount_sigma_rad` / `mount_sigma_m`) is a variable instead, C(i), tied to its
node by a between-factor with that σ: its error is common to every pixel of that camera
(a bias, not noise), and only a variable models that. The between-factor solve
(`camchain.graph.solve`) provides the initial values and the link set.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import C, L, X

from camchain import constants
from camchain.camera import CameraModel
from camchain.errors import SolveError
from camchain.geometry import transform_points
from camchain.graph.optimizers import OptimiserRun, dogleg_optimize
from camchain.graph.solve import (
    BASE_SIGMA, HUBER_K, ChainEstimate, ExtraFactors, Link, marginals_of, pose3, worst_per_neighbourhood,
)
from camchain.spec import ChainSpec
from camchain.graph.tether_prior import BendBatch, smooth_bend_factor
from camchain.graph.variance import variance_factor

log = logging.getLogger(__name__)

LED_POSITION_SIGMA_M = constants.LED_CALIBRATION_SIGMA_M  # a calibrated node's default (NodeSpec.led_sigma_m)
#: How far the data may rescale the smooth-bend prior's physics σ (camchain.graph.variance):
#: up to 10× looser (a tether hanging in a vessel bends far less evenly than the physics
#: default), never tighter — where the pixels cannot check the prior (a straight run, each
#: node seen once) a small χ² is no evidence, and tightening it there was measured to
#: make an 8 m chain confidently wrong (NEES 20).
BEND_SCALE_RANGE = (1.0, 10.0)
MIN_SIGMA = 1e-6  # floor on a stated calibration σ (m, rad): a zero would make the factor singular
LINK_OUTLIER_CHI2 = 27.9  # χ²(6) at 99.99 %: a link's three LEDs beyond this are rejected
#: Relative error decrease at which a round that only screens the links for outliers
#: stops: with a wrong link still in, the robust kernels' linear tails make the last
#: digits crawl (dogleg steps that shrink ~3 % per iteration: 73 iterations at 1e-7, 33
#: at 1e-6 on a 31-node chain), and which links fail is settled long before. At 1e-5 the
#: χ² moved enough (3 %) to change which of two failing neighbours went first on a
#: 121-node chain; 1e-6 changed no decision on the tuning shapes.
SCREENING_RELATIVE_TOL = 1e-6


@dataclass(frozen=True)
class LedObservation:
    """One LED detection: camera of node ``cam_id`` saw LED ``led_index`` of ``node_id``."""

    cam_id: int
    node_id: int
    led_index: int
    uv_px: np.ndarray
    sigma_px: float


def gtsam_calibration(camera: CameraModel) -> gtsam.Cal3DS2:
    k1, k2, p1, p2, k3 = camera.dist[:5]
    if abs(k3) > 1e-12:
        log.warning("Cal3DS2 has no k3: ignoring k3 = %g in the joint refinement", k3)
    return gtsam.Cal3DS2(camera.fx, camera.fy, 0.0, camera.cx, camera.cy, k1, k2, p1, p2)


def refine_with_leds(
    chain: ChainSpec,
    estimate: ChainEstimate,
    observations: list[LedObservation],
    camera: CameraModel,
    *,
    robust: bool = True,
    max_rounds: int = 10,
    bend_sigma_rad: float | None = None,
    pose_links: list[Link] | None = None,
    extra_factors: ExtraFactors | None = None,
    suspects: set[tuple[int, int]] | frozenset[tuple[int, int]] = frozenset(),
) -> tuple[ChainEstimate, dict[tuple[int, int], float]]:
    """Refine ``estimate`` with every LED observation; returns it and the links rejected.

    ``suspects``: links an earlier stage already rejected (the coarse solve's outliers).
    Their pixels may still speak, but when a round finds links in conflict the failing
    suspects go first, and only if none fails the worst of each neighbourhood: a wrong
    link can pull the chain so far that the right one beside it fails worse (a false
    triplet at 3 m against the right one at 1 m).

    Only nodes already in ``estimate`` take part; observations of other nodes are ignored.
    ``bend_sigma_rad`` adds the tether's smooth-bend prior between consecutive nodes
    (`camchain.graph.tether_prior`); None leaves it out. ``pose_links`` are relative-pose
    measurements that have no pixels (the yellow-sheath fallback, the sheath-span
    measurements), kept as between-factors.
    ``extra_factors`` adds factors on the nodes in the graph (aiding sensors).
    """
    nodes = sorted(estimate.world_from_node)
    in_graph = set(nodes)
    obs = [o for o in observations if o.cam_id in in_graph and o.node_id in in_graph]
    rejected: dict[tuple[int, int], float] = {}
    start = {n: estimate.world_from_node[n] for n in nodes}
    setting = GraphSetting(chain, obs, camera, robust, bend_sigma_rad, pose_links or [], extra_factors)
    solved: Solved | None = None
    warm: gtsam.Values | None = None
    for _ in range(max_rounds):
        # Each round after the first starts from the last one's optimum: only the
        # dropped links' LEDs have changed. A round first only screens the links (to
        # SCREENING_RELATIVE_TOL); one that rejects none is then converged fully.
        solved = _solve(setting, start, warm, SCREENING_RELATIVE_TOL)
        bad = _failing_links(solved, obs)
        if not bad:
            solved = _converge(solved)
            bad = _failing_links(solved, obs)
        if not bad:
            break
        for key in links_to_drop(bad, suspects):
            rejected[key] = bad[key]
        obs = [o for o in obs if (o.cam_id, o.node_id) not in rejected]
        setting = dataclasses.replace(setting, obs=obs)
        warm, solved = solved.result, None
    if solved is None:  # the last round still dropped links: solve what is left
        solved = _solve(setting, start, warm)
    # The round that kept every link is the final graph's optimum: only the bend
    # prior's rescaling (camchain.graph.variance) and the marginals are left to do.
    if bend_sigma_rad is not None:
        solved = _rescale_bend(setting, start, solved)
    refined = _read(estimate, nodes, solved)
    refined.rejected_links = set(rejected)
    return refined, rejected


def links_to_drop(bad: dict[tuple[int, int], float], suspects) -> list[tuple[int, int]]:  # type: ignore[no-untyped-def]
    """A refinement round's rejections among the failing links ``bad`` (key -> χ²): the
    failing suspects, else the worst of each neighbourhood."""
    return [key for key in bad if key in suspects] or worst_per_neighbourhood(bad)


def _optimizer(params_type, optimizer_type, graph, values, solver="MULTIFRONTAL_CHOLESKY", relative_tol=1e-7):  # type: ignore[no-untyped-def]
    params = params_type()
    params.setLinearSolverType(solver)
    params.setMaxIterations(400)
    params.setRelativeErrorTol(relative_tol)
    params.setAbsoluteErrorTol(1e-12)
    return optimizer_type(graph, values, params)


@dataclass
class LedGraph:
    """The joint refinement's factor graph, its values, and per projection factor its
    index, link (camera, node) and pixel σ (px)."""

    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    factor_link: list[tuple[int, tuple[int, int], float]]
    keys: list[int]
    bend_factors: list[int] = field(default_factory=list)


def build_led_graph(
    chain: ChainSpec,
    world_from_node: dict[int, np.ndarray],
    obs: list[LedObservation],
    camera: CameraModel,
    *,
    robust: bool,
    bend_sigma_rad: float | None,
    pose_links: list[Link],
    extra_factors: ExtraFactors | None = None,
    unit_weights: bool = False,
) -> LedGraph:
    """The graph of `refine_with_leds` over the nodes of ``world_from_node`` (its poses
    are the values). The Cramér–Rao bound (camchain.graph.bound) linearises the same
    graph at the true poses, with ``unit_weights`` (no robust kernel anywhere)."""
    nodes = sorted(world_from_node)
    cal = gtsam_calibration(camera)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    graph.add(gtsam.PriorFactorPose3(X(0), pose3(chain.world_from_base), gtsam.noiseModel.Isotropic.Sigma(6, BASE_SIGMA)))
    for node in nodes:
        values.insert(X(node), pose3(world_from_node[node]))
    seen = sorted({(o.node_id, o.led_index) for o in obs})
    bend_factors: list[int] = []
    for node_id, k in seen:
        p = chain.nodes[node_id].led_positions_in_node[k]
        rng = float(np.linalg.norm(p))
        led_world = transform_points(world_from_node[node_id], p[None])[0]
        values.insertPoint3(L(3 * node_id + k), led_world)
        # Bearing σ = position σ / range, range σ = position σ.
        sigma = max(chain.nodes[node_id].led_sigma_m, MIN_SIGMA)
        rigid = gtsam.noiseModel.Diagonal.Sigmas(np.array([sigma / rng] * 2 + [sigma]))
        graph.add(gtsam.BearingRangeFactor3D(X(node_id), L(3 * node_id + k), gtsam.Unit3(gtsam.Point3(*p)), rng, rigid))
    for link in pose_links:
        if link.from_id in world_from_node and link.to_id in world_from_node:
            noise = gtsam.noiseModel.Gaussian.Covariance(link.covariance)
            if link.sheath_span and robust and not unit_weights:  # clutter, a misread edge
                noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(HUBER_K), noise)
            graph.add(gtsam.BetweenFactorPose3(X(link.from_id), X(link.to_id), pose3(link.node_i_from_node_j), noise))
    if bend_sigma_rad is not None:
        # No even-bend prior across a corner's sheath-fallback span: it is there because
        # the tether turned sharply (a wrap then a straight run is not an even bend). A
        # sheath-span measurement (Link.sheath_span) adds to the prior instead.
        sheath_spans = {(ln.from_id, ln.to_id) for ln in pose_links if not ln.sheath_span}
        batch = BendBatch()
        for a, b in zip(nodes[:-1], nodes[1:]):
            if (a, b) not in sheath_spans:
                graph.add(smooth_bend_factor(X(a), X(b), bend_sigma_rad * (b - a) ** 2,  # σ grows as span² (tether_prior)
                                               None if unit_weights else 5.0, batch))
                bend_factors.append(graph.size() - 1)
    for factor in extra_factors(nodes) if extra_factors is not None else ():
        graph.add(factor)
    mount_keys = _add_mounts(chain, world_from_node, sorted({o.cam_id for o in obs}), graph, values)
    factor_link = []
    mounts: dict[int, gtsam.Pose3] = {}  # one mount pose per camera
    for o in obs:
        base = gtsam.noiseModel.Isotropic.Sigma(2, float(o.sigma_px))
        noise = (gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(HUBER_K), base)
                 if robust and not unit_weights else base)
        uv, led = np.asarray(o.uv_px, dtype=float), L(3 * o.node_id + o.led_index)
        if o.cam_id in mount_keys:
            factor = gtsam.GenericProjectionFactorCal3DS2(uv, noise, C(o.cam_id), led, cal)
        else:
            if o.cam_id not in mounts:
                mounts[o.cam_id] = pose3(chain.nodes[o.cam_id].node_from_cam)
            factor = gtsam.GenericProjectionFactorCal3DS2(uv, noise, X(o.cam_id), led, cal, False, False, mounts[o.cam_id])
        graph.add(factor)
        factor_link.append((graph.size() - 1, (o.cam_id, o.node_id), float(o.sigma_px)))
    keys = [X(n) for n in nodes] + [L(3 * n + k) for n, k in seen] + [C(c) for c in sorted(mount_keys)]
    return LedGraph(graph, values, factor_link, keys, bend_factors)


def _add_mounts(
    chain: ChainSpec, world_from_node: dict[int, np.ndarray], cameras: list[int],
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values,
) -> set[int]:
    """A camera-pose variable C(i) = X(i)·mount for every camera whose mount has a stated
    σ, held to its node by that σ; returns those cameras (the others use the mount as
    exact, body_P_sensor)."""
    out = set()
    for cam in cameras:
        spec = chain.nodes[cam]
        rotation_sigma = spec.mount_rotation_sigma_rad(chain.camera)  # the intrinsics' σ folded in
        if rotation_sigma <= 0 and spec.mount_sigma_m <= 0:
            continue
        mount = pose3(spec.node_from_cam)
        values.insert(C(cam), pose3(world_from_node[cam]).compose(mount))
        sigmas = np.array([max(rotation_sigma, MIN_SIGMA)] * 3 + [max(spec.mount_sigma_m, MIN_SIGMA)] * 3)
        graph.add(gtsam.BetweenFactorPose3(X(cam), C(cam), mount, gtsam.noiseModel.Diagonal.Sigmas(sigmas)))
        out.add(cam)
    return out


def _optimise(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, keys: list[int], relative_tol: float = 1e-7):  # type: ignore[no-untyped-def]
    """Powell's dogleg (trust region): on long chains it needs ~6x fewer iterations than
    Levenberg–Marquardt here (121 nodes: 50 vs 309, same answer to 5 cm). Its Cholesky
    elimination gives up on an ill-conditioned graph (condition ~1e10: a weakly held
    camera far down the chain) that is still positive definite; QR factorises it (about
    2x slower per step). Measured on such a chain: Cholesky dogleg fails, QR dogleg
    converges in 24 steps (0.2 s), Levenberg–Marquardt crawls to its 400-step limit
    (4 s) at a higher error. A truly indeterminate graph gets very weak priors at the
    initial values (σ 10 rad and 100 m) and a last Levenberg–Marquardt try."""
    try:  # gtsam's Cholesky dogleg, its iterates exactly, driven from Python (camchain.graph.optimizers: 2x faster)
        return dogleg_optimize(graph, values, max_iterations=400, relative_tol=relative_tol, absolute_tol=1e-12)
    except RuntimeError:
        log.debug("dogleg with MULTIFRONTAL_CHOLESKY failed on the LED graph")
    try:
        optimizer = _optimizer(gtsam.DoglegParams, gtsam.DoglegOptimizer, graph, values, "MULTIFRONTAL_QR", relative_tol)
        return optimizer, optimizer.optimize()
    except RuntimeError:
        log.debug("dogleg with MULTIFRONTAL_QR failed on the LED graph")
    pose_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([10.0] * 3 + [100.0] * 3))
    point_noise = gtsam.noiseModel.Isotropic.Sigma(3, 100.0)
    for key in keys:
        if gtsam.Symbol(key).chr() == ord("l"):
            graph.add(gtsam.PriorFactorPoint3(key, values.atPoint3(key), point_noise))
        else:
            graph.add(gtsam.PriorFactorPose3(key, values.atPose3(key), pose_noise))
    try:
        optimizer = _optimizer(gtsam.LevenbergMarquardtParams, gtsam.LevenbergMarquardtOptimizer, graph, values,
                               "MULTIFRONTAL_QR")
        return optimizer, optimizer.optimize()
    except RuntimeError as exc:
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise SolveError(f"the joint LED refinement failed: {first_line}") from None


@dataclass
class Solved:
    """One optimised LED graph: the graph, its optimiser, the optimum and the bend σ."""

    built: LedGraph
    optimizer: gtsam.NonlinearOptimizer | OptimiserRun
    result: gtsam.Values
    bend_sigma_rad: float | None


@dataclass(frozen=True)
class GraphSetting:
    """What a joint refinement's graph is built from (`build_led_graph`'s arguments)."""

    chain: ChainSpec
    obs: list[LedObservation]
    camera: CameraModel
    robust: bool
    bend_sigma_rad: float | None
    pose_links: list[Link]
    extra_factors: ExtraFactors | None


def _solve(
    setting: GraphSetting, start: dict[int, np.ndarray], warm: gtsam.Values | None = None, relative_tol: float = 1e-7,
) -> Solved:
    """Build the graph at the poses ``start`` and optimise it; ``warm`` (a previous
    optimum) gives the start of every variable it has (a warm start)."""
    built = build_led_graph(setting.chain, start, setting.obs, setting.camera, robust=setting.robust,
                            bend_sigma_rad=setting.bend_sigma_rad, pose_links=setting.pose_links,
                            extra_factors=setting.extra_factors)
    values = built.values
    if warm is not None:
        shared = gtsam.Values(warm)
        for key in set(warm.keys()) - set(built.keys):  # an LED or mount no longer observed
            shared.erase(key)
        values = gtsam.Values(values)
        values.update(shared)
    optimizer, result = _optimise(built.graph, values, built.keys, relative_tol)
    return Solved(built, optimizer, result, setting.bend_sigma_rad)


def _converge(solved: Solved) -> Solved:
    """The same graph optimised on from ``solved`` to the full tolerance."""
    optimizer, result = _optimise(solved.built.graph, solved.result, solved.built.keys)
    return Solved(solved.built, optimizer, result, solved.bend_sigma_rad)


def _failing_links(solved: Solved, obs: list[LedObservation]) -> dict[tuple[int, int], float]:
    """Links whose LEDs' χ² exceeds LINK_OUTLIER_CHI2, except the last link into a node
    (as in the coarse solve, never dropped)."""
    into: dict[int, set[int]] = {}
    for o in obs:
        into.setdefault(o.node_id, set()).add(o.cam_id)
    return {key: c for key, c in _link_chi2(solved).items()
            if c > LINK_OUTLIER_CHI2 and len(into.get(key[1], ())) > 1}


def _rescale_bend(setting: GraphSetting, start: dict[int, np.ndarray], solved: Solved) -> Solved:
    """Rescale the smooth-bend prior's σ by its variance-component estimate
    (camchain.graph.variance) and solve again, until it settles (≤ 3 rounds, within
    BEND_SCALE_RANGE of the physics σ); each solve starts from the last optimum."""
    sigma0 = bend_sigma_rad = setting.bend_sigma_rad
    assert sigma0 is not None
    for _ in range(3):
        chi2, redundancy = variance_factor(solved.built.graph, solved.result, solved.built.bend_factors)
        if redundancy < 3.0:
            break
        scale = float(np.clip(np.sqrt(chi2 / redundancy), *BEND_SCALE_RANGE))
        new_sigma = float(np.clip(bend_sigma_rad * scale, sigma0 * BEND_SCALE_RANGE[0], sigma0 * BEND_SCALE_RANGE[1]))
        if abs(new_sigma / bend_sigma_rad - 1.0) < 0.1:
            break
        bend_sigma_rad = new_sigma
        setting = dataclasses.replace(setting, bend_sigma_rad=bend_sigma_rad)
        solved = _solve(setting, start, warm=solved.result)
    log.debug("smooth-bend σ per span: %.3f° (physics %.3f°)", np.degrees(bend_sigma_rad), np.degrees(sigma0))
    return solved


def _link_chi2(solved: Solved) -> dict[tuple[int, int], float]:
    """(camera, node) -> Σ of its LEDs' squared pixel errors over σ² (no robust weight)."""
    link_chi2: dict[tuple[int, int], float] = {}
    for index, link, sigma_px in solved.built.factor_link:
        u, v = solved.built.graph.at(index).unwhitenedError(solved.result)
        chi2 = float(u * u + v * v) / sigma_px**2
        link_chi2[link] = link_chi2.get(link, 0.0) + chi2
    return link_chi2


def _read(estimate: ChainEstimate, nodes: list[int], solved: Solved) -> ChainEstimate:
    """The refined estimate: poses, marginal covariances and each link's χ²."""
    graph, result = solved.built.graph, solved.result
    marginal_of = marginals_of(graph, result, solved.built.keys)
    refined = ChainEstimate(status=dict(estimate.status), iterations=solved.optimizer.iterations(),
                            bend_sigma_rad=solved.bend_sigma_rad)
    refined.final_error = float(graph.error(result))
    for node in nodes:
        pose = result.atPose3(X(node)).matrix()
        cov = marginal_of(X(node))
        refined.world_from_node[node] = pose
        refined.covariance[node] = cov
        refined.position_cov_world[node] = pose[:3, :3] @ cov[3:, 3:] @ pose[:3, :3].T
    refined.link_chi2 = _link_chi2(solved)
    return refined
