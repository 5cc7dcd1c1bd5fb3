"""The sheath on every span (camchain.vision.sheath_span): the curve model, the fit on a
drawn tube of known bend, its σ where the view is degenerate, the measurement's frame
as gtsam's, and the factor in the per-LED graph."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from camchain.geometry import make_pose, rotation_from_rotvec, rotvec_from_rotation
from camchain.graph.bundle import build_led_graph
from camchain.graph.solve import Link, pose3
from camchain.graph.tether_prior import bend_sigma_for_span
from camchain.spec import ChainSpec
from camchain.vision.sheath_span import _pose_step, end_pose_covariance, fit_span, span_curve, span_end_pose
from helpers import draw_sheath

CHAIN = ChainSpec(length_m=3.0)
NODE_FROM_CAM = CHAIN.nodes[0].node_from_cam


def _tilt_error_and_sigma(fit, curvature):  # type: ignore[no-untyped-def]
    truth = span_end_pose(np.asarray(curvature), 1.0)
    error = rotvec_from_rotation(fit.node_i_from_node_j[:3, :3].T @ truth[:3, :3])[1:]
    return error, fit.bend_sigma_rad()


def test_constant_curvature_is_a_circular_arc():
    kappa = 0.8
    s = np.linspace(0.0, 1.0, 2001)
    points, tangents = span_curve(np.array([kappa, 0.0, 0.0, 0.0]), 1.0, s)
    centre = np.array([0.0, 1.0 / kappa, 0.0])  # bending towards +y
    np.testing.assert_allclose(np.linalg.norm(points - centre, axis=1), 1.0 / kappa, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(tangents, axis=1), 1.0, atol=1e-12)
    end = span_end_pose(np.array([kappa, 0.0, 0.0, 0.0]), 1.0)
    np.testing.assert_allclose(rotvec_from_rotation(end[:3, :3]), [0.0, 0.0, kappa], atol=1e-9)


def test_curvature_change_turns_the_end_by_its_integral():
    # θ(L) = a·L + b·(L²/L − L)/2 = a·L: b only moves where along the span it turns.
    for curvature in ([0.2, -0.1, 0.3, 0.2], [0.0, 0.1, -0.4, 0.0]):
        end = span_end_pose(np.array(curvature), 1.0)
        np.testing.assert_allclose(end[:3, 0], rotation_from_rotvec(np.array([0.0, -curvature[1], curvature[0]]))[:, 0],
                                   atol=1e-9)


@pytest.mark.parametrize("curvature", [[0.1, 0.05, 0.05, -0.05], [-0.2, 0.1, 0.1, 0.1], [0.3, -0.1, 0.0, 0.0]])
def test_fit_recovers_a_drawn_bend_within_its_sigma(curvature):
    image = draw_sheath(CHAIN.camera, NODE_FROM_CAM, curvature, rng=np.random.default_rng(3))
    start = span_end_pose(np.array(curvature), 1.0)
    fit = fit_span(image, CHAIN.camera, NODE_FROM_CAM, 1.0, start)
    assert fit is not None
    error, sigma = _tilt_error_and_sigma(fit, curvature)
    assert np.all(np.abs(error) < 3.0 * sigma), (np.degrees(error), np.degrees(sigma))
    # The lateral bend (about node i's z) is seen: its σ is a few degrees at most.
    assert sigma[1] < np.radians(5.0)


def test_a_straight_span_seen_end_on_is_honestly_uncertain():
    # Bending up or down stays in the plane through the camera and the tube: only the
    # curvature prior bounds it, so its σ is many times the smooth-bend prior's.
    image = draw_sheath(CHAIN.camera, NODE_FROM_CAM, [0.0, 0.0, 0.0, 0.0], rng=np.random.default_rng(4))
    fit = fit_span(image, CHAIN.camera, NODE_FROM_CAM, 1.0, span_end_pose(np.zeros(4), 1.0))
    assert fit is not None
    sigma_pitch = fit.bend_sigma_rad()[0]
    assert sigma_pitch > 10.0 * bend_sigma_for_span(1.0)
    assert sigma_pitch > fit.bend_sigma_rad()[1]


def test_no_sheath_no_measurement():
    dark = np.zeros((CHAIN.camera.height, CHAIN.camera.width, 3), np.uint8)
    assert fit_span(dark, CHAIN.camera, NODE_FROM_CAM, 1.0, span_end_pose(np.zeros(4), 1.0)) is None


def test_pose_steps_are_gtsam_tangents_at_the_end():
    # The covariance is stated in gtsam's tangent at node j (right perturbation): the
    # step the measurement's Jacobian uses must be Log(T⁻¹·T').
    rng = np.random.default_rng(5)
    end = span_end_pose(np.array([0.2, -0.1, 0.1, 0.05]), 1.0)
    for _ in range(5):
        xi = rng.normal(0.0, 1e-6, 6)
        moved = (pose3(end).retract(xi)).matrix()
        np.testing.assert_allclose(_pose_step(end, moved), xi, atol=1e-10)


def test_end_covariance_is_the_curvature_covariance_carried_to_the_end():
    curvature = np.array([0.2, -0.1, 0.1, 0.05])
    cov_curvature = np.diag([1e-4, 2e-4, 3e-4, 4e-4])
    cov = end_pose_covariance(curvature, cov_curvature, 1.0)
    # Numerically: sample curvatures, take the end's tangent steps, compare spreads
    # (tilt only: the tolerances' terms are small against this curvature spread).
    rng = np.random.default_rng(6)
    end = span_end_pose(curvature, 1.0)
    steps = np.array([_pose_step(end, span_end_pose(curvature + d, 1.0))
                      for d in rng.multivariate_normal(np.zeros(4), cov_curvature, 4000)])
    np.testing.assert_allclose(np.cov(steps.T)[1:3, 1:3], cov[1:3, 1:3], rtol=0.1, atol=2e-7)
    assert cov[0, 0] > 1.0  # roll: the tube shows none


def test_span_factor_jacobians_match_central_differences():
    chain = ChainSpec(length_m=2.0)
    curvature = np.array([0.1, 0.0, 0.0, 0.0])
    measured = span_end_pose(curvature, 1.0)
    cov = end_pose_covariance(curvature, 1e-3 * np.eye(4), 1.0)
    rng = np.random.default_rng(7)
    world = {0: make_pose(rotation_from_rotvec(rng.normal(0, 0.05, 3)), rng.normal(0, 1, 3))}
    # Node 1 a little off the measurement (inside the Huber threshold: unit weight).
    world[1] = world[0] @ pose3(measured).retract(rng.normal(0, 1e-4, 6)).matrix()
    world[2] = world[1] @ measured
    link = Link(0, 1, measured, cov, sheath_span=True)
    built = build_led_graph(chain, world, [], chain.camera, robust=True, bend_sigma_rad=0.01, pose_links=[link])
    span = [built.graph.at(i) for i in range(built.graph.size())
            if isinstance(built.graph.at(i), gtsam.BetweenFactorPose3)]
    assert len(span) == 1 and list(span[0].keys()) == [X(0), X(1)]
    assert len(built.bend_factors) == 2  # the smooth-bend prior stays on that span
    factor, values = span[0], built.values
    analytic, _ = factor.linearize(values).jacobian()
    cols = []
    for key in factor.keys():
        for i in range(6):
            delta = np.zeros(6)
            delta[i] = 1e-6
            plus, minus = gtsam.Values(values), gtsam.Values(values)
            plus.update(key, values.atPose3(key).retract(delta))
            minus.update(key, values.atPose3(key).retract(-delta))
            cols.append((factor.unwhitenedError(plus) - factor.unwhitenedError(minus)) / 2e-6)
    whiten = gtsam.noiseModel.Gaussian.Covariance(cov).R()  # RᵀR = Σ⁻¹
    np.testing.assert_allclose(analytic, whiten @ np.column_stack(cols), atol=1e-4 * np.abs(analytic).max())


def test_localise_measures_the_spans_it_sees_and_stays_consistent():
    from camchain.geometry import invert_pose
    from camchain.pipeline import LocaliserConfig, localise
    from render.shapes import make_shape
    from render.simulate import simulate_chain
    from render.water import WaterModel

    # The thesis's node, where the sheath was meant to help (README, "The sheath on every span").
    chain = ChainSpec(length_m=10.0, design="ring28")
    sim = simulate_chain(chain, make_shape("random", chain.length_m, shape_seed=3), WaterModel(0.3),
                         np.random.default_rng(1), progress=False)
    loc = localise(sim.frames, chain, LocaliserConfig(sheath_spans=True))
    spans = [ln for ln in loc.pose_links if ln.sheath_span]
    assert len(spans) >= chain.node_count // 2
    assert all(ln.to_id == ln.from_id + 1 for ln in spans)
    truth = sim.truth.world_from_node
    # Each span measurement's bend error against its stated σ (χ² of the two tilts).
    chi2 = []
    for ln in spans:
        rel = invert_pose(truth[ln.from_id]) @ truth[ln.to_id]
        tilt = rotvec_from_rotation(ln.node_i_from_node_j[:3, :3].T @ rel[:3, :3])[1:]
        chi2.append(float(tilt @ np.linalg.solve(ln.covariance[1:3, 1:3], tilt)))
    assert np.mean(chi2) < 2.0 * 4.0  # 2 dof: mean 2; a loose bound on a handful of spans
    robot = chain.robot_id
    error = loc.estimate.world_from_node[robot][:3, 3] - truth[robot][:3, 3]
    assert float(error @ np.linalg.solve(loc.estimate.position_cov_world[robot], error)) < 16.0
