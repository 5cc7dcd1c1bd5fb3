"""Flex readings from a centreline and compare_flex (camchain/flex_readings.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from camchain.errors import FlexError
from camchain.flex.readings import best_fit_plane, compare_flex, simulate_readings


def _arc(radius_m: float, length_m: float, *, left: bool = True, step_m: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    """A planar arc in world z = 0 leaving the origin along +x, turning left (towards +y)."""
    s = np.linspace(0.0, length_m, int(round(length_m / step_m)) + 1)
    sign = 1.0 if left else -1.0
    pts = np.column_stack([radius_m * np.sin(s / radius_m), sign * radius_m * (1 - np.cos(s / radius_m)), np.zeros_like(s)])
    return pts, s


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def test_straight_tether_reads_zero_and_is_found_exactly():
    s = np.linspace(0.0, 5.0, 501)
    pts = np.column_stack([s, np.zeros_like(s), np.zeros_like(s)])
    readings = simulate_readings(pts, s, rng=np.random.default_rng(0), sigma_rad=0.0)
    np.testing.assert_allclose(readings.theta_true_rad, 0.0, atol=1e-12)
    out = compare_flex(pts, s, rng=np.random.default_rng(0), sigma_deg=0.0)
    assert out["error_world_norm_m"] < 1e-9
    assert out["layout"]["n_sensors"] == 49  # (5 − 0.072) / 0.1


def test_readings_are_the_central_angles_with_the_thesis_sign():
    radius = 4.0
    pts, s = _arc(radius, 6.0, left=False)  # turning right seen from +z: clockwise, towards plane +x
    readings = simulate_readings(pts, s, rng=np.random.default_rng(0), sigma_rad=0.0)
    np.testing.assert_allclose(readings.theta_true_rad, 0.05537 / radius, rtol=1e-6)
    left = simulate_readings(*_arc(radius, 6.0, left=True), rng=np.random.default_rng(0), sigma_rad=0.0)
    np.testing.assert_allclose(left.theta_true_rad, -0.05537 / radius, rtol=1e-6)
    # plane frame: y along the base tangent (+x world), normal up, x = y × n = −y world
    np.testing.assert_allclose(readings.plane.world_from_plane, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-9)


def test_noise_has_the_requested_spread():
    pts, s = _arc(3.0, 20.0)
    readings = simulate_readings(pts, s, rng=np.random.default_rng(4), sigma_rad=math.radians(3.1))
    residual = readings.theta_measured_rad - readings.theta_true_rad
    assert np.degrees(residual.std()) == pytest.approx(3.1, rel=0.15)
    uniform = simulate_readings(pts, s, rng=np.random.default_rng(4), sigma_rad=0.02, noise="uniform")
    assert np.max(np.abs(uniform.theta_measured_rad - uniform.theta_true_rad)) <= 0.02


def test_arc_method_recovers_a_tilted_circle_in_3d():
    # a planar arc rotated out of the horizontal: the plane is found, method 1 with the
    # tangent junction follows the circle, and the 3D lift lands on the true end
    pts, s = _arc(2.5, 6.0)
    rot = _rotation(np.array([1.0, 2.0, 0.5]), 0.7)
    world = pts @ rot.T + np.array([1.0, -2.0, 3.0])
    plane = best_fit_plane(world, s)
    assert plane.rms_out_of_plane_m < 1e-9
    out = compare_flex(world, s, rng=np.random.default_rng(0), sigma_deg=0.0, method=1, lead_in_m=0.0)
    assert out["error_plane_norm_m"] < 2e-3
    assert out["error_world_norm_m"] == pytest.approx(out["error_plane_norm_m"], abs=1e-9)
    np.testing.assert_allclose(out["estimated_end_world_m"], world[-1], atol=2e-3)
    # the unseen bends in the separations are what method 3 misses (thesis §4.3.3)
    tip = compare_flex(world, s, rng=np.random.default_rng(0), sigma_deg=0.0, method=3, lead_in_m=0.0)
    assert tip["error_plane_norm_m"] > 0.5


def test_non_planar_tether_scores_the_out_of_plane_offset_in_3d():
    t = np.linspace(0.0, 4 * math.pi, 4001)
    pts = np.column_stack([3 * np.sin(t / 2), 3 * (1 - np.cos(t / 2)), 0.3 * t])  # a steep helix
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    out = compare_flex(pts, arc, rng=np.random.default_rng(0), sigma_deg=0.0)
    assert out["plane"]["rms_out_of_plane_m"] > 0.1
    out_of_plane = abs(np.dot(np.array(out["true_end_world_m"]) - out["plane"]["origin_world_m"], out["plane"]["normal_world"]))
    assert out["error_world_norm_m"] == pytest.approx(math.hypot(out["error_plane_norm_m"], out_of_plane), rel=1e-9)


def test_compare_flex_result_is_json_and_reproducible():
    pts, s = _arc(5.0, 30.0)
    a = compare_flex(pts, s, rng=np.random.default_rng(7))
    b = compare_flex(pts, s, rng=np.random.default_rng(7))
    text = json.dumps(a, allow_nan=False)
    assert json.loads(text) == json.loads(json.dumps(b))
    assert a["method"] == 3 and a["noise"] == {"model": "gaussian", "sigma_deg": 3.10}
    assert a["layout"]["n_sensors"] == 299
    assert a["layout"]["sensor_length_m"] == 0.05537 and a["layout"]["separation_m"] == 0.04463
    np.testing.assert_allclose(np.subtract(a["estimated_end_plane_m"], a["true_end_plane_m"]), a["error_plane_m"])
    assert len(a["theta_measured_deg"]) == 299


def test_compare_flex_on_a_render_shape():
    from render.shapes import make_shape

    shape = make_shape("s-curve", 30.0)
    out = compare_flex(shape.points_m, shape.arc_m, rng=np.random.default_rng(0), sigma_deg=0.0, method=1)
    assert out["error_world_norm_m"] < 0.1  # the arc method follows a gentle sine


def test_bad_centrelines_raise_flex_error():
    rng = np.random.default_rng(0)
    s = np.linspace(0, 1, 11)
    pts = np.column_stack([s, 0 * s, 0 * s])
    with pytest.raises(FlexError, match=r"\(M, 3\)"):
        compare_flex(pts[:, :2], s, rng=rng)
    with pytest.raises(FlexError, match="arc lengths must be"):
        compare_flex(pts, s[:-1], rng=rng)
    with pytest.raises(FlexError, match="increase"):
        compare_flex(pts, s[::-1].copy(), rng=rng)
    with pytest.raises(FlexError, match="sigma"):
        compare_flex(pts, s, rng=rng, sigma_deg=-1.0)
    with pytest.raises(FlexError, match="no sensor"):
        compare_flex(pts[:3], s[:3] * 0.1, rng=rng)
    with pytest.raises(FlexError, match="unknown separation method"):
        compare_flex(pts, s, rng=rng, method=9)


def test_compare_flex_is_reachable_from_camchain_flex_with_a_headline_error():
    import camchain.flex

    assert camchain.flex.compare_flex is compare_flex
    pts, s = _arc(5.0, 8.0)
    out = camchain.flex.compare_flex(pts, s, rng=np.random.default_rng(1))
    assert out["error_m"] == out["error_world_norm_m"] > 0
    with pytest.raises(AttributeError):
        camchain.flex.no_such_name  # noqa: B018
