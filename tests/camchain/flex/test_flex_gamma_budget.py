"""Separation-angle error γ (camchain/flex_gamma.py) and budgets (camchain/flex_budget.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camchain.errors import FlexError
from camchain.flex.model import FlexLayout, end_point
from camchain.flex.budget import camera_budget, flex_budget
from camchain.flex.gamma import single_section_error_m, spiral_mse, spiral_points_m

L, S = 0.05537, 0.04463


def test_single_section_error_reaches_the_separation_at_90_degrees():
    err = single_section_error_m(np.radians([0.0, 30.0, 90.0]), sensor_length_m=L, separation_m=S)
    np.testing.assert_allclose(err[0], [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(err[2], [0.04463, -0.04463], atol=1e-15)  # thesis: (4.463, −4.463) cm
    np.testing.assert_allclose(err[1], [S * 0.5, S * (math.cos(math.radians(30)) - 1)], atol=1e-15)


def test_spiral_is_eqs_4_16_4_17_chained_as_transforms():
    # each sensor: translation (0, L); each separation: eq. 4.16-4.17 with α = 0, then
    # the next frame rotated by γ (eq. 4.9 form)
    gamma = math.radians(0.7)
    pts = spiral_points_m(gamma, n_sections=40, sensor_length_m=L, separation_m=S)
    c, s = math.cos(-gamma), math.sin(-gamma)
    sensor = np.array([[1.0, 0, 0], [0, 1.0, L], [0, 0, 1.0]])
    sep = np.array([[c, -s, S * math.sin(gamma)], [s, c, S * math.cos(gamma)], [0, 0, 1.0]])
    g, expected = np.eye(3), []
    for _ in range(40):
        g = g @ sensor
        expected.append(g[:2, 2].copy())
        g = g @ sep
        expected.append(g[:2, 2].copy())
    np.testing.assert_allclose(pts, expected, atol=1e-12)
    straight = spiral_points_m(0.0, n_sections=40, sensor_length_m=L, separation_m=S)
    np.testing.assert_allclose(straight[-1], [0.0, 40 * (L + S)], atol=1e-12)


def test_spiral_mse_is_zero_without_gamma_and_quadratic_for_small_gamma():
    res = spiral_mse(np.radians([0.0, 0.001, 0.002]), n_sections=300, sensor_length_m=L, separation_m=S)
    assert res.n_points == 600  # the thesis's 600 data points
    assert res.mse_x_m2[0] == 0.0 and res.mse_y_m2[0] == 0.0
    assert res.mse_x_m2[2] / res.mse_x_m2[1] == pytest.approx(4.0, rel=1e-3)  # x error ∝ γ
    assert res.mse_y_m2[2] / res.mse_y_m2[1] == pytest.approx(16.0, rel=1e-2)  # y error ∝ γ²
    # modelled end (0, 30) minus the spiral's end, against the end found by the chain model
    np.testing.assert_allclose(res.end_error_m[0], [0.0, 0.0], atol=1e-12)
    assert np.all(np.isfinite(res.to_json()["mse_x_m2"]))


def test_spiral_at_one_degree_curls_by_300_degrees():
    res = spiral_mse([math.radians(1.0)], n_sections=300, sensor_length_m=L, separation_m=S)
    assert res.mse_x_m2[0] > 10 and res.mse_y_m2[0] > 100  # "obviously very large" (§4.3.3)


def test_gamma_bad_input():
    with pytest.raises(FlexError):
        single_section_error_m([], sensor_length_m=L, separation_m=S)
    with pytest.raises(FlexError, match="separation"):
        spiral_mse([0.1], n_sections=3, sensor_length_m=L, separation_m=-1)
    with pytest.raises(FlexError, match="section"):
        spiral_mse([0.1], n_sections=0, sensor_length_m=L, separation_m=S)


def test_budgets_reproduce_the_thesis_figures():
    # §4.1.1: 30 m every 20 cm in 2D: 300 flex sensors ≈ £2553, 150 strain gauges ≈ £10500
    flex2d = flex_budget(tether_length_m=30, interval_m=0.2, dimensions=2)
    assert (flex2d.sensors, flex2d.cost_gbp) == (300, pytest.approx(2553.0))
    gauges = flex_budget(tether_length_m=30, interval_m=0.2, dimensions=2, sensor_type="strain-gauge")
    assert (gauges.sensors, gauges.cost_gbp, gauges.power_w) == (150, pytest.approx(10500.0), None)
    # eq. 4.19: 3D flex every 0.1 m: (5 + 6 × 0.6) mW × 300 = 2.58 W
    assert flex_budget(tether_length_m=30, interval_m=0.1).power_w == pytest.approx(2.58)
    # eq. 5.1: (0.85 + 1.25 + 3 × 0.075) W × 30 ≈ 70 W, £40 a node
    cam = camera_budget(tether_length_m=30)
    assert (cam.nodes, cam.power_w, cam.cost_gbp) == (30, pytest.approx(69.75), pytest.approx(1200.0))


def test_budget_bad_input():
    with pytest.raises(FlexError, match="tether length"):
        flex_budget(tether_length_m=-30, interval_m=0.1)
    with pytest.raises(FlexError, match="sensor type"):
        flex_budget(tether_length_m=30, interval_m=0.1, sensor_type="fbg")
    with pytest.raises(FlexError, match="dimensions"):
        flex_budget(tether_length_m=30, interval_m=0.1, dimensions=4)


def test_end_point_of_a_straight_chain_with_separations_is_the_tether_length():
    layout = FlexLayout(300, L, S)
    np.testing.assert_allclose(end_point(np.zeros(300), layout), [0.0, 30.0], atol=1e-9)
