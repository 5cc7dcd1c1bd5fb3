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


def _error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians) -> np.ndarray:  # type: ignore[no-untyped-def]
    key_i, key_j = this.keys()
    pose_i, pose_j = values.atPose3(key_i).matrix(), values.atPose3(key_j).matrix()
    if jacobians is None:  # gtsam asks for the error alone (the optimiser's cost): skip the Jacobians
        return _reflection_residual(pose_i[:3, 0], pose_j[:3, 0], pose_j[:3, 3] - pose_i[:3, 3])[0]
    r, jacobians[0], jacobians[1] = bend_residual(pose_i[:3, :3], pose_i[:3, 3], pose_j[:3, :3], pose_j[:3, 3])
    return r


def smooth_bend_factor(
    key_i: int, key_j: int, sigma_rad: float, robust_k: float | None = 5.0
) -> gtsam.CustomFactor:
    """Factor pulling node j's axis towards node i's axis reflected about their chord
    (``robust_k`` None: plain Gaussian, as the Cramér–Rao bound needs)."""
    base = gtsam.noiseModel.Isotropic.Sigma(3, sigma_rad)
    noise = base if robust_k is None else gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Huber.Create(robust_k), base)
    return gtsam.CustomFactor(noise, [key_i, key_j], _error)
