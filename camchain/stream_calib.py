"""The static calibration on its own, slower loop (`camchain.Localiser(calibrate_every=N)`).

Today's smoother holds each camera's mount M(i), each LED's offset P and each camera's
intrinsics K(i) as variables shared by every epoch (`camchain.graph.stream_factors`).
They tie every epoch together, so iSAM2 (Kaess et al., IJRR 31, 2012) keeps them in the
root clique beside the newest epoch's poses, and every update re-eliminates that dense
root (450 of its 756 dimensions at 31 nodes, 1800 at 121) and the robot's marginal is a
dense elimination of it. Here the per-epoch smoother holds the calibration at its
latest estimate, its covariance kept in each epoch's ties (`camchain.stream_observe`),
and this loop estimates it: every N epochs, a batch solve (Powell's dogleg,
`camchain.graph.optimizers`) of those N epochs' factors in the static form, with the
calibration's last posterior as its prior — a sequential estimate over disjoint blocks
of epochs (each block's poses started at the smoother's estimate), the posterior kept
per variable (the cross-covariances between mounts, offsets and lenses are dropped) —
and the new estimate and marginal covariances (Laplace, at the optimum) are held by
the epochs after it.
"""

from __future__ import annotations

import logging
import time

import gtsam
import numpy as np

from camchain.graph.optimizers import dogleg_optimize
from camchain.stream_observe import static_priors

log = logging.getLogger(__name__)

#: gtsam's key characters of the static calibration (`camchain.graph.stream_factors`).
STATIC_CHARS = {ord("m"): "Pose3", ord("p"): "Point3", ord("k"): "Cal3DS2"}
#: Of the per-epoch variables (x, c pose; l, q, b point).
POSE_CHARS = {ord("x"), ord("c")}
#: The block solve's dogleg stops when an iteration lowers the error by less than this
#: fraction (its start is the smoother's estimate, a few iterations from the optimum).
RELATIVE_TOL = 1e-4
MAX_ITERATIONS = 10
#: Once a block solve has estimated it, the per-epoch ties hold the calibration to this
#: fraction of its marginal σ (before, to the stated σ, as a single frame's solve). Each
#: epoch's tie lets the calibration differ in that epoch alone, re-estimated from one
#: epoch's pixels: its marginal σ is mostly along combinations the poses absorb (the
#: mounts' errors are correlated, and the loop keeps each one's marginal only). Tuned on
#: the synthetic sway of tests/camchain/test_streaming.py (a 0.57° mount error, blocks of
#: 4, epochs 4–15): 1 gave a robot error 2–3× today's (9–12 mm against 1–5), 0.1 today's
#: (1–5 mm, NEES 0–4), 0 (the calibration fixed) the same error with NEES 4–21.
HELD_SIGMA_SCALE = 0.1


def _char(key: int) -> int:
    return gtsam.Symbol(key).chr()


def _copy(target: gtsam.Values, source: gtsam.Values, key: int) -> None:
    char = _char(key)
    if char in STATIC_CHARS:
        kind = STATIC_CHARS[char]
    else:
        kind = "Pose3" if char in POSE_CHARS else "Point3"
    getattr(target, "insert" if kind != "Point3" else "insertPoint3")(key, getattr(source, f"at{kind}")(key))


class CalibrationLoop:
    """The held calibration (``values``: M̂, P̂, K̂, from the spec's nominal values;
    ``covariance``: key -> its marginal, from the spec's σ) and the epochs recorded since
    the last block solve. ``every``: epochs per block."""

    def __init__(self, chain, every: int, cal: gtsam.Cal3DS2):  # type: ignore[no-untyped-def]
        self.chain, self.every, self._cal = chain, int(every), cal
        self.values = gtsam.Values()
        self.covariance: dict[int, np.ndarray] = {}
        for key, value, covariance in static_priors(chain, cal):
            getattr(self.values, "insertPoint3" if _char(key) == ord("p") else "insert")(key, value)
            self.covariance[key] = covariance
        self._blocks: list[object] = []
        self.solves = 0
        half_fov = float(np.arctan(0.5 * np.hypot(chain.camera.width, chain.camera.height) / chain.camera.fx))
        self._half_fov = half_fov

    # --- what the per-epoch factors hold ---------------------------------------------
    def mount(self, cam: int) -> tuple[np.ndarray, np.ndarray]:
        """M̂(cam) (node_from_cam, 4×4; the nominal if it is no variable) and the 6×6
        covariance (ω, v) its ties hold it to (× `HELD_SIGMA_SCALE`² once estimated), the intrinsics' σ folded into the rotation as
        `NodeSpec.mount_rotation_sigma_rad` folds the stated ones: a principal point σ_c
        turns every ray by σ_c/f, a focal error σ_f one at the half field of view by
        σ_f·θ."""
        key, spec = gtsam.symbol("m", cam), self.chain.nodes[cam]
        scale = HELD_SIGMA_SCALE**2 if self.solves else 1.0
        if self.values.exists(key):
            mount, cov = self.values.atPose3(key).matrix(), self.covariance[key] * scale
        else:
            mount, cov = spec.node_from_cam, np.zeros((6, 6))
        lens = gtsam.symbol("k", cam)
        if self.values.exists(lens):
            var = np.diag(self.covariance[lens])
            fx = self.chain.camera.fx
            fold = max(var[3], var[4]) / fx**2 + var[0] / fx**2 * self._half_fov**2
            cov[:3, :3] += fold * scale * np.eye(3)
        return mount, cov

    def offset(self, node: int, led: int) -> tuple[np.ndarray, float]:
        """P̂ (in the node's frame, m) and the σ its ties hold it to (the largest axis of
        its covariance; × `HELD_SIGMA_SCALE` once estimated)."""
        key = gtsam.symbol("p", 3 * node + led)
        sigma = float(np.sqrt(np.max(np.linalg.eigvalsh(self.covariance[key]))))
        return np.asarray(self.values.atPoint3(key), dtype=float), sigma * (HELD_SIGMA_SCALE if self.solves else 1.0)

    def lens(self, cam: int) -> gtsam.Cal3DS2:
        key = gtsam.symbol("k", cam)
        return self.values.atCal3DS2(key) if self.values.exists(key) else self._cal

    def marginal(self, key: int) -> np.ndarray:
        if key in self.covariance:
            return self.covariance[key].copy()
        return np.full((9, 9) if _char(key) == ord("k") else (6, 6), np.nan)

    # --- the loop -------------------------------------------------------------------
    def record(self, epoch: object) -> bool:
        """Keep what an epoch adds (whatever `solve`'s ``build`` makes its static-form
        factors from) for the next block; True when the block is full (`solve` is due)."""
        self._blocks.append(epoch)
        return len(self._blocks) >= self.every

    def solve(self, current: gtsam.Values, build) -> float:  # type: ignore[no-untyped-def]
        """The block solve (see the module docstring): ``build(recorded)`` gives each
        recorded epoch's factors and values in the static form, its poses started at
        ``current`` (the smoother's estimate) where it has them; the held calibration
        and its covariances are replaced by the result. Returns its time (s); on a
        failed solve (an indeterminate system) the calibration stays as it was."""
        t0 = time.perf_counter()
        blocks, self._blocks = [build(recorded) for recorded in self._blocks], []
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        for _, block_values in blocks:
            for key in block_values.keys():
                if not values.exists(key):
                    _copy(values, current if current.exists(key) else block_values, key)
        static = set()
        for block_graph, _ in blocks:
            for i in range(block_graph.size()):
                factor = block_graph.at(i)
                keys = list(factor.keys())
                if all(values.exists(k) or _char(k) in STATIC_CHARS for k in keys):  # not the block's past
                    graph.push_back(factor)
                    static.update(k for k in keys if _char(k) in STATIC_CHARS)
        for key in sorted(static):
            _copy(values, self.values, key)
            graph.push_back(_prior(key, self.values, self.covariance[key]))
        try:
            result = _optimise(graph, values)
            covariance = static_marginals(graph, result, sorted(static))
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            log.warning("the calibration block solve failed (%s): the calibration is held as it was",
                        str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__)
            return time.perf_counter() - t0
        for key in static:
            self.values.erase(key)
            _copy(self.values, result, key)
        self.covariance.update(covariance)
        self.solves += 1
        return time.perf_counter() - t0


def _optimise(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> gtsam.Values:
    """Powell's dogleg (Cholesky, `camchain.graph.optimizers`), then gtsam's with QR
    where Cholesky finds the system indeterminate (as `camchain.stream_converge`)."""
    try:
        return dogleg_optimize(graph, values, max_iterations=MAX_ITERATIONS, relative_tol=RELATIVE_TOL,
                               absolute_tol=1e-12)[1]
    except RuntimeError:
        log.debug("the calibration block's dogleg with Cholesky failed: QR")
    params = gtsam.DoglegParams()
    params.setLinearSolverType("MULTIFRONTAL_QR")
    params.setMaxIterations(MAX_ITERATIONS)
    params.setRelativeErrorTol(RELATIVE_TOL)
    return gtsam.DoglegOptimizer(graph, values, params).optimize()


def _prior(key: int, values: gtsam.Values, covariance: np.ndarray) -> gtsam.NonlinearFactor:
    kind = STATIC_CHARS[_char(key)]
    noise = gtsam.noiseModel.Gaussian.Covariance(covariance)
    return getattr(gtsam, f"PriorFactor{kind}")(key, getattr(values, f"at{kind}")(key), noise)


def static_marginals(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, static: list[int]) -> dict[int, np.ndarray]:
    """Each static key's marginal covariance at ``values`` (Laplace): the per-epoch
    variables eliminated out of the linearised graph (multifrontal, COLAMD), the
    information left on the static keys (their Schur complement) inverted once —
    the static keys' joint marginal, of which each key's block is kept."""
    linear = graph.linearize(values)
    full = gtsam.Ordering.ColamdConstrainedLastGaussianFactorGraph(linear, static)
    per_epoch = gtsam.Ordering()
    for i in range(full.size() - len(static)):
        per_epoch.push_back(full.at(i))
    _, remaining = linear.eliminatePartialMultifrontal(per_epoch)
    ordering = gtsam.Ordering()
    for key in static:
        ordering.push_back(key)
    information, _ = remaining.hessian(ordering)
    covariance = np.linalg.inv(information)
    out, start = {}, 0
    for key in static:
        dim = _dim(key)
        out[key] = covariance[start:start + dim, start:start + dim].copy()
        start += dim
    return out


def _dim(key: int) -> int:
    return {"Pose3": 6, "Point3": 3, "Cal3DS2": 9}[STATIC_CHARS[_char(key)]]
