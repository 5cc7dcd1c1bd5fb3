"""The P3P covariance against Monte Carlo, and its likelihood extent on known cases."""

import numpy as np
import pytest

from camchain.camera import rpi_v2_camera
from camchain.geometry import make_pose, rotation_angle_rad, rotation_from_rotvec, rotvec_from_rotation, transform_points
from camchain.spec import default_led_positions
from camchain.vision.pnp import near_double_roots, p3p_solutions
from camchain.vision.pnp_covariance import likelihood_extent_rad, pose_covariance

CAM = rpi_v2_camera()
LEDS = default_led_positions()
# cam_from_node rotation of a face-on view: node x (the tether, LEDs facing −x) along the optical axis.
FACE_ON = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def test_the_extent_is_first_order_where_that_holds_and_second_order_where_not():
    u, w = np.array([3.0, 4.0]), np.zeros(2)
    assert likelihood_extent_rad(u, w) == pytest.approx(0.2)  # 1/|u|
    assert likelihood_extent_rad(np.zeros(2), np.array([0.0, 400.0])) == pytest.approx(0.05)  # |w|^-1/2
    # A root of a mirrored pair, θ from face-on, |w|θ² < 1: the other side reaches past −2θ.
    w, theta = np.array([0.0, 100.0]), 0.05
    assert likelihood_extent_rad(2 * w * theta, w) > 2 * theta


def _tilt_errors(tilt_deg, led_sigma_m, sigma_px, trials=150, seed=0):
    """Per-axis rotation error of the P3P root nearest the truth (node frame), and the
    honest and first-order σ stated for it."""
    rng = np.random.default_rng(seed)
    truth = make_pose(FACE_ON @ rotation_from_rotvec(np.deg2rad([0.0, tilt_deg, 0.0])), np.array([0.02, -0.01, 1.0]))
    errors, honest, linear = [], [], []
    for _ in range(trials):
        built = LEDS + rng.normal(0.0, led_sigma_m, LEDS.shape)
        uv = CAM.project(transform_points(truth, built)) + rng.normal(0.0, sigma_px, (3, 2))
        roots = p3p_solutions(LEDS, uv, CAM)
        roots += near_double_roots(LEDS, uv, CAM, np.full(3, sigma_px), roots)
        if not roots:
            continue
        best = min(roots, key=lambda r: rotation_angle_rad(truth[:3, :3].T @ r[:3, :3]))
        errors.append(rotvec_from_rotation(truth[:3, :3].T @ best[:3, :3]))
        honest.append(np.sqrt(np.diag(pose_covariance(best, LEDS, CAM, np.full(3, sigma_px), led_sigma_m, widen=True))[:3]))
        linear.append(np.sqrt(np.diag(pose_covariance(best, LEDS, CAM, np.full(3, sigma_px), led_sigma_m))[:3]))
    return np.array(errors), np.array(honest), np.array(linear)


def test_a_face_on_triplets_tilt_sigma_covers_its_monte_carlo_spread():
    # LEDs 0.5 mm off their spec, 0.09 px centroids, 1 m: the tilt is second order.
    errors, honest, linear = _tilt_errors(0.0, 5e-4, 0.09)
    rms = np.sqrt(np.mean(errors**2, axis=0))
    # Measured over seeds 0–2: RMS/σ 1.18–1.34 (the tails of a non-Gaussian error) against
    # first order's 1.49–1.68.
    assert np.all(rms[1:] <= 1.4 * np.median(honest, axis=0)[1:])
    assert np.all(rms[1:] > 1.4 * np.median(linear, axis=0)[1:])
    # Roll about the line of sight stays first order, and stays honest.
    assert rms[0] <= 1.2 * np.median(honest[:, 0])


def test_a_clearly_tilted_view_keeps_its_first_order_sigma():
    _, honest, linear = _tilt_errors(35.0, 2e-4, 0.09, trials=40)
    np.testing.assert_allclose(np.median(honest, axis=0), np.median(linear, axis=0), rtol=0.15)
