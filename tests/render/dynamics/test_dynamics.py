"""Validation of the lumped-mass tether model (render.dynamics.integrate) against analytic cases
and the thesis's two 2D simulations (ch. 3.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from camchain.errors import TetherModelError
from render.dynamics.integrate import (
    EndForce,
    EndPath,
    build_model,
    explicit_stable_dt,
    simulate,
    straight_positions,
    to_tether_shape,
)
from render.dynamics.params import (
    AIR_DENSITY_KG_M3,
    STANDARD_GRAVITY_M_S2,
    ContactParams,
    Medium,
    ModelConfig,
    NodeBody,
    TetherParams,
    camera_node_bodies,
)
from render.shapes import Pillar, Vessel

CHAIN = TetherParams(bending_stiffness_n_m2=0.0)  # the thesis's chain: no bending


def test_catenary_between_two_fixed_points():
    """A 2 m chain (40 segments) hanging in air between supports 1.6 m apart settles on
    the analytic catenary: measured max node error 0.20 mm (rms 0.13 mm) on a 0.53 m sag."""
    length, span, n = 2.0, 1.6, 40
    model = build_model(length, n, ModelConfig(tether=CHAIN, medium=Medium.air(linear_damping_n_s_m2=1.0)))
    s = np.linspace(0.0, length, n + 1)
    half = length / 2
    depth = math.sqrt(half**2 - (span / 2) ** 2)
    v_shape = np.column_stack([s * span / length, 0 * s, -depth * (1 - np.abs(s - half) / half)])
    result = simulate(model, v_shape, EndPath(lambda t: np.array([span, 0.0, 0.0])), 8.0, record_interval_s=1.0, dt_s=2e-3)
    a = brentq(lambda a: 2 * a * math.sinh(span / (2 * a)) - length, 0.05, 100.0)
    sigma = s - half  # arc length from the vertex
    catenary = np.column_stack(
        [span / 2 + a * np.arcsinh(sigma / a), 0 * s, np.sqrt(a * a + sigma**2) - a * math.cosh(span / (2 * a))]
    )
    error = np.linalg.norm(result.positions_m[-1] - catenary, axis=1)
    assert catenary[:, 2].min() < -0.5  # a real sag, not a taut line
    assert error.max() < 0.5e-3
    assert np.abs(result.velocities_m_s[-1]).max() < 1e-4  # settled


def test_thesis_falling_chain_swings_and_hangs_straight_down():
    """Thesis 3.2.1: a 1.45 m chain of 5 cm links pinned at one end, released horizontal,
    falls, swings past the vertical and ends hanging straight down (measured: tip swings
    to x = −0.41 m, final shape within 0.02 mm of the vertical line)."""
    model = build_model(1.45, 29, ModelConfig(tether=CHAIN, medium=Medium.air(linear_damping_n_s_m2=0.5)))
    result = simulate(model, straight_positions([0, 0, 0], [1.45, 0, 0], 29), EndForce(), 12.0, record_interval_s=0.1, dt_s=2e-3)
    tip_x = result.positions_m[:, -1, 0]
    assert tip_x.min() < -0.2  # it swung through the vertical
    s = np.linspace(0.0, 1.45, 30)
    hanging = np.column_stack([0 * s, 0 * s, -s])
    assert np.abs(result.positions_m[-1] - hanging).max() < 0.5e-3
    assert np.all(result.tensions_n[-1] > 0)  # taut all along


def test_thesis_pulled_chain_ends_on_the_south_west_diagonal():
    """Thesis 3.2.2: the same chain on a frictionless table (weight carried by the
    table), its free end pulled by a constant 1 N south-west force, ends straight along
    the diagonal: measured end (−1.02532, −1.02532) m, length 1.450014 m = L·(1 + F/EA)
    (the thesis's softer springs gave 145.3 cm)."""
    force = 1.0
    cfg = ModelConfig(tether=CHAIN, medium=Medium.air(gravity_m_s2=(0.0, 0.0, 0.0), linear_damping_n_s_m2=0.5))
    model = build_model(1.45, 29, cfg)
    south_west = np.array([-1.0, -1.0, 0.0]) / math.sqrt(2.0)
    result = simulate(
        model, straight_positions([0, 0, 0], [0, 1.45, 0], 29), EndForce(force * south_west), 20.0, record_interval_s=0.5, dt_s=2e-3
    )
    final = result.positions_m[-1]
    expected_length = 1.45 * (1.0 + force / CHAIN.axial_stiffness_n)
    assert np.linalg.norm(final[-1]) == pytest.approx(expected_length, abs=1e-5)
    assert math.degrees(math.atan2(final[-1, 1], final[-1, 0])) == pytest.approx(-135.0, abs=0.01)
    across = final - (final @ south_west)[:, None] * south_west
    assert np.abs(across).max() < 1e-4  # straight along the diagonal


def test_cantilever_deflects_as_euler_bernoulli():
    """A 0.3 m section clamped horizontally deflects under its own weight by
    w = q·L⁴/(8·EI): measured 3.997 mm against 3.988 mm (0.24 % with 20 segments)."""
    length, ei = 0.3, 0.5
    cfg = ModelConfig(tether=TetherParams(bending_stiffness_n_m2=ei), medium=Medium.air(linear_damping_n_s_m2=25.0))
    model = build_model(length, 20, cfg, base_direction=[1.0, 0.0, 0.0])
    result = simulate(model, straight_positions([0, 0, 0], [length, 0, 0], 20), EndForce(), 0.5, record_interval_s=0.05)
    tp = cfg.tether
    q = (tp.mass_per_length_kg_m - AIR_DENSITY_KG_M3 * tp.area_m2) * STANDARD_GRAVITY_M_S2
    expected = q * length**4 / (8.0 * ei)
    tip = result.positions_m[-1, -1]
    assert -tip[2] == pytest.approx(expected, rel=0.01)
    assert np.abs(result.velocities_m_s[-1]).max() < 1e-5


def test_heavy_cable_with_bending_matches_the_elastica():
    """A 3 m heavy line (0.5 kg/m in water, EI = 2 N m²) pinned 2 m apart settles on
    the static inextensible elastica (solved here as a BVP with scipy): measured max
    node error 0.74 mm with 30 segments, where bending lifts the sag by 21 mm from the
    catenary's."""
    from scipy.integrate import solve_bvp

    length, span, ei, n = 3.0, 2.0, 2.0, 30
    tp = TetherParams(mass_per_length_kg_m=0.5, bending_stiffness_n_m2=ei)
    w = (tp.mass_per_length_kg_m - 1000.0 * tp.area_m2) * STANDARD_GRAVITY_M_S2  # wet weight, N/m

    def elastica(s, y):  # θ' = m/EI, m' = −(cos θ·n_z − sin θ·n_x), n' = (0, w), r' = (cos θ, sin θ)
        th, m, nx, nz, x, z = y
        return np.vstack([m / ei, -(np.cos(th) * nz - np.sin(th) * nx), 0 * s, w + 0 * s, np.cos(th), np.sin(th)])

    def pinned(ya, yb):  # no moment at either end
        return np.array([ya[1], ya[4], ya[5], yb[1], yb[4] - span, yb[5]])

    a = brentq(lambda a: 2 * a * math.sinh(span / (2 * a)) - length, 0.05, 100.0)
    s = np.linspace(0.0, length, 200)
    sig = s - length / 2
    guess = np.vstack(  # the catenary
        [
            np.arctan2(sig, a),
            0 * s,
            -w * a + 0 * s,
            -w * length / 2 + w * s,
            span / 2 + a * np.arcsinh(sig / a),
            np.sqrt(a * a + sig**2) - a * math.cosh(span / (2 * a)),
        ]
    )
    reference = solve_bvp(elastica, pinned, s, guess, tol=1e-8)
    assert reference.status == 0
    model = build_model(length, n, ModelConfig(tether=tp, medium=Medium.water(linear_damping_n_s_m2=3.0)))
    nodes_s = np.linspace(0.0, length, n + 1)
    half = length / 2
    depth = math.sqrt(half**2 - (span / 2) ** 2)
    v_shape = np.column_stack([nodes_s * span / length, 0 * nodes_s, -depth * (1 - np.abs(nodes_s - half) / half)])
    result = simulate(model, v_shape, EndPath(lambda t: np.array([span, 0.0, 0.0])), 20.0, record_interval_s=5.0)
    ref = reference.sol(nodes_s)
    expected = np.column_stack([ref[4], 0 * nodes_s, ref[5]])
    catenary_sag = guess[5].min()
    assert ref[5].min() - catenary_sag > 0.015  # bending matters here
    assert np.linalg.norm(result.positions_m[-1] - expected, axis=1).max() < 2e-3


def test_implicit_agrees_with_explicit_reference():
    """The default (axially implicit, 2 ms) and the explicit symplectic Euler at its
    stability limit give the same motion of a 2 m underwater tether dragged sideways."""
    model = build_model(2.0, 20, ModelConfig(tether=TetherParams(bending_stiffness_n_m2=0.02)))
    x0 = straight_positions([0, 0, 0], [2.0, 0, 0], 20)
    path = EndPath(lambda t: np.array([2.0 - 0.3 * t, 0.4 * t, 0.0]))
    implicit = simulate(model, x0, path, 1.0, record_interval_s=0.5, dt_s=2e-3)
    explicit = simulate(model, x0, path, 1.0, record_interval_s=0.5, scheme="explicit")
    assert explicit.dt_s <= explicit_stable_dt(model) + 1e-15
    assert explicit.dt_s < implicit.dt_s / 10
    moved = np.linalg.norm(explicit.positions_m[-1] - x0, axis=1).max()
    diff = np.linalg.norm(implicit.positions_m[-1] - explicit.positions_m[-1], axis=1).max()
    assert moved > 0.3
    assert diff < 0.01 * moved


def test_heavy_tether_rests_on_the_floor():
    """A negatively buoyant tether dropped in water lands on the floor and rests there
    (penetration ≈ wet weight / contact stiffness, 0.1 mm)."""
    tp = TetherParams(mass_per_length_kg_m=0.4)
    vessel = Vessel(x_range_m=(-1.0, 4.0), y_range_m=(-1.0, 1.0), floor_z_m=-0.5, ceiling_z_m=2.0)
    model = build_model(2.0, 20, ModelConfig(tether=tp, medium=Medium.water(linear_damping_n_s_m2=1.0)), vessel=vessel)
    x0 = straight_positions([0, 0, -0.3], [2.0, 0, -0.3], 20)
    result = simulate(model, x0, EndForce(), 6.0, record_interval_s=1.0)
    z = result.positions_m[-1, 8:, 2]  # beyond the part hanging from the base
    radius = tp.diameter_m / 2
    wet = (tp.mass_per_length_kg_m - 1000.0 * tp.area_m2) * STANDARD_GRAVITY_M_S2
    sink = wet / ContactParams().stiffness_n_m2
    assert np.allclose(z, -0.5 + radius - sink, atol=0.2e-3)


def test_tether_wraps_round_a_pillar():
    """The free end of a 4 m underwater tether, pulled south-west by 5 N, swings round
    a pillar below its line and wraps it: measured 90° of contact, end leaving along
    −135.0°, 2.7 mm penetration (pressure T/R over the penalty stiffness)."""
    pillar = Pillar(centre_xy_m=(2.0, -0.5), radius_m=0.25, z_min_m=-2.0, z_max_m=2.0)
    model = build_model(4.0, 40, ModelConfig(), pillars=(pillar,))
    pull = 5.0 * np.array([-1.0, -1.0, 0.0]) / math.sqrt(2.0)
    result = simulate(model, straight_positions([0, 0, 0], [4.0, 0, 0], 40), EndForce(pull), 8.0, record_interval_s=1.0)
    centre = np.array(pillar.centre_xy_m)
    radial = np.linalg.norm(result.positions_m[:, :, :2] - centre, axis=2)
    clearance = pillar.radius_m + model.contact_radius_m[0]
    assert radial.min() > clearance - 5e-3  # the penalty holds it outside
    final = result.positions_m[-1]
    touching = radial[-1] < clearance + 2e-3
    angles = np.unwrap(np.arctan2(final[touching, 1] - centre[1], final[touching, 0] - centre[0]))
    assert touching.sum() >= 3
    assert math.degrees(angles.max() - angles.min()) > 60.0
    leaving = final[-1] - final[-5]
    assert math.degrees(math.atan2(leaving[1], leaving[0])) == pytest.approx(-135.0, abs=1.0)


def test_node_bodies_are_lumped_where_they_sit():
    tether = 3.0
    bodies = camera_node_bodies(tether, spacing_m=1.0)
    model = build_model(tether, 30, ModelConfig(bodies=bodies))
    body_mass = sum(b.mass_kg for b in bodies)
    assert model.mass_kg.sum() == pytest.approx(TetherParams().mass_per_length_kg_m * tether + body_mass)
    # neutrally buoyant defaults: no net weight anywhere
    assert np.abs(model.net_weight_n).max() < 1e-9
    # a body half-way between model nodes 4 and 5 shares its mass equally, and the
    # contact radius of the nearest node is the body's
    model = build_model(1.0, 10, ModelConfig(bodies=(NodeBody(arc_m=0.45, mass_kg=1.0),)))
    share = model.mass_kg - TetherParams().mass_per_length_kg_m * model.node_length_m
    assert share[4] == pytest.approx(0.5) and share[5] == pytest.approx(0.5)
    assert model.contact_radius_m.max() == pytest.approx(NodeBody(arc_m=0.0).radius_m)


def test_shape_of_a_state_is_a_tether_shape():
    x = straight_positions([0, 0, 0], [3.0, 0, 0], 30)
    x[:, 1] = 0.2 * np.sin(np.linspace(0, np.pi, 31))
    shape = to_tether_shape(x, pillars=(), vessel=None)
    polyline = np.linalg.norm(np.diff(x, axis=0), axis=1).sum()
    assert shape.length_m == pytest.approx(polyline, rel=1e-3)
    assert np.allclose(shape.positions(np.array([0.0]))[0], 0.0)
    poses = shape.node_poses(np.array([0.0, 1.0, 2.0, shape.length_m]))
    assert poses.shape == (4, 4, 4)
    assert np.allclose(poses[-1, :3, 3], x[-1], atol=1e-9)


@pytest.mark.parametrize(
    "make",
    [
        lambda: build_model(-1.0, 10),
        lambda: build_model(1.0, 1),
        lambda: TetherParams(axial_stiffness_n=0.0),
        lambda: TetherParams(diameter_m=float("nan")),
        lambda: Medium(gravity_m_s2=(0.0, 0.0)),
        lambda: build_model(1.0, 10, ModelConfig(bodies=(NodeBody(arc_m=2.0),))),
        lambda: simulate(build_model(1.0, 10), np.zeros((5, 3)), EndForce(), 1.0),
        lambda: simulate(build_model(1.0, 10), straight_positions([0, 0, 0], [1, 0, 0], 10), EndForce(), -1.0),
        lambda: simulate(build_model(1.0, 10), straight_positions([0, 0, 0], [1, 0, 0], 10), EndForce(), 1.0, scheme="rk4"),
        lambda: simulate(build_model(1.0, 10), np.zeros((11, 3)), EndForce(), 1.0),  # coincident nodes
    ],
)
def test_bad_input_is_a_tether_model_error(make):
    with pytest.raises(TetherModelError):
        make()
