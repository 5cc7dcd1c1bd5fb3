import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camchain.camera import CameraModel, flat_port_distortion, rpi_v2_camera
from camchain.errors import ConfigError

CAM = rpi_v2_camera()


def random_points(rng, n=50):
    return rng.uniform([-0.35, -0.25, 0.5], [0.35, 0.25, 4.0], (n, 3))


def test_default_camera_is_rpi_v2_in_water():
    assert CAM.size == (640, 480)
    assert CAM.fx == pytest.approx(530.0 * 1.333)
    assert CAM.dist[0] > 0.2  # pincushion from the flat port


def test_project_matches_opencv():
    pts = random_points(np.random.default_rng(0))
    ours = CAM.project(pts)
    theirs = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), CAM.K, CAM.dist)[0].reshape(-1, 2)
    np.testing.assert_allclose(ours, theirs, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.4, 0.4), st.floats(-0.3, 0.3), st.floats(0.2, 10.0))
def test_project_unproject_round_trip(x, y, z):
    point = np.array([[x * z, y * z, z]])
    uv = CAM.project(point)
    ray = CAM.unproject(uv)
    np.testing.assert_allclose(ray[0, :2], [x, y], atol=1e-9)


def test_jacobian_against_numerical_derivative():
    pts = random_points(np.random.default_rng(1), 10)
    jac = CAM.project_jacobian(pts)
    h = 1e-6
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        numeric = (CAM.project(pts + step) - CAM.project(pts - step)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], numeric, rtol=1e-5, atol=1e-4)


def test_flat_port_distortion_matches_snell():
    k1, k2 = flat_port_distortion()
    n = 1.333
    for x in (0.1, 0.3, 0.45):
        exact = np.tan(np.arcsin(n * np.sin(np.arctan(x)))) / n
        assert x * (1 + k1 * x**2 + k2 * x**4) == pytest.approx(exact, rel=2e-3)


def test_scaling_keeps_field_of_view():
    small = CAM.scaled(320, 240)
    assert small.fx == pytest.approx(CAM.fx / 2)
    p = np.array([[0.1, -0.05, 1.0]])
    np.testing.assert_allclose((small.project(p) + 0.5) * 2 - 0.5, CAM.project(p), atol=1e-9)


def test_points_behind_project_to_nan():
    assert np.all(np.isnan(CAM.project(np.array([[0.0, 0.0, -1.0]]))))


@pytest.mark.parametrize(
    "kwargs",
    [dict(width=0, height=480, fx=500, fy=500, cx=1, cy=1),
     dict(width=640, height=480, fx=-5, fy=500, cx=1, cy=1),
     dict(width=640, height=480, fx=500, fy=500, cx=1, cy=1, dist=[1, 2, 3])],
)
def test_bad_camera_is_rejected(kwargs):
    with pytest.raises(ConfigError):
        CameraModel(**kwargs)


def test_shape_check_is_clear():
    with pytest.raises(ConfigError, match=r"\(N, 3\)"):
        CAM.project(np.zeros((3, 2)))
