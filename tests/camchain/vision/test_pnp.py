import numpy as np
import pytest

from camchain.camera import rpi_v2_camera
from camchain.geometry import invert_pose, make_pose, rotation_angle_rad, rotation_from_rotvec, transform_points
from camchain.vision.pnp import p3p_solutions, solve_triplet
from camchain.vision.pnp_covariance import pose_covariance, reprojection_jacobian
from camchain.spec import default_led_positions, default_node_from_cam

CAM = rpi_v2_camera()
LEDS = default_led_positions()
NODE_FROM_CAM = default_node_from_cam()
SPACING_M = 1.0


def arc(length_m, curvature_per_m, plane_rad):
    """node_a_from_node_b along a constant-curvature arc of the tether (tangent = node x),
    bending in the plane at angle ``plane_rad`` about x: plain arc geometry, no prior."""
    roll = rotation_from_rotvec(np.array([plane_rad, 0.0, 0.0]))
    turn = curvature_per_m * length_m
    if abs(curvature_per_m) < 1e-12:
        offset, bend = np.array([length_m, 0.0, 0.0]), np.eye(3)
    else:
        offset = np.array([np.sin(turn), 1.0 - np.cos(turn), 0.0]) / curvature_per_m
        bend = rotation_from_rotvec(np.array([0.0, 0.0, turn]))
    return make_pose(roll @ bend @ roll.T, roll @ offset)


def tether_span(k, rng, max_curvature_per_m=0.3):
    """node_i_from_node_j for node j k spacings ahead, on a tether that does not bend the
    way the smooth-bend prior assumes: three arcs of random length, curvature
    0..``max_curvature_per_m`` and bending plane, then a small twist (σ 3°) at node j."""
    lengths = np.diff(np.r_[0.0, np.sort(rng.uniform(0.0, k * SPACING_M, 2)), k * SPACING_M])
    pose = np.eye(4)
    for length in lengths:
        pose = pose @ arc(length, rng.uniform(0.0, max_curvature_per_m), rng.uniform(0.0, 2 * np.pi))
    return pose @ make_pose(rotation_from_rotvec(np.array([rng.normal(0.0, 0.05), 0.0, 0.0])), np.zeros(3))


def in_view(node_i_from_node_j):
    """All three LEDs in front of node i's camera and inside its image."""
    points = transform_points(invert_pose(NODE_FROM_CAM) @ node_i_from_node_j, LEDS)
    return bool(np.all(points[:, 2] > 0.1) and np.all(CAM.in_image(CAM.project(points), margin_px=4)))


def random_spans(k, count, seed):
    """``count`` random spans of k spacings whose LEDs node i's camera sees."""
    rng = np.random.default_rng([seed, k])
    spans = []
    while len(spans) < count:
        span = tether_span(k, rng)
        if in_view(span):
            spans.append(span)
    return spans


def pixels_of(node_i_from_node_j):
    return CAM.project(transform_points(invert_pose(NODE_FROM_CAM) @ node_i_from_node_j, LEDS))


def pose_error(a, b):
    """(position error m, rotation error rad) between two poses."""
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), rotation_angle_rad(a[:3, :3].T @ b[:3, :3])


def max_range_m(k):
    return k * SPACING_M * 1.1 + 0.2  # as the localiser's reach (observe.range_bounds_m)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_p3p_candidates_hold_the_true_pose(k):
    # Exact pixels: the closest P3P solution is the truth to the solver's precision.
    # Measured on these spans: ≤ 1e-8 m / 1.5e-7 rad at k = 1, ≤ 7.5e-5 m / 0.07° at
    # k = 4 (P3P on a 53 mm triangle is ill-conditioned at range; other seeds reach
    # 4.4e-4 m / 0.15°). The other P3P roots are centimetres and degrees away.
    tol_m, tol_rad = (1e-7, 1e-6) if k == 1 else (1e-3, np.deg2rad(0.3))
    for truth in random_spans(k, 50, seed=1):
        cam_from_node = invert_pose(NODE_FROM_CAM) @ truth
        solutions = p3p_solutions(LEDS, pixels_of(truth), CAM)
        assert 1 <= len(solutions) <= 4
        best = min((pose_error(s, cam_from_node) for s in solutions), key=lambda e: e[0])
        assert best[0] < tol_m and best[1] < tol_rad


@pytest.mark.parametrize("k, curvature, plane", [(1, 0.05, 0.0), (2, 0.3, 1.2), (3, 0.25, -2.0), (4, 0.2, 2.9)])
def test_prior_is_exact_on_a_constant_curvature_arc(k, curvature, plane):
    """On one circular arc (in any plane) the tangent turns evenly on both sides of the
    chord: the smooth-bend prediction is exact, and the prior picks the true pose."""
    truth = arc(k * SPACING_M, curvature, plane)
    sol, why = solve_triplet(LEDS, pixels_of(truth), np.full(3, 0.2), CAM, NODE_FROM_CAM, max_range_m(k))
    assert sol is not None, why
    assert sol.prior_cost_rad < 1e-3
    position_m, rotation_rad = pose_error(sol.node_i_from_node_j, truth)
    assert position_m < 1e-3 and rotation_rad < np.deg2rad(0.3)


# The prior's pick on random spans (100 per k, κ ≤ 0.3 /m in three random planes plus a
# twist: not the prior's model), measured over seeds 2-11: right in 83/86/87/84 % at
# k = 1..4 (σ 2-4 points between seeds, never under 78 %; seed 2: 86/92/86/87 %), and the
# truth among the plausible alternatives in every one of the 4000 spans.
PRIOR_RIGHT_RATE = 0.75


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_prior_picks_the_true_solution_in_most_random_bends(k):
    right = 0
    spans = random_spans(k, 100, seed=2)
    for truth in spans:
        sol, why = solve_triplet(LEDS, pixels_of(truth), np.full(3, 0.2), CAM, NODE_FROM_CAM, max_range_m(k))
        assert sol is not None, why
        is_truth = [pose_error(pose, truth)[0] < 1.5e-3 and pose_error(pose, truth)[1] < np.deg2rad(0.5)
                    for pose, _ in sol.alternatives]
        assert any(is_truth)  # the chain solve can still switch to it
        right += is_truth[0]
    assert right / len(spans) >= PRIOR_RIGHT_RATE


def test_out_of_reach_triplet_is_rejected():
    uv = pixels_of(arc(2.0, 0.1, 0.4))
    sol, why = solve_triplet(LEDS, uv, np.full(3, 0.2), CAM, NODE_FROM_CAM, max_range_m=1.0)
    assert sol is None and "rejected" in why


def test_reprojection_jacobian_is_right():
    pose = invert_pose(NODE_FROM_CAM) @ tether_span(2, np.random.default_rng(2))
    jac = reprojection_jacobian(pose, LEDS, CAM)
    h = 1e-6
    for k in range(6):
        xi = np.zeros(6)
        xi[k] = h
        plus = pose @ make_pose(rotation_from_rotvec(xi[:3]), xi[3:])
        xi[k] = -h
        minus = pose @ make_pose(rotation_from_rotvec(xi[:3]), xi[3:])
        numeric = (CAM.project(transform_points(plus, LEDS)) - CAM.project(transform_points(minus, LEDS))).ravel() / (2 * h)
        # Measured: central differences agree to 1.8e-8 absolute, 1.3e-7 relative
        # (entries up to ~400 px per unit ξ).
        np.testing.assert_allclose(jac[:, k], numeric, rtol=1e-6, atol=1e-7)


def test_covariance_predicts_the_scatter_of_noisy_solutions():
    """Monte Carlo: perturb the centroids by σ, re-solve, compare with the stated covariance."""
    rng = np.random.default_rng(5)
    truth = arc(1.9, 0.2, 0.3)
    cam_from_node = invert_pose(NODE_FROM_CAM) @ truth
    uv = pixels_of(truth)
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
    # Measured over seeds 5-24 (300 draws each): 0.80-0.93, mean 0.87 (this seed 0.86):
    # the stated covariance is a little conservative.
    assert 0.75 < np.linalg.norm(scatter) / np.linalg.norm(stated) < 1.0


def test_a_kinked_spans_true_root_beyond_the_tight_gate_stays_an_alternative():
    # Two spans: straight for 1.8 m, then a 30° kink over the last 0.2 m (a wall). The
    # true root misses the smooth-bend prediction by 26°, beyond the tight gate (2 ×
    # 6.3° + 3σ of tilt); its mirror root fits the pixels as well and is within it. The
    # prior prefers the mirror; the true root must stay among the alternatives for the
    # chain to choose (it was dropped: a confident link turned ~25° the wrong way).
    plane = 3.67
    truth = arc(1.8, 0.0, plane + 1.0) @ arc(0.2, np.deg2rad(30.0) / 0.2, plane)
    sol, why = solve_triplet(LEDS, pixels_of(truth), np.full(3, 0.2), CAM, NODE_FROM_CAM, max_range_m(2), spans=2)
    assert sol is not None, why
    errors = [pose_error(pose, truth) for pose, _ in sol.alternatives]
    assert errors[0][1] > np.deg2rad(10.0)  # the prior's pick is the mirror root
    assert any(dist < 2e-3 and angle < np.deg2rad(0.5) for dist, angle in errors[1:])
    assert sol.plausible == len(sol.alternatives) == 2
