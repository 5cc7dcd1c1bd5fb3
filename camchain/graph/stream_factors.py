"""Factors and keys of the streaming localiser (`camchain.streaming`): one pose per
node per epoch, and the chain's static calibration shared by every epoch.

Keys. Per epoch k: X(k, i) the pose of node i, C(k, i) the world pose of node i's
camera, L(k, 3i + j) the world position of LED j of node i. Static: M(i) node i's
camera mount (node_from_cam), P(3i + j) LED j's position in its node's frame, K(i) node
i's camera calibration (when its spec states an intrinsics σ).

A real node's mount and LEDs differ from their calibration by an error that is the
same in every frame (a bias, not noise). The batch localiser can only widen each
frame's factors by the stated σ; over a sequence, the same bias seen as the chain
changes shape becomes observable, and holding it in one variable is what lets the
smoother estimate it (self-calibration) instead of averaging it away as if it were
noise (which would make the smoothed σ overconfident).
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from camchain.graph.tether_prior import BEND_SIGMA_FLOOR_RAD, bend_residual

#: An epoch's keys are index + epoch · EPOCH_STRIDE (3 LEDs per node: 3·nodes < stride).
EPOCH_STRIDE = 100_000
#: σ of the ties C = X·M and L = X·P (rad and m): how much a mount or an LED may flex from
#: one epoch to the next (vibration, heat): 1e-4 rad is 0.006° and 0.05 px at 500 px focal
#: length, 1e-4 m a tenth of a millimetre, far below the calibration σ the static variables
#: carry (0.2°, 0.5 mm). Tighter ties (1e-5, 3e-5) made the marginal covariances of
#: rendered sequences fail as ill-conditioned.
TIE_SIGMA = 1e-4


def pose_key(epoch: int, node: int) -> int:
    return gtsam.symbol("x", epoch * EPOCH_STRIDE + node)


def camera_key(epoch: int, node: int) -> int:
    return gtsam.symbol("c", epoch * EPOCH_STRIDE + node)


def led_key(epoch: int, node: int, led: int) -> int:
    return gtsam.symbol("l", epoch * EPOCH_STRIDE + 3 * node + led)


def mount_key(node: int) -> int:
    return gtsam.symbol("m", node)


def intrinsics_key(node: int) -> int:
    """K(i): node i's camera calibration (a Cal3DS2), static."""
    return gtsam.symbol("k", node)


def offset_key(node: int, led: int) -> int:
    return gtsam.symbol("p", 3 * node + led)


@dataclass(frozen=True)
class MotionModel:
    """How far a node may move between epochs Δt apart: at most the robot's speed, and
    its axis turns at most that speed times the tether's largest curvature (the
    simulator's dynamic scenario drives at 0.2 m/s; `LocaliserConfig.max_curvature_per_m`
    is 0.6 /m). Taken as the 1-σ of a per-axis displacement, σ = rate·Δt (a bounded
    speed, not a random walk: the displacement grows as Δt, not √Δt), floored at
    ``floor_s`` of motion (capture jitter, clock error)."""

    speed_m_s: float = 0.2
    turn_rad_s: float = 0.2 * 0.6
    floor_s: float = 0.02

    def sigmas(self, dt_s: float) -> np.ndarray:
        dt = max(abs(float(dt_s)), self.floor_s)
        return np.array([self.turn_rad_s * dt] * 3 + [self.speed_m_s * dt] * 3)

    def noise(self, dt_s: float) -> gtsam.noiseModel.Base:
        return gtsam.noiseModel.Diagonal.Sigmas(self.sigmas(dt_s))


def motion_factor(key_a: int, key_b: int, dt_s: float, model: MotionModel) -> gtsam.BetweenFactorPose3:
    """X(k−1, i) → X(k, i): no change expected, within the model's σ for Δt."""
    return gtsam.BetweenFactorPose3(key_a, key_b, gtsam.Pose3(), model.noise(dt_s))


def _mount_error(drift: gtsam.Pose3 | None):  # type: ignore[no-untyped-def]
    """e = Log((X·D·M)⁻¹·C): the camera sits on its node through the mount, its node
    moved by D (a constant) since the epoch's time."""

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list | None) -> np.ndarray:
        kx, km, kc = this.keys()
        x, m, c = values.atPose3(kx), values.atPose3(km), values.atPose3(kc)
        h_d = np.eye(6, order="F")
        if drift is not None:
            x = x.compose(drift, h_d)
            h_d = np.array(h_d, order="F")
        h_x, h_m = np.zeros((6, 6), order="F"), np.zeros((6, 6), order="F")
        xm = x.compose(m, h_x, h_m)
        h_a, h_c = np.zeros((6, 6), order="F"), np.zeros((6, 6), order="F")
        rel = xm.between(c, h_a, h_c)
        h_log = np.zeros((6, 6), order="F")
        err = gtsam.Pose3.Logmap(rel, h_log)
        if jacobians is not None:
            jacobians[0] = h_log @ h_a @ h_x @ h_d
            jacobians[1] = h_log @ h_a @ h_m
            jacobians[2] = h_log @ h_c
        return np.asarray(err, dtype=float).ravel()

    return error


def mount_tie(epoch: int, node: int, drift: gtsam.Pose3 | None = None) -> gtsam.CustomFactor:
    """C(k, i) = X(k, i)·D·M(i), to `TIE_SIGMA`; D (default none) is how far node i
    moved between the epoch's time and its camera's capture (`drift`)."""
    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(6, TIE_SIGMA),
                              [pose_key(epoch, node), mount_key(node), camera_key(epoch, node)], _mount_error(drift))


def led_tie(epoch: int, node: int, led: int) -> gtsam.NonlinearFactor:
    """L(k, 3i + j) = X(k, i)·P(3i + j), to `TIE_SIGMA`: gtsam's reference-frame factor, whose
    error is trans·global − local (here X·P − L, in the world frame; C++, no Python
    callback)."""
    return gtsam.ReferenceFrameFactorPoint3Pose3(offset_key(node, led), pose_key(epoch, node), led_key(epoch, node, led),
                                                 gtsam.noiseModel.Isotropic.Sigma(3, TIE_SIGMA))


def seen_led_key(epoch: int, cam: int, node: int, led: int) -> int:
    """Q(k, cam, 3i + j): LED j of node i where camera ``cam`` saw it, at its own capture
    time (a camera captured off the epoch's time sees the chain moved)."""
    return gtsam.symbol("q", (epoch * 10_000 + cam) * 10_000 + 3 * node + led)


def seen_led_epoch(key: int) -> int:
    return int(gtsam.Symbol(key).index() // 100_000_000)


def _moved_led_error(drift: gtsam.Pose3):  # type: ignore[no-untyped-def]
    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list | None) -> np.ndarray:
        kx, kp, kq = this.keys()
        h_d = np.zeros((6, 6), order="F")
        x = values.atPose3(kx).compose(drift, h_d)
        h_x, h_p = np.zeros((3, 6), order="F"), np.zeros((3, 3), order="F")
        world = x.transformFrom(values.atPoint3(kp), h_x, h_p)
        if jacobians is not None:
            jacobians[0] = h_x @ h_d
            jacobians[1] = h_p
            jacobians[2] = -np.eye(3)
        return np.asarray(world, dtype=float).ravel() - np.asarray(values.atPoint3(kq), dtype=float).ravel()

    return error


def moved_led_tie(epoch: int, cam: int, node: int, led: int, drift: gtsam.Pose3) -> gtsam.CustomFactor:
    """Q(k, cam, ·) = X(k, i)·D·P: the LED at camera ``cam``'s capture time, node i moved
    by D since the epoch's time (`drift`), to `TIE_SIGMA`."""
    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(3, TIE_SIGMA),
                              [pose_key(epoch, node), offset_key(node, led), seen_led_key(epoch, cam, node, led)],
                              _moved_led_error(drift))


def drift(twist: np.ndarray | None, dt_s: float) -> gtsam.Pose3 | None:
    """How far a node moving at ``twist`` (body frame, rad/s and m/s, gtsam order ω, v)
    moves in ``dt_s``: Exp(ξ·Δt), the constant-velocity step; None when it does not."""
    if twist is None or abs(dt_s) < 1e-6 or not np.any(twist):
        return None
    return gtsam.Pose3.Expmap(np.asarray(twist, dtype=float) * float(dt_s))


def bend_key(epoch: int, node: int) -> int:
    """B(k, i): the span from node i's bend residual at epoch k (a Point3)."""
    return gtsam.symbol("b", epoch * EPOCH_STRIDE + node)


#: How long the tether's bend stays the same: the curvature changes over its correlation
#: length (`camchain.graph.tether_prior.CURVATURE_LENGTH_M`, 3.5 m) and the tether moves
#: at most at the robot's speed (0.2 m/s): 17.5 s. A span's bend residual (the shape's
#: departure from an even bend, what the smooth-bend prior's σ describes) is a property
#: of the shape, so frames 0.1 s apart see the same residual, not a new draw of it.
SHAPE_TIME_S = 3.5 / 0.2


def _bend_offset_error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list | None) -> np.ndarray:
    """e = r(X_i, X_j) − B: the span's bend residual (`tether_prior.bend_residual`) is B."""
    key_i, key_j, key_b = this.keys()
    pose_i, pose_j = values.atPose3(key_i), values.atPose3(key_j)
    r, jac_i, jac_j = bend_residual(pose_i.rotation().matrix(), pose_i.translation(),
                                    pose_j.rotation().matrix(), pose_j.translation())
    if jacobians is not None:
        jacobians[0] = jac_i
        jacobians[1] = jac_j
        jacobians[2] = -np.eye(3)
    return r - np.asarray(values.atPoint3(key_b), dtype=float).ravel()


def bend_tie(epoch: int, node_i: int, node_j: int) -> gtsam.CustomFactor:
    """The span's bend residual at epoch k is B(k, i), to the clamps' coaxiality
    (`BEND_SIGMA_FLOOR_RAD`); B carries the smooth-bend prior's σ (`bend_offset_prior`)
    and changes between epochs only as the shape does (`bend_offset_drift`)."""
    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(3, BEND_SIGMA_FLOOR_RAD),
                              [pose_key(epoch, node_i), pose_key(epoch, node_j), bend_key(epoch, node_i)],
                              _bend_offset_error)


def bend_offset_prior(epoch: int, node: int, sigma_rad: float) -> gtsam.NonlinearFactor:
    """B ~ N(0, σ²) where a span's residual first enters (robust, as the batch prior: a
    genuine kink is fought only linearly beyond 5σ)."""
    noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(5.0),
                                           gtsam.noiseModel.Isotropic.Sigma(3, sigma_rad))
    return gtsam.PriorFactorPoint3(bend_key(epoch, node), np.zeros(3), noise)


def bend_offset_drift(epoch: int, node: int, dt_s: float, sigma_rad: float) -> gtsam.NonlinearFactor | None:
    """B(k−1, i) → B(k, i): the residual of a process of correlation time `SHAPE_TIME_S`
    and stationary σ changes by σ·√(2Δt/τ) (an Ornstein–Uhlenbeck step with ρ ≈ 1); None
    when Δt ≥ τ/2 (the shape has changed: a new, independent residual)."""
    if dt_s >= SHAPE_TIME_S / 2:
        return None
    step = sigma_rad * np.sqrt(2.0 * max(dt_s, 1e-3) / SHAPE_TIME_S)
    return gtsam.BetweenFactorPoint3(bend_key(epoch - 1, node), bend_key(epoch, node), np.zeros(3),
                                     gtsam.noiseModel.Isotropic.Sigma(3, step))
