"""The streaming smoother's LED-pixel factors (`camchain.streaming.Localiser`): per epoch,
each camera C(k, i) and each seen LED L(k, ·), tied to their nodes, and one projection
factor per pixel.

Two forms. With the static calibration in the smoother (the default), the ties go
through the static mount M(i), LED offset P and intrinsics K(i) shared by every epoch
(`camchain.graph.stream_factors`). With the calibration on its own, slower loop
(``Localiser(calibrate_every=N)``, `camchain.stream_calib`), the per-epoch factors hold
it at its latest estimate, its uncertainty kept as the tie's σ: C(k, i) = X(k, i)·M̂(i)
to M̂'s covariance (the intrinsics' folded into its rotation, as a single frame's solve
does), L = X·P̂ to P̂'s σ, the pixels through K̂(i); the first form of the same epoch is
recorded for the calibration loop. The held form treats the calibration's error as new
in every epoch (it is the same), so it is honest within an epoch, not across the window.
"""

from __future__ import annotations

import gtsam
import numpy as np

from camchain.geometry import transform_points
from camchain.graph.bundle import LedObservation
from camchain.graph.solve import HUBER_K, pose3
from camchain.graph.stream_factors import (
    TIE_SIGMA, camera_key, drift, intrinsics_key, led_key, led_tie, moved_led_tie, mount_key, mount_tie, offset_key,
    pose_key, seen_led_key,
)


class ObservationFactors:
    """`camchain.streaming.Localiser`'s pixel factors (a mixin: it uses the localiser's
    chain, config, values, twists, camera model and calibration loop ``_held``).
    ``full=True`` builds the static-calibration form even when the calibration is held
    (what `stream_calib.CalibrationLoop` records)."""

    def _held_now(self, full: bool) -> bool:
        return self._held is not None and not full  # type: ignore[attr-defined]

    def _exists(self, key: int, values: gtsam.Values, full: bool = False) -> bool:
        """Whether ``key`` is already a variable: of this build, of the smoother (not
        for a ``full`` build of a past epoch, which makes its own), or of the held
        calibration."""
        held = self._held  # type: ignore[attr-defined]
        return (values.exists(key) or (not full and self._values.exists(key))  # type: ignore[attr-defined]
                or (held is not None and held.values.exists(key)))

    def _static_values(self, key: int, values: gtsam.Values) -> gtsam.Values:
        if values.exists(key):
            return values
        held = self._held  # type: ignore[attr-defined]
        return held.values if held is not None and held.values.exists(key) else self._values  # type: ignore[attr-defined]

    def _add_observations(self, epoch: int, obs: list[LedObservation], poses: dict[int, np.ndarray],
                          graph: gtsam.NonlinearFactorGraph, values: gtsam.Values,
                          delays: dict[int, float] | None = None, full: bool = False) -> None:
        """Projection factors C(k, cam) → L(k, led) for ``obs``, with the camera and LED
        variables (tied to their nodes through the static mount and offset) they need.
        A camera that captured ``delays[cam]`` s off the epoch's time saw every node moved
        on by its constant-velocity step (`stream_factors.drift`, the velocity of the
        last two epochs): its camera pose and the LEDs it saw (copies Q of its own) are
        tied there."""
        twists = self._twists[epoch]  # type: ignore[attr-defined]
        moved: dict[tuple[int, int], gtsam.Pose3] = {}  # (camera, node) -> that node's drift
        for o in obs:
            step = drift(twists.get(o.node_id), (delays or {}).get(o.cam_id, 0.0))
            if step is not None and twists.get(o.cam_id) is not None:
                moved[(o.cam_id, o.node_id)] = step
        for cam in sorted({o.cam_id for o in obs}):
            own = drift(twists.get(cam), (delays or {}).get(cam, 0.0))
            self._add_camera(epoch, cam, poses, graph, values, own if any(c == cam for c, _ in moved) else None, full)
        for node, k in sorted({(o.node_id, o.led_index) for o in obs if (o.cam_id, o.node_id) not in moved}):
            self._add_led(epoch, node, k, poses, graph, values, None, full)
        for (cam, node), step in moved.items():
            for k in sorted({o.led_index for o in obs if (o.cam_id, o.node_id) == (cam, node)}):
                self._add_led(epoch, node, k, poses, graph, values, (cam, step), full)
        huber = gtsam.noiseModel.mEstimator.Huber.Create(HUBER_K)
        for o in obs:
            noise = gtsam.noiseModel.Isotropic.Sigma(2, float(o.sigma_px))
            if self.config.robust:  # type: ignore[attr-defined]
                noise = gtsam.noiseModel.Robust.Create(huber, noise)
            uv, cam_key = np.asarray(o.uv_px, dtype=float), camera_key(epoch, o.cam_id)
            led = (seen_led_key(epoch, o.cam_id, o.node_id, o.led_index) if (o.cam_id, o.node_id) in moved
                   else led_key(epoch, o.node_id, o.led_index))
            if self._held_now(full):
                graph.add(gtsam.GenericProjectionFactorCal3DS2(uv, noise, cam_key, led, self._held.lens(o.cam_id)))  # type: ignore[attr-defined]
            elif self._exists(intrinsics_key(o.cam_id), values):
                graph.add(gtsam.GeneralSFMFactor2Cal3DS2(uv, noise, cam_key, led, intrinsics_key(o.cam_id)))
            else:
                graph.add(gtsam.GenericProjectionFactorCal3DS2(uv, noise, cam_key, led, self._cal))  # type: ignore[attr-defined]

    def _add_camera(self, epoch: int, cam: int, poses: dict[int, np.ndarray], graph: gtsam.NonlinearFactorGraph,
                    values: gtsam.Values, step: gtsam.Pose3 | None = None, full: bool = False) -> None:
        """C(k, cam), tied to its node through the static mount M(cam) (prior: the stated
        σ, floored at `TIE_SIGMA`), or through the nominal mount when the spec states it
        exact (σ 0: a variable would only make the system ill-conditioned); held, through
        M̂(cam) to its covariance."""
        if self._exists(camera_key(epoch, cam), values, full):
            return
        spec = self.chain.nodes[cam]  # type: ignore[attr-defined]
        # The intrinsics a variable of their own (`_add_intrinsics`) or folded into the
        # mount's rotation σ, as a single frame's solve does.
        own_intrinsics = self._add_intrinsics(cam, graph, values) if not self._held_now(full) else False
        rotation_sigma = (spec.mount_sigma_rad if own_intrinsics
                          else spec.mount_rotation_sigma_rad(self.chain.camera))  # type: ignore[attr-defined]
        moved = np.eye(4) if step is None else step.matrix()  # the node's drift to the capture time
        if rotation_sigma <= 0 and spec.mount_sigma_m <= 0:
            values.insert(camera_key(epoch, cam), pose3(poses[cam] @ moved @ spec.node_from_cam))
            graph.add(gtsam.BetweenFactorPose3(pose_key(epoch, cam), camera_key(epoch, cam),
                                               pose3(moved @ spec.node_from_cam),
                                               gtsam.noiseModel.Isotropic.Sigma(6, TIE_SIGMA)))
            return
        if self._held_now(full):
            mount, cov = self._held.mount(cam)  # type: ignore[attr-defined]
            values.insert(camera_key(epoch, cam), pose3(poses[cam] @ moved @ mount))
            graph.add(gtsam.BetweenFactorPose3(pose_key(epoch, cam), camera_key(epoch, cam), pose3(moved @ mount),
                                               gtsam.noiseModel.Gaussian.Covariance(cov + TIE_SIGMA**2 * np.eye(6))))
            return
        if not self._exists(mount_key(cam), values):
            values.insert(mount_key(cam), pose3(spec.node_from_cam))
            graph.add(gtsam.PriorFactorPose3(mount_key(cam), pose3(spec.node_from_cam),
                                             gtsam.noiseModel.Diagonal.Sigmas(mount_sigmas(spec, rotation_sigma))))
        values.insert(camera_key(epoch, cam), pose3(poses[cam] @ moved @ self._static_pose(mount_key(cam), values)))
        graph.add(mount_tie(epoch, cam, step))

    def _add_intrinsics(self, cam: int, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> bool:
        """K(cam): the camera's own calibration (fx, fy, s, u0, v0, k1, k2, p1, p2), a
        static variable about the chain's model with the spec's focal and principal
        point σ (skew and distortion held: 1e-6), when it states either; True if so. A
        focal error moves an off-axis LED by σ_f·r, which no mount turn can explain:
        repeated every frame, only a variable of its own keeps it from biasing the mount."""
        spec = self.chain.nodes[cam]  # type: ignore[attr-defined]
        if spec.focal_sigma_frac <= 0 and spec.principal_sigma_px <= 0:
            return False
        if not self._exists(intrinsics_key(cam), values):
            values.insert(intrinsics_key(cam), self._cal)  # type: ignore[attr-defined]
            graph.add(gtsam.PriorFactorCal3DS2(intrinsics_key(cam), self._cal,  # type: ignore[attr-defined]
                                               gtsam.noiseModel.Diagonal.Sigmas(intrinsics_sigmas(self.chain, cam))))  # type: ignore[attr-defined]
        return True

    def _add_led(self, epoch: int, node: int, k: int, poses: dict[int, np.ndarray], graph: gtsam.NonlinearFactorGraph,
                 values: gtsam.Values, seen: tuple[int, gtsam.Pose3] | None = None, full: bool = False) -> None:
        """L(k, ·), tied to its node through the static offset P (prior: the stated σ,
        floored at `TIE_SIGMA`), or at its nominal place when the spec states it exact,
        or (held) at P̂ to its σ; ``seen`` (camera, drift): the copy Q where that camera
        saw it, its node moved on."""
        key = led_key(epoch, node, k) if seen is None else seen_led_key(epoch, seen[0], node, k)
        if self._exists(key, values, full):
            return
        spec = self.chain.nodes[node]  # type: ignore[attr-defined]
        moved = np.eye(4) if seen is None else seen[1].matrix()
        nominal = np.asarray(spec.led_positions_in_node[k], dtype=float)
        if spec.led_sigma_m <= 0 or self._held_now(full):
            place, sigma = (nominal, TIE_SIGMA) if spec.led_sigma_m <= 0 else self._held.offset(node, k)  # type: ignore[attr-defined]
            in_node = transform_points(moved, np.asarray(place, dtype=float)[None])[0]
            values.insertPoint3(key, transform_points(poses[node], in_node[None])[0])
            rng = float(np.linalg.norm(in_node))
            graph.add(gtsam.BearingRangeFactor3D(pose_key(epoch, node), key, gtsam.Unit3(gtsam.Point3(*in_node)), rng,
                                                 gtsam.noiseModel.Diagonal.Sigmas(
                                                     np.array([sigma / rng] * 2 + [sigma]))))
            return
        if not self._exists(offset_key(node, k), values):
            values.insertPoint3(offset_key(node, k), nominal)
            graph.add(gtsam.PriorFactorPoint3(offset_key(node, k), nominal,
                                              gtsam.noiseModel.Isotropic.Sigma(3, led_sigma(spec))))
        offset = self._static_values(offset_key(node, k), values).atPoint3(offset_key(node, k))
        values.insertPoint3(key, transform_points(poses[node] @ moved, np.asarray(offset)[None])[0])
        graph.add(led_tie(epoch, node, k) if seen is None else moved_led_tie(epoch, seen[0], node, k, seen[1]))

    def _static_pose(self, key: int, values: gtsam.Values) -> np.ndarray:
        return self._static_values(key, values).atPose3(key).matrix()


def mount_sigmas(spec, rotation_sigma_rad: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """M(i)'s prior σ (ω rad, v m): the stated σ, floored at `TIE_SIGMA`."""
    return np.array([max(rotation_sigma_rad, TIE_SIGMA)] * 3 + [max(spec.mount_sigma_m, TIE_SIGMA)] * 3)


def led_sigma(spec) -> float:  # type: ignore[no-untyped-def]
    """P's prior σ (m, per axis): the stated σ, floored at `TIE_SIGMA`."""
    return max(spec.led_sigma_m, TIE_SIGMA)


def static_priors(chain, cal: gtsam.Cal3DS2) -> list[tuple[int, object, np.ndarray]]:  # type: ignore[no-untyped-def]
    """Every static variable the chain's spec makes (as the static-form factors make
    them, `ObservationFactors`): (key, its nominal value, its prior covariance)."""
    out: list[tuple[int, object, np.ndarray]] = []
    for node, spec in enumerate(chain.nodes):
        if spec.has_camera:
            own = spec.focal_sigma_frac > 0 or spec.principal_sigma_px > 0
            rotation = spec.mount_sigma_rad if own else spec.mount_rotation_sigma_rad(chain.camera)
            if own:
                out.append((intrinsics_key(node), cal, np.diag(intrinsics_sigmas(chain, node) ** 2)))
            if rotation > 0 or spec.mount_sigma_m > 0:
                out.append((mount_key(node), pose3(spec.node_from_cam), np.diag(mount_sigmas(spec, rotation) ** 2)))
        if spec.led_sigma_m > 0:
            for k, nominal in enumerate(np.asarray(spec.led_positions_in_node, dtype=float)):
                out.append((offset_key(node, k), nominal, led_sigma(spec) ** 2 * np.eye(3)))
    return out


def intrinsics_sigmas(chain, cam: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """K(cam)'s prior σ (fx, fy, s, u0, v0, k1, k2, p1, p2: px, and 1 for the
    distortion): the spec's focal and principal-point σ, skew and distortion held (1e-6)."""
    spec, cam_model = chain.nodes[cam], chain.camera
    sigma_f = max(spec.focal_sigma_frac, 1e-9)
    sigma_c = max(spec.principal_sigma_px, 1e-6)
    return np.array([sigma_f * cam_model.fx, sigma_f * cam_model.fy, 1e-6, sigma_c, sigma_c] + [1e-6] * 4)
