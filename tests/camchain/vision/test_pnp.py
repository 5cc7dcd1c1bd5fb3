import numpy as np
import pytest

from camchain.camera import rpi_v2_camera
from camchain.geometry import invert_pose, make_pose, rotation_angle_rad, rotation_from_rotvec, transform_points
from camchain.vision.pnp import p3p_solutions, pose_covariance, reprojection_jacobian, solve_triplet
from camchain.spec import default_led_positions, default_node_from_cam

CAM = rpi_v2_camera()
LEDS = default_led_positions()
NODE_FROM_CAM = default_node_from_cam()


def node_ahead(distance, bend_rad, rng):
    """node_i_from_node_j for a smooth bend: j at `distance` along a chord at half the bend."""
    axis = np.array([0.0, 0.0, 1.0])
    half = rotation_from_rotvec(axis * bend_rad / 2)
    chord = half @ np.array([distance, 0.0, 0.0])
    rotation = rotation_from_rotvec(axis * bend_rad) @ rotation_from_rotvec(rng.normal(0, 0.02, 3))
    return make_pose(rotation, chord + rng.normal(0, 0.01, 3))


@pytest.mark.parametrize("distance,bend", [(0.9, 0.05), (1.9, 0.2), (2.9, -0.3), (3.9, 0.4)])
def test_p3p_with_prior_recovers_known_pose(distance, bend):
    rng = np.random.default_rng(int(distance * 10))
    truth = node_ahead(distance, bend, rng)
    cam_from_node = invert_pose(NODE_FROM_CAM) @ truth
    uv = CAM.project(transform_points(cam_from_node, LEDS))
    sols = p3p_solutions(LEDS, uv, CAM)
    assert 1 <= len(sols) <= 4
    assert any(np.allclose(s, cam_from_node, atol=1e-6) for s in sols)
    sol, why = solve_triplet(LEDS, uv, np.full(3, 0.2), CAM, NODE_FROM_CAM, max_range_m=distance + 0.5)
    assert sol is not None, why
    np.testing.assert_allclose(sol.node_i_from_node_j[:3, 3], truth[:3, 3], atol=1e-6)
    assert rotation_angle_rad(sol.node_i_from_node_j[:3, :3].T @ truth[:3, :3]) < 1e-6


def test_out_of_reach_triplet_is_rejected():
    truth = node_ahead(2.0, 0.1, np.random.default_rng(0))
    uv = CAM.project(transform_points(invert_pose(NODE_FROM_CAM) @ truth, LEDS))
    sol, why = solve_triplet(LEDS, uv, np.full(3, 0.2), CAM, NODE_FROM_CAM, max_range_m=1.0)
    assert sol is None and "rejected" in why


def test_reprojection_jacobian_is_right():
    pose = invert_pose(NODE_FROM_CAM) @ node_ahead(1.5, 0.2, np.random.default_rng(2))
    jac = reprojection_jacobian(pose, LEDS, CAM)
    h = 1e-7
    for k in range(6):
        xi = np.zeros(6)
        xi[k] = h
        plus = pose @ make_pose(rotation_from_rotvec(xi[:3]), xi[3:])
        xi[k] = -h
        minus = pose @ make_pose(rotation_from_rotvec(xi[:3]), xi[3:])
        numeric = (CAM.project(transform_points(plus, LEDS)) - CAM.project(transform_points(minus, LEDS))).ravel() / (2 * h)
        np.testing.assert_allclose(jac[:, k], numeric, rtol=1e-4, atol=1e-2)


def test_covariance_predicts_the_scatter_of_noisy_solutions():
    """Monte Carlo: perturb the centroids by σ, re-solve, compare with the stated covariance."""
    rng = np.random.default_rng(5)
    truth = node_ahead(1.9, 0.2, rng)
    cam_from_node = invert_pose(NODE_FROM_CAM) @ truth
    uv = CAM.project(transform_points(cam_from_node, LEDS))
    sigma = 0.1
    cov = pose_covariance(cam_from_node, LEDS, CAM, np.full(3, sigma))
    positions = []
    for _ in range(300):
        sol, _ = solve_triplet(LEDS, uv + rng.normal(0, sigma, uv.shape), np.full(3, sigma), CAM, NODE_FROM_CAM, 3.0)
        if sol is not None:
            positions.append((invert_pose(cam_from_node) @ sol.cam_from_node)[:3, 3])
    scatter = np.std(np.array(positions), axis=0)
    stated = np.sqrt(np.diag(cov)[3:])
    # Range (camera z = node x) is the best-conditioned: check the pooled figure.
    assert 0.5 < np.linalg.norm(scatter) / np.linalg.norm(stated) < 2.0
