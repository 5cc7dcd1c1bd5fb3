"""A smoothness prior from the tether's bending stiffness, as a gtsam factor.

Between two consecutive nodes a stiff tether bends about evenly: for a constant-curvature
span the chord from node i to node j bisects their tangents, so node j's axis is node
i's axis reflected about the chord, x_j = 2(c·x_i)c − x_i. A real tether's curvature
changes slowly along it (Δκ per span), so the reflection holds to about Δκ·s/2 rad;
the factor penalises the difference with a robust loss so that a genuine kink
(a wrap round a pillar) is fought only linearly beyond 5σ (Huber). It constrains the two bending angles of the pair,
not the roll about the tether, and it never uses ground truth: it is the same physical
fact that resolves the P3P ambiguity in `camchain.vision.pnp`.
"""

from __future__ import annotations

import contextlib
import itertools
from collections.abc import Iterator

import gtsam
import numpy as np

from camchain import constants

#: The tether's bending, the prior's physics: its RMS curvature where it bends (set by
#: the vessel's layout: the s-curve has 0.12 /m) and the length over which that curvature
#: changes (set by the tether's bending stiffness against its tension and drag; a
#: stiffer or tauter tether changes its bend more slowly). The same figures describe the
#: simulator's random shapes (Gaussian-smoothed curvature, σ 2.5 m: correlation
#: length √2·2.5 ≈ 3.5 m) — a stated assumption about the deployment, not a fit.
CURVATURE_RMS_PER_M = 0.12
CURVATURE_LENGTH_M = 3.5
BEND_SIGMA_FLOOR_RAD = constants.CLAMP_COAXIAL_SIGMA_RAD  # node clamps are not exactly coaxial


def bend_sigma_for_span(
    span_m: float, curvature_rms_per_m: float = CURVATURE_RMS_PER_M, curvature_length_m: float = CURVATURE_LENGTH_M,
) -> float:
    """σ (rad, per axis) of the smooth-bend residual over one span of ``span_m``.

    For a span whose curvature changes linearly, κ(s) = κ₀ + κ′s, the tangent turns by
    θ(s) = κ₀s + κ′s²/2 and the chord's direction is the mean tangent, κ₀s/2 + κ′s²/6;
    the reflection predicts θ_j = κ₀s + κ′s²/3, so the residual is κ′s²/6. With κ′'s
    RMS ≈ κ_rms / ℓ (a smooth process of correlation length ℓ), σ = κ_rms·s²/(6ℓ):
    0.33° for 1 m spans by default (`benchmarks/bend_residuals.py` on the tuning shapes, seeds 0–39: RMS 0.36°
    per axis at 1 m, 0.10° at 0.5 m, 1.2° at 2 m — the s² law).
    """
    return max(curvature_rms_per_m / curvature_length_m * span_m**2 / 6.0, BEND_SIGMA_FLOOR_RAD)


_I3 = np.eye(3)


def _reflection_residual(x_i: np.ndarray, x_j: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """r = x_j − (2(c·x_i)c − x_i) for the chord d (c = d/|d|); also c, |d| and c·x_i."""
    length = max(float(np.sqrt(d @ d)), 1e-9)
    c = d / length
    cx = float(c @ x_i)
    return x_j + x_i - 2.0 * cx * c, c, length, cx


def bend_residual(
    rotation_i: np.ndarray, t_i: np.ndarray, rotation_j: np.ndarray, t_j: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """r = x_j − (2(c·x_i)c − x_i) and its Jacobians w.r.t. both poses (gtsam tangent
    order ω, v; right perturbation R·Exp(ω), t + R·v):

        dx/dω = −R[e1]×,  dd/dv_i = −R_i,  dd/dv_j = R_j,  dc/dd = (I − ccᵀ)/|d|,
        dr/dx_i = I − 2ccᵀ,  dr/dc = −2((c·x_i)I + c x_iᵀ).
    """
    x_i = rotation_i[:, 0]
    r, c, length, cx = _reflection_residual(x_i, rotation_j[:, 0], t_j - t_i)
    cc = np.outer(c, c)
    dr_dd = (-2.0 / length) * ((cx * _I3 + np.outer(c, x_i)) @ (_I3 - cc))
    # −R[e1]× has columns (0, −R[:,2], R[:,1]).
    turned_i = (_I3 - 2.0 * cc) @ rotation_i
    jac_i = np.zeros((3, 6))
    jac_j = np.zeros((3, 6))
    jac_i[:, 1], jac_i[:, 2] = -turned_i[:, 2], turned_i[:, 1]
    jac_i[:, 3:] = -dr_dd @ rotation_i
    jac_j[:, 1], jac_j[:, 2] = -rotation_j[:, 2], rotation_j[:, 1]
    jac_j[:, 3:] = dr_dd @ rotation_j
    return r, jac_i, jac_j


def bend_residuals_batch(
    world_from_i: np.ndarray, world_from_j: np.ndarray, jacobians: bool = True
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """`bend_residual` of N pose pairs at once: (N, 4, 4) each side -> r (N, 3) and, with
    ``jacobians``, dr/dξ_i and dr/dξ_j (N, 3, 6); the same formulas, vectorised."""
    rot_i, rot_j = world_from_i[:, :3, :3], world_from_j[:, :3, :3]
    x_i, d = rot_i[:, :, 0], world_from_j[:, :3, 3] - world_from_i[:, :3, 3]
    length = np.maximum(np.sqrt(np.einsum("nk,nk->n", d, d)), 1e-9)
    c = d / length[:, None]
    cx = np.einsum("nk,nk->n", c, x_i)
    r = rot_j[:, :, 0] + x_i - 2.0 * cx[:, None] * c
    if not jacobians:
        return r, None, None
    cc = c[:, :, None] * c[:, None, :]
    dr_dd = (-2.0 / length)[:, None, None] * ((cx[:, None, None] * _I3 + c[:, :, None] * x_i[:, None, :]) @ (_I3 - cc))
    turned_i = (_I3 - 2.0 * cc) @ rot_i
    jac_i = np.zeros((len(r), 3, 6))
    jac_j = np.zeros((len(r), 3, 6))
    jac_i[:, :, 1], jac_i[:, :, 2] = -turned_i[:, :, 2], turned_i[:, :, 1]
    jac_i[:, :, 3:] = -dr_dd @ rot_i
    jac_j[:, :, 1], jac_j[:, :, 2] = -rot_j[:, :, 2], rot_j[:, :, 1]
    jac_j[:, :, 3:] = dr_dd @ rot_j
    return r, jac_i, jac_j


class BendBatch:
    """The smooth-bend factors of one graph, evaluated together: gtsam calls each
    factor's Python error function in turn (~40 µs each, most of a 121-node chain's
    linearisation); the first call at a new set of values computes every factor's
    residual and Jacobians in one vectorised pass (`bend_residuals_batch`), the others
    read theirs. A cached entry is used only if both its poses are bit-for-bit the ones
    it was computed from, so the answer is that of the factor alone; inside
    `evaluating(values)` (the Python optimisers, `camchain.graph.optimizers`) it is
    used for those very values without comparing (a third of the cost of a call)."""

    def __init__(self) -> None:
        self.pairs: list[tuple[int, int]] = []
        # (the `evaluating` context it was computed in or None, pose bytes per factor or
        # None, r, jac_i, jac_j); replaced whole, never edited
        self._cache: tuple | None = None

    def add(self, key_i: int, key_j: int) -> int:
        self.pairs.append((key_i, key_j))
        return len(self.pairs) - 1

    def evaluate(self, index: int, values: gtsam.Values, jacobians) -> np.ndarray:  # type: ignore[no-untyped-def]
        cache = self._cache
        if _TRUSTED and values is _TRUSTED[-1][0]:  # inside `evaluating(values)`: no pose comparison
            context = _TRUSTED[-1][1]
            if cache is None or cache[0] != context or (jacobians is not None and cache[3] is None):
                cache = self._compute(values, jacobians is not None, context)
            if cache is not None:
                return self._answer(cache, index, jacobians)
        key_i, key_j = self.pairs[index]
        pose_i, pose_j = values.atPose3(key_i).matrix(), values.atPose3(key_j).matrix()
        stamp = pose_i.tobytes() + pose_j.tobytes()
        if cache is None or cache[1] is None or cache[1][index] != stamp or (jacobians is not None and cache[3] is None):
            cache = self._compute(values, jacobians is not None, None)
        if cache is None or cache[1][index] != stamp:  # values without every factor's keys
            return _error_alone(pose_i, pose_j, jacobians)
        return self._answer(cache, index, jacobians)

    @staticmethod
    def _answer(cache: tuple, index: int, jacobians) -> np.ndarray:  # type: ignore[no-untyped-def]
        if jacobians is not None:
            jacobians[0], jacobians[1] = cache[3][index], cache[4][index]
        return cache[2][index]

    def _compute(self, values: gtsam.Values, with_jacobians: bool, context: int | None):  # type: ignore[no-untyped-def]
        keys = {k for pair in self.pairs for k in pair}
        if not all(values.exists(k) for k in keys):
            return None
        pose = {k: values.atPose3(k).matrix() for k in keys}
        world_from_i = np.array([pose[a] for a, _ in self.pairs])
        world_from_j = np.array([pose[b] for _, b in self.pairs])
        r, jac_i, jac_j = bend_residuals_batch(world_from_i, world_from_j, with_jacobians)
        stamps = None if context is not None else [pose[a].tobytes() + pose[b].tobytes() for a, b in self.pairs]
        self._cache = (context, stamps, r, jac_i, jac_j)
        return self._cache


#: The values an optimiser is evaluating the graph at, and a number for that evaluation
#: (`evaluating`); the innermost last.
_TRUSTED: list[tuple[gtsam.Values, int]] = []
_CONTEXTS = itertools.count()


@contextlib.contextmanager
def evaluating(values: gtsam.Values) -> Iterator[None]:
    """Within it, bend factors called at ``values`` itself (the same Python object,
    which the caller holds and leaves unchanged throughout: one `graph.linearize` or
    `graph.error`) read their batch without comparing poses: each entry of the
    context computes the batch once, afresh."""
    _TRUSTED.append((values, next(_CONTEXTS)))
    try:
        yield
    finally:
        _TRUSTED.pop()


def _error_alone(pose_i: np.ndarray, pose_j: np.ndarray, jacobians) -> np.ndarray:  # type: ignore[no-untyped-def]
    if jacobians is None:  # gtsam asks for the error alone (the optimiser's cost): skip the Jacobians
        return _reflection_residual(pose_i[:3, 0], pose_j[:3, 0], pose_j[:3, 3] - pose_i[:3, 3])[0]
    r, jacobians[0], jacobians[1] = bend_residual(pose_i[:3, :3], pose_i[:3, 3], pose_j[:3, :3], pose_j[:3, 3])
    return r


def _error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians) -> np.ndarray:  # type: ignore[no-untyped-def]
    key_i, key_j = this.keys()
    return _error_alone(values.atPose3(key_i).matrix(), values.atPose3(key_j).matrix(), jacobians)


def smooth_bend_factor(
    key_i: int, key_j: int, sigma_rad: float, robust_k: float | None = 5.0, batch: BendBatch | None = None,
) -> gtsam.CustomFactor:
    """Factor pulling node j's axis towards node i's axis reflected about their chord
    (``robust_k`` None: plain Gaussian, as the Cramér–Rao bound needs). ``batch``: the
    graph's `BendBatch`, to evaluate its bend factors together (the same numbers)."""
    base = gtsam.noiseModel.Isotropic.Sigma(3, sigma_rad)
    noise = base if robust_k is None else gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Huber.Create(robust_k), base)
    if batch is None:
        return gtsam.CustomFactor(noise, [key_i, key_j], _error)
    index = batch.add(key_i, key_j)
    return gtsam.CustomFactor(noise, [key_i, key_j], lambda this, values, jac: batch.evaluate(index, values, jac))
