"""Flex-sensor chain kinematics and Monte Carlo (camchain/flex.py, flex_montecarlo.py;
thesis §4.2–4.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from camchain.errors import FlexError
from camchain.flex.model import (
    FlexLayout,
    Junction,
    Method,
    chord_m,
    end_point,
    end_point_by_transforms,
    joint_points,
    modelled_shape,
)
from camchain.flex.montecarlo import linear_std_m, monte_carlo, required_sigma_rad

HAND_ANGLES = [0.0, math.pi / 2, math.pi / 2, -math.pi]


def test_hand_check_of_section_4_3():
    # L = 2π, no separation, angles 0, π/2, π/2, −π → (9.657, 14.283) (thesis §4.3, fig. 4.9)
    layout = FlexLayout(4, 2 * math.pi)
    for end in (end_point(HAND_ANGLES, layout, junction="chord"), end_point_by_transforms(HAND_ANGLES, layout, junction="chord")):
        np.testing.assert_allclose(end, [9.657, 14.283], atol=5e-4)
    # the grid points of fig. 4.9: a 45° clockwise turn after each quarter circle of radius 4
    joints = joint_points(HAND_ANGLES, layout, junction="chord")
    two_pi, root2 = 2 * math.pi, math.sqrt(2)
    expected = [[0, 0], [0, two_pi], [4, two_pi + 4], [4 + 4 * root2, two_pi + 4], [4 + 4 * root2, two_pi + 8]]
    np.testing.assert_allclose(joints, expected, atol=1e-12)


def test_chord_matches_eq_4_5_and_is_exact_at_zero():
    length = 0.05537
    theta = np.array([-2.0, -0.3, 0.01, 0.5, 3.0])
    r = length / theta
    np.testing.assert_allclose(chord_m(theta, length), np.sqrt(2 * r**2 * (1 - np.cos(theta))), rtol=1e-9)
    assert chord_m(np.array([0.0]), length)[0] == length
    # eq. 4.5 cancels catastrophically at 1e-9 rad; the stable form keeps L(1 - θ²/24)
    assert abs(chord_m(np.array([1e-4]), length)[0] - length * (1 - 1e-8 / 24)) < 1e-15


@pytest.mark.parametrize("method", list(Method))
@pytest.mark.parametrize("theta", [0.2, -0.7, 1.3])
def test_constant_curvature_chain_lands_on_its_circle(method, theta):
    # zero separation, tangent junction: every piece end on the circle of radius L/θ
    length, n = 0.3, 9
    layout = FlexLayout(n, length)
    joints = joint_points(np.full(n, theta), layout, method=method, junction=Junction.TANGENT)
    radius = length / theta
    centre = np.array([radius, 0.0])  # positive θ turns clockwise, towards +x
    np.testing.assert_allclose(np.linalg.norm(joints - centre, axis=1), abs(radius), rtol=1e-12)
    # the end is at central angle nθ along the circle
    total = n * theta
    np.testing.assert_allclose(joints[-1], [radius * (1 - math.cos(total)), radius * math.sin(total)], atol=1e-12)


def test_chord_junction_leaves_the_circle():
    # the thesis's eq. 4.9 turns each frame by θ/2 only: a constant reading traces a
    # circle of about twice the radius (documented behaviour, not the tether's shape)
    layout = FlexLayout(9, 0.3)
    theta = 0.2
    joints = joint_points(np.full(9, theta), layout, junction=Junction.CHORD)
    radius = 0.3 / theta
    assert np.max(np.abs(np.linalg.norm(joints - [radius, 0.0], axis=1) - radius)) > 0.05
    chord = chord_m(np.array(theta), 0.3)
    big_r = float(chord) / (2 * math.sin(theta / 4))  # circumradius of chords turning by θ/2
    centre = np.array([big_r * math.cos(theta / 4), -big_r * math.sin(theta / 4)])
    np.testing.assert_allclose(np.linalg.norm(joints[1:] - centre, axis=1), big_r, rtol=1e-9)


def test_method_1_with_separation_follows_the_circle():
    # the arc continuation is exact for a constant-curvature tether whose readings are
    # the true central angle of the active length
    layout = FlexLayout(12, 0.05537, 0.04463)
    kappa = 0.8
    theta = kappa * layout.sensor_length_m
    joints = joint_points(np.full(12, theta), layout, method=Method.ARC, junction=Junction.TANGENT)
    radius = 1 / kappa
    np.testing.assert_allclose(np.linalg.norm(joints - [radius, 0.0], axis=1), radius, rtol=1e-12)
    assert len(joints) == 13


def test_methods_differ_as_figs_4_11_to_4_14_say():
    layout = FlexLayout(3, 0.05537, 0.04463)
    theta = np.radians([21.8, 46.5, 24.3])  # the rig's readings at (15, 20) cm (§4.3.1)
    ends = {m: end_point(theta, layout, method=m) for m in Method}
    # method 2 keeps the separation on the chord: it turns least and stays nearest the y axis
    assert ends[Method.CHORD][0] < ends[Method.TIP_TANGENT][0]
    # methods 3 and 4 agree when the readings are equal
    equal = np.full(3, 0.4)
    np.testing.assert_allclose(end_point(equal, layout, method=3), end_point(equal, layout, method=4), atol=1e-15)
    assert len({tuple(np.round(e, 9)) for e in ends.values()}) == 4


@settings(max_examples=60, deadline=None)
@given(
    theta=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=7),
    sensor=st.floats(0.01, 2.0),
    separation=st.sampled_from([0.0, 0.01, 0.3]),
    lead_in=st.floats(0.0, 0.5),
    lead_out=st.floats(0.0, 0.5),
    method=st.sampled_from(list(Method)),
    junction=st.sampled_from(list(Junction)),
)
# method 1 past half a turn: the extended arc's chord is negative (points backwards)
@example(theta=[2.0], sensor=0.125, separation=0.3, lead_in=0.0, lead_out=0.0, method=Method.ARC, junction=Junction.CHORD)
def test_cumulative_sum_equals_chained_transforms(theta, sensor, separation, lead_in, lead_out, method, junction):
    # planar rotations commute, so eq. 4.10's matrix product is a sum of chords at
    # cumulative headings (module docstring); test the two against each other
    layout = FlexLayout(len(theta), sensor, separation, lead_in, lead_out)
    fast = end_point(theta, layout, method=method, junction=junction)
    slow = end_point_by_transforms(theta, layout, method=method, junction=junction)
    np.testing.assert_allclose(fast, slow, atol=1e-10)
    np.testing.assert_allclose(joint_points(theta, layout, method=method, junction=junction)[-1], slow, atol=1e-10)
    np.testing.assert_allclose(modelled_shape(theta, layout, method=method, junction=junction)[-1], slow, atol=1e-10)


def test_batched_end_points_match_one_by_one():
    rng = np.random.default_rng(3)
    layout = FlexLayout(6, 0.1, 0.05, 0.07)
    theta = rng.normal(0, 0.4, (4, 5, 6))
    batch = end_point(theta, layout, method=4, junction="tangent")
    assert batch.shape == (4, 5, 2)
    np.testing.assert_allclose(batch[2, 3], end_point(theta[2, 3], layout, method=4, junction="tangent"), atol=1e-15)


def test_layout_for_tether_fills_the_length():
    layout = FlexLayout.for_tether(30.0, sensor_length_m=0.05537, separation_m=0.04463, lead_in_m=0.072)
    assert layout.n_sensors == 299
    assert layout.length_m == pytest.approx(30.0)
    assert layout.lead_out_m == pytest.approx(30.0 - 0.072 - 29.9)
    spans = layout.sensor_spans_m()
    np.testing.assert_allclose(spans[1], [0.172, 0.172 + 0.05537])


def _direct_stats(theta0, layout, sigma, iterations, seed, **kw):
    rng = np.random.default_rng(seed)
    draws = theta0 + rng.standard_normal((iterations, layout.n_sensors)) * sigma
    err = end_point(draws, layout, **kw) - end_point(theta0, layout, **kw)
    return err.mean(axis=0), np.abs(err).mean(axis=0), err.std(axis=0)


def test_chunked_monte_carlo_equals_one_big_draw():
    layout = FlexLayout(25, 0.1, 0.05)
    theta0 = np.linspace(-0.1, 0.2, 25)
    kw = {"method": Method.MEAN, "junction": Junction.TANGENT}
    mean, mae, std = _direct_stats(theta0, layout, 0.05, 1000, 11, **kw)
    result = monte_carlo(theta0, layout, sigma_rad=0.05, iterations=1000, rng=np.random.default_rng(11),
                         chunk_iterations=7, keep_samples=50, **kw)
    np.testing.assert_allclose([result.x.mean_error_m, result.y.mean_error_m], mean, atol=1e-13)
    np.testing.assert_allclose([result.x.mean_abs_error_m, result.y.mean_abs_error_m], mae, atol=1e-13)
    np.testing.assert_allclose([result.x.std_m, result.y.std_m], std, rtol=1e-10)
    assert result.samples_error_m.shape == (50, 2)
    assert result.iterations == 1000


@pytest.mark.parametrize("noise", ["gaussian", "uniform"])
def test_monte_carlo_matches_first_order_propagation_when_noise_is_small(noise):
    # eq. 4.13: for small σ the end-point σ is the linearised one (uniform: σ/√3)
    layout = FlexLayout(60, 0.1, 0.05)
    theta0 = np.zeros(60)
    sigma = math.radians(0.05)
    linear = linear_std_m(theta0, layout, sigma_rad=sigma, noise=noise)
    mc = monte_carlo(theta0, layout, sigma_rad=sigma, iterations=8000, rng=np.random.default_rng(5), noise=noise)
    assert mc.x.std_m == pytest.approx(linear[0], rel=0.04)
    assert linear[1] == pytest.approx(0.0, abs=1e-9)  # along a straight chain: second order only


def test_thesis_section_4_3_2_study_reproduced_with_gaussian_noise():
    # 541 sensors × 5.537 cm, no separation, eq. 4.10 (chord junction), σ = 3.10°:
    # thesis: y |mean error| 2.79 m, σ_y 3.00 m; x mean 0.01 m, σ_x 9.68 m
    layout = FlexLayout(541, 0.05537)
    result = monte_carlo(np.zeros(541), layout, sigma_rad=math.radians(3.10), iterations=12000,
                         rng=np.random.default_rng(0), junction="chord", keep_samples=0)
    assert result.x.std_m == pytest.approx(9.68, abs=0.2)
    assert result.x.mean_error_m == pytest.approx(0.0, abs=0.3)
    assert result.y.mean_error_m == pytest.approx(-2.79, abs=0.1)
    assert result.y.mean_abs_error_m == pytest.approx(2.79, abs=0.1)
    assert result.y.std_m == pytest.approx(3.00, abs=0.15)


def test_thesis_text_uniform_noise_does_not_give_its_figures():
    # the text says θ ± rand·3.10° with rand in [-1, 1]; that gives σ_x ≈ 6.1 m, not 9.68 m
    layout = FlexLayout(541, 0.05537)
    result = monte_carlo(np.zeros(541), layout, sigma_rad=math.radians(3.10), iterations=4000,
                         rng=np.random.default_rng(1), noise="uniform", junction="chord", keep_samples=0)
    assert result.x.std_m == pytest.approx(6.1, abs=0.3)
    assert result.y.mean_error_m == pytest.approx(-0.98, abs=0.08)


def test_required_precision_for_a_tenth_of_a_metre_is_about_0_02_degrees():
    # §4.3.2: 300 sensors every 10 cm, method 3, straight along y: ±0.1 m needs ≈ ±0.02°
    layout = FlexLayout(300, 0.05537, 0.04463)
    theta0 = np.zeros(300)
    sigma = required_sigma_rad(0.1, theta0, layout, method=3)
    assert math.degrees(sigma) == pytest.approx(0.0193, abs=0.0005)
    check = monte_carlo(theta0, layout, sigma_rad=sigma, iterations=4000, rng=np.random.default_rng(2), method=3)
    assert check.x.std_m == pytest.approx(0.1, rel=0.05)
    assert abs(check.y.mean_error_m) < 1e-3  # thesis: 0.28 mm


def test_bad_input_raises_flex_error():
    layout = FlexLayout(2, 0.1)
    with pytest.raises(FlexError, match="no sensor angles"):
        end_point([], layout)
    with pytest.raises(FlexError, match="sensor length"):
        FlexLayout(2, -0.1)
    with pytest.raises(FlexError, match="separation"):
        FlexLayout(2, 0.1, -0.01)
    with pytest.raises(FlexError, match="at least one sensor"):
        FlexLayout(0, 0.1)
    with pytest.raises(FlexError, match="3 angles for a layout of 2"):
        end_point([0.1, 0.2, 0.3], layout)
    with pytest.raises(FlexError, match="unknown separation method"):
        end_point([0.1, 0.2], layout, method=5)
    with pytest.raises(FlexError, match="unknown junction"):
        end_point([0.1, 0.2], layout, junction="kink")
    with pytest.raises(FlexError, match="sigma"):
        monte_carlo(np.zeros(2), layout, sigma_rad=-0.1, iterations=10, rng=np.random.default_rng(0))
    with pytest.raises(FlexError, match="noise model"):
        monte_carlo(np.zeros(2), layout, sigma_rad=0.1, iterations=10, rng=np.random.default_rng(0), noise="laplace")
    with pytest.raises(FlexError, match="finite"):
        end_point([0.1, float("nan")], layout)
    assert Method.parse("tip-tangent") is Method.TIP_TANGENT
    assert Method.parse("1") is Method.ARC


def test_rig_readings_of_section_4_3_1_land_near_the_thesis_estimates():
    # the 30 cm rig: 7.2 cm lead-in, three 5.537 cm sensors; the gaps are not given, so
    # assume the remaining 6.2 cm split evenly after each sensor (an assumption)
    gap = (0.30 - 0.072 - 3 * 0.05537) / 3
    layout = FlexLayout(3, 0.05537, gap, 0.072)
    at_20 = {m: end_point(np.radians([21.8, 46.5, 24.3]), layout, method=m) * 100 for m in Method}
    at_17 = {m: end_point(np.radians([26.4, 64.4, 30.8]), layout, method=m) * 100 for m in Method}
    # thesis: method 3 best at (15, 20) cm with (14.82, 19.57); method 1 best at (15, 17) with (15.36, 18.32)
    np.testing.assert_allclose(at_20[Method.TIP_TANGENT], [14.82, 19.57], atol=0.6)
    np.testing.assert_allclose(at_17[Method.ARC], [15.36, 18.32], atol=0.6)
    err_20 = {m: np.linalg.norm(v - [15, 20]) for m, v in at_20.items()}
    err_17 = {m: np.linalg.norm(v - [15, 17]) for m, v in at_17.items()}
    assert min(err_20, key=err_20.get) is Method.TIP_TANGENT
    assert min(err_17, key=err_17.get) is Method.ARC
