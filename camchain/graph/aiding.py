"""Aiding-sensor factors on node poses ``X(id)`` = ``world_from_node`` (world z up).

Each function builds one gtsam factor from one reading and its stated 1-σ (noise ⊕
bias: the localiser knows the bias's spread, not its value). Jacobians are analytic,
with respect to gtsam's right perturbation of Pose3, tangent (rotation, translation):
    R ← R·Exp(δω),   t ← t + R·δt.

- `gravity_factor`: a node accelerometer's gravity direction, gtsam's native
  ``AttitudeFactorPose3`` (error = the Unit3 tangent between ``R·b_measured`` and
  world up; Forster et al., "On-Manifold Preintegration", T-RO 2017, §VI uses the
  same gravity-direction residual).
- `depth_factor`: a pressure sensor's depth, error ``t_z − z_measured``.
- `heading_factor`: the robot's gyro heading, error ``wrap(ψ(R) − ψ_measured)`` with
  ψ = atan2(R₁₀, R₀₀), the ZYX (aerospace) yaw of the node's x axis.
- `chord_factor`: the tether's inextensibility, a hinge ``max(0, ‖t_b − t_a‖ − L)``
  (L the arc length between the nodes: a chord is never longer than its arc); zero
  error and zero Jacobian while slack, linear beyond (an exact penalty for the
  inequality, Nocedal & Wright, Numerical Optimization, 2nd ed., §17.2).

`aiding_factors` turns `camchain.aiding.AidingReadings` into the ``extra_factors``
hook of `camchain.localise`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from camchain.aiding import (
    SENSOR_MODEL,
    AidingKind,
    AidingReadings,
    SensorModel,
    parse_aiding,
)
from camchain.errors import ConfigError
from camchain.graph.solve import ExtraFactors
from camchain.spec import ChainSpec

WORLD_UP = np.array([0.0, 0.0, 1.0])


def _positive(sigma: float, what: str) -> float:
    if not (np.isfinite(sigma) and sigma > 0):
        raise ConfigError(f"{what} σ must be positive and finite, got {sigma!r}")
    return float(sigma)


def gravity_factor(key: int, up_in_node: np.ndarray, sigma_rad: float) -> gtsam.NonlinearFactor:
    """Tilt (roll and pitch) of node ``key`` from a measured up direction.

    up_in_node : (3,) world up (the accelerometer's specific force at rest, −g)
        expressed in the node frame; any length > 0
    sigma_rad : 1-σ per axis of the direction's 2-dof tangent error
    """
    up = np.asarray(up_in_node, dtype=float).reshape(-1)
    if up.shape != (3,) or not np.all(np.isfinite(up)) or np.linalg.norm(up) < 1e-9:
        raise ConfigError(f"up_in_node must be a finite non-zero 3-vector, got {up_in_node!r}")
    noise = gtsam.noiseModel.Isotropic.Sigma(2, _positive(sigma_rad, "accelerometer"))
    # AttitudeFactor's error is nRef.error(R·bMeasured): zero when R maps the measured
    # body direction onto the world reference.
    return gtsam.AttitudeFactorPose3(key, gtsam.Unit3(WORLD_UP), noise, gtsam.Unit3(up / np.linalg.norm(up)))


def depth_error(pose: gtsam.Pose3, z_world_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(1,) error t_z − z and its (1, 6) Jacobian: ∂t_z/∂δt = third row of R."""
    rotation = pose.rotation().matrix()
    jac = np.zeros((1, 6))
    jac[0, 3:] = rotation[2, :]
    return np.array([pose.translation()[2] - z_world_m]), jac


def depth_factor(key: int, z_world_m: float, sigma_m: float) -> gtsam.NonlinearFactor:
    """The world z of node ``key``'s origin, from its pressure sensor."""
    if not np.isfinite(z_world_m):
        raise ConfigError(f"depth reading must be finite, got {z_world_m!r}")
    noise = gtsam.noiseModel.Isotropic.Sigma(1, _positive(sigma_m, "depth"))
    z = float(z_world_m)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list[np.ndarray] | None) -> np.ndarray:
        err, jac = depth_error(values.atPose3(this.keys()[0]), z)
        if jacobians is not None:
            jacobians[0] = jac
        return err

    return gtsam.CustomFactor(noise, [key], error)


def wrap_angle(angle_rad: float) -> float:
    """Angle in [−π, π)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def yaw_of(rotation: np.ndarray) -> float:
    """ZYX yaw ψ = atan2(R₁₀, R₀₀) of a (3, 3) world_from_body rotation, rad."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def heading_error(pose: gtsam.Pose3, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """(1,) wrapped yaw error and its (1, 6) Jacobian.

    With R ← R·Exp(δω) the first column moves by R·(δω × e₁) = R₁·δω_z − R₂·δω_y
    (Rₖ the k-th column), and dψ = (R₀₀·dR₁₀ − R₁₀·dR₀₀)/(R₀₀² + R₁₀²).
    """
    r = pose.rotation().matrix()
    a, b = r[1, 0], r[0, 0]
    norm2 = max(a * a + b * b, 1e-12)  # x axis vertical: heading undefined, keep finite
    jac = np.zeros((1, 6))
    jac[0, 1] = -(b * r[1, 2] - a * r[0, 2]) / norm2
    jac[0, 2] = (b * r[1, 1] - a * r[0, 1]) / norm2
    return np.array([wrap_angle(yaw_of(r) - yaw_rad)]), jac


def heading_factor(key: int, yaw_rad: float, sigma_rad: float) -> gtsam.NonlinearFactor:
    """The yaw of node ``key`` (the robot) from its gyro / AHRS heading."""
    if not np.isfinite(yaw_rad):
        raise ConfigError(f"heading reading must be finite, got {yaw_rad!r}")
    noise = gtsam.noiseModel.Isotropic.Sigma(1, _positive(sigma_rad, "heading"))
    yaw = float(yaw_rad)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list[np.ndarray] | None) -> np.ndarray:
        err, jac = heading_error(values.atPose3(this.keys()[0]), yaw)
        if jacobians is not None:
            jacobians[0] = jac
        return err

    return gtsam.CustomFactor(noise, [key], error)


def chord_error(pose_a: gtsam.Pose3, pose_b: gtsam.Pose3, span_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(1,) hinge error max(0, d − L), d = ‖t_b − t_a‖, and its (1, 6) Jacobians for a
    and b: ∂d/∂δt_b = uᵀR_b, ∂d/∂δt_a = −uᵀR_a, u the unit chord; zero while slack."""
    delta = pose_b.translation() - pose_a.translation()
    dist = float(np.linalg.norm(delta))
    jac_a, jac_b = np.zeros((1, 6)), np.zeros((1, 6))
    if dist <= span_m or dist < 1e-12:
        return np.zeros(1), jac_a, jac_b
    unit = delta / dist
    jac_a[0, 3:] = -unit @ pose_a.rotation().matrix()
    jac_b[0, 3:] = unit @ pose_b.rotation().matrix()
    return np.array([dist - span_m]), jac_a, jac_b


def chord_factor(key_a: int, key_b: int, span_m: float, sigma_m: float) -> gtsam.NonlinearFactor:
    """Nodes ``key_a`` and ``key_b`` are at most ``span_m`` apart (the tether between
    them); ``sigma_m`` is the softness of the limit (clamp tolerance, stretch)."""
    if not (np.isfinite(span_m) and span_m > 0):
        raise ConfigError(f"chord span must be positive, got {span_m!r}")
    noise = gtsam.noiseModel.Isotropic.Sigma(1, _positive(sigma_m, "chord"))
    span = float(span_m)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list[np.ndarray] | None) -> np.ndarray:
        keys = this.keys()
        err, jac_a, jac_b = chord_error(values.atPose3(keys[0]), values.atPose3(keys[1]), span)
        if jacobians is not None:
            jacobians[0], jacobians[1] = jac_a, jac_b
        return err

    return gtsam.CustomFactor(noise, [key_a, key_b], error)


def aiding_factors(
    readings: AidingReadings,
    chain: ChainSpec,
    kinds: Sequence[AidingKind | str],
    model: SensorModel = SENSOR_MODEL,
) -> ExtraFactors:
    """The `ExtraFactors` hook for `camchain.localise`: for the nodes in the graph, a
    gravity factor per accelerometer reading, a depth factor per pressure reading, a
    heading factor on the robot, and a chord hinge between consecutive nodes, each
    only if its kind is in ``kinds``."""
    chosen = set(parse_aiding(list(kinds)))
    z_base = float(chain.world_from_base[2, 3])
    arc = chain.arc_lengths_m
    if AidingKind.HEADING in chosen and readings.robot_heading_rad is None:
        raise ConfigError("heading aiding asked for but there is no robot heading reading")

    def factors(node_ids: Sequence[int]) -> Iterable[gtsam.NonlinearFactor]:
        ids = sorted({int(n) for n in node_ids})
        out: list[gtsam.NonlinearFactor] = []
        for node in ids:
            if node == 0:
                continue  # the base is surveyed
            if AidingKind.ACCEL in chosen and node in readings.up_in_node:
                out.append(gravity_factor(X(node), readings.up_in_node[node], model.accel_sigma_rad))
            if AidingKind.DEPTH in chosen and node in readings.depth_below_base_m:
                depth = readings.depth_below_base_m[node]
                out.append(depth_factor(X(node), z_base - depth, model.depth_sigma_m(depth)))
        if AidingKind.HEADING in chosen and chain.robot_id in ids and readings.robot_heading_rad is not None:
            out.append(heading_factor(X(chain.robot_id), readings.robot_heading_rad, model.heading_sigma_rad))
        if AidingKind.CHORD in chosen:
            for a, b in zip(ids[:-1], ids[1:]):
                out.append(chord_factor(X(a), X(b), float(arc[b] - arc[a]), model.chord_sigma_m))
        return out

    return factors
