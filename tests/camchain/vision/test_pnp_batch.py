"""The batched P3P front end (`camchain.vision.pnp_batch`, `pose_covariances`,
`solve_candidates(batched=True, fast=False)`) against the per-triplet reference it
replaces, on random poses and random frames of candidates: the same choices and
reasons, the same poses and covariances bit for bit; and the fast path
(``fast=True``) against the same reference: the same choices, to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec, transform_points
from camchain.spec import ChainSpec
from camchain.vision.observe import solve_candidates
from camchain.vision.pnp import hidden_by_own_body, p3p_degeneracy
from camchain.vision.pnp_batch import degeneracies, hidden_by_own_bodies
from camchain.vision.pnp_covariance import (
    likelihood_extent_rad,
    likelihood_extents_rad,
    pose_covariance,
    pose_covariances,
)
from camchain.vision.triplets import Triplet

# The thesis's node: the fast path's recovered near-double roots are not the reference's
# jittered ones, so where one wins the choice may differ (ring70-up30, seed 7: node 1
# at 1 m, 10 mm / 8.7° off against 15 mm / 4.3°); `test_pnp_fast` checks the recovery.
CHAIN = ChainSpec(length_m=10.0, design="ring28")
CAM = CHAIN.camera
LEDS = CHAIN.nodes[1].led_positions_in_node
NODE_FROM_CAM = CHAIN.nodes[0].node_from_cam


def random_views(rng, count):
    """(count, 4, 4) cam_from_node: the LEDs 0.5–4 m ahead, from face-on to steeply tilted."""
    face_on = invert_pose(NODE_FROM_CAM)[:3, :3]
    poses = []
    for _ in range(count):
        rotation = face_on @ rotation_from_rotvec(rng.normal(0.0, 0.5, 3))
        poses.append(make_pose(rotation, [rng.normal(0, 0.2), rng.normal(0, 0.2), rng.uniform(0.5, 4.0)]))
    return np.array(poses)


def test_batched_covariances_are_the_per_pose_ones():
    rng = np.random.default_rng(3)
    poses = random_views(rng, 200)
    sigma = rng.uniform(0.05, 0.5, (200, 3))
    led_sigma = rng.choice([0.0, 5e-4], 200)
    leds = np.repeat(LEDS[None], 200, axis=0)
    for widen in (False, True):
        batched = pose_covariances(poses, leds, CAM, sigma, led_sigma, widen=widen)
        for k in range(200):
            np.testing.assert_array_equal(batched[k], pose_covariance(poses[k], LEDS, CAM, sigma[k], led_sigma[k],
                                                                      widen=widen))


def test_batched_likelihood_extents_are_the_loops():
    rng = np.random.default_rng(4)
    u = rng.normal(size=(300, 6)) * rng.choice([1e-3, 1.0, 100.0], (300, 1))
    w = rng.normal(size=(300, 6)) * rng.choice([0.0, 1e-3, 1.0, 100.0], (300, 1))
    np.testing.assert_array_equal(likelihood_extents_rad(u, w), likelihood_extent_rad(u, w))


def test_batched_body_occlusion_is_the_per_pose_test():
    rng = np.random.default_rng(5)
    poses = random_views(rng, 400)
    leds = np.repeat(LEDS[None], 400, axis=0) + rng.normal(0.0, 0.01, (400, 3, 3))
    body = np.column_stack([rng.uniform(0.02, 0.06, 400), rng.uniform(0.05, 0.3, 400)])
    body[::7] = np.nan  # no test
    batched = hidden_by_own_bodies(poses, leds, body)
    loop = [bool(np.all(np.isfinite(b))) and hidden_by_own_body(p, q, *b) for p, q, b in zip(poses, leds, body)]
    assert batched.tolist() == loop
    assert 0 < sum(loop) < len(loop)


def test_batched_degeneracies_are_the_per_triple_reasons():
    rng = np.random.default_rng(6)
    pixels = rng.uniform(-800, 1500, (200, 3, 2))
    pixels[::5, 1] = pixels[::5, 0]
    pixels[::11, 2, 0] = np.nan
    assert degeneracies(pixels, CAM) == [p3p_degeneracy(LEDS, p, CAM) for p in pixels]


def random_candidates(rng):
    """A frame's candidate triplets for camera 0: each node 1–4 ahead seen on a randomly
    bent tether with centroid noise, its blobs also read in the wrong order, and as
    other nodes; and triples mixing two nodes' blobs."""
    blobs, truth = [], {}
    for j in range(1, 5):
        pose = make_pose(rotation_from_rotvec(rng.normal(0.0, [0.05, 0.25, 0.25]) * (j if rng.random() < 0.7 else 0.1)),
                         [float(j), 0.0, 0.0])
        pose[:3, 3] += rng.normal(0.0, 0.1 * j, 3) * [0.1, 1, 1]
        uv = CAM.project(transform_points(invert_pose(NODE_FROM_CAM) @ pose, CHAIN.nodes[j].led_positions_in_node))
        truth[j] = uv + rng.normal(0.0, 0.15, uv.shape)
        blobs += [(j, k) for k in range(3)]
    sigma = rng.uniform(0.08, 0.4, (5, 3))
    candidates = []
    for j, uv in truth.items():
        for node in {j, int(rng.integers(1, 5))}:
            for order in ([0, 1, 2], [1, 2, 0], [0, 2, 1]):
                index = tuple(4 * j + k for k in order)
                candidates.append(Triplet(node, index, uv[order], sigma[j][order], float(j), float(rng.random())))
    for _ in range(6):
        a, b = rng.choice(np.arange(1, 5), 2, replace=False)
        uv = np.vstack([truth[a][:2], truth[b][:1]])
        candidates.append(Triplet(int(a), (4 * a, 4 * a + 1, 4 * b), uv, sigma[a], float(a), float(rng.random())))
    return candidates


@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize("seed", range(12))
def test_batched_solve_candidates_is_the_per_candidate_path(seed, fast):
    candidates = random_candidates(np.random.default_rng(seed))
    kwargs = dict(reach_slack=0.1, max_curvature_per_m=0.3)
    chosen, solutions, notes = solve_candidates(candidates, CHAIN, 0, CAM, fast=fast, **kwargs)
    ref_chosen, ref_solutions, ref_notes = solve_candidates(candidates, CHAIN, 0, CAM, batched=False, **kwargs)
    assert [(t.node_id, t.blob_index, t.competitors) for t in chosen] == \
        [(t.node_id, t.blob_index, t.competitors) for t in ref_chosen]
    assert notes == ref_notes
    assert solutions.keys() == ref_solutions.keys()
    for j, solution in solutions.items():
        ref = ref_solutions[j]
        if fast:
            # `camchain.vision.pnp_fast`: the chosen pose and its covariance to rounding;
            # the recovered alternatives come from other seeds (`test_pnp_fast`).
            np.testing.assert_allclose(solution.cam_from_node, ref.cam_from_node, atol=1e-9)
            np.testing.assert_allclose(solution.covariance, ref.covariance, rtol=1e-6, atol=1e-12)
            np.testing.assert_allclose([solution.prior_cost_rad, solution.reprojection_px],
                                       [ref.prior_cost_rad, ref.reprojection_px], rtol=1e-6, atol=1e-9)
            continue
        assert (solution.candidates, solution.plausible, solution.prior_cost_rad, solution.runner_up_cost_rad,
                solution.reprojection_px) == (ref.candidates, ref.plausible, ref.prior_cost_rad, ref.runner_up_cost_rad,
                                              ref.reprojection_px)
        mine = [solution.cam_from_node, solution.covariance] + [a for alt in solution.alternatives for a in alt]
        theirs = [ref.cam_from_node, ref.covariance] + [a for alt in ref.alternatives for a in alt]
        assert len(mine) == len(theirs)
        for a, b in zip(mine, theirs):
            np.testing.assert_array_equal(a, b)  # bit for bit: the chain solve downstream amplifies 1e-16


def test_a_singular_gauss_newton_system_drops_its_seed_not_the_frame():
    # `camchain run --hardware-error default` (s-curve, seed 1) crashed with numpy's
    # "Singular matrix": a recovery seed put an LED a hair in front of the lens, where the
    # distortion's Jacobian reached 1e17, so its normal matrix (entries ~1e34) swallowed
    # the 1e-9 damping and was singular in floating point.
    from camchain.vision.pnp import gauss_newton_steps

    rng = np.random.default_rng(0)
    jac = rng.normal(size=(3, 6, 6))
    normal = np.einsum("sai,saj->sij", jac, jac) + 1e-9 * np.eye(6)
    normal[1] = 1e34 * np.outer(np.arange(1.0, 7.0), np.arange(1.0, 7.0))  # rank one
    rhs = rng.normal(size=(3, 6))
    steps, solvable = gauss_newton_steps(normal, rhs)
    assert solvable.tolist() == [True, False, True] and np.all(steps[1] == 0)
    for k in (0, 2):
        assert np.array_equal(steps[k], np.linalg.solve(normal[k], rhs[k]))
    regular = normal[[0, 2]]
    steps, solvable = gauss_newton_steps(regular, rhs[[0, 2]])
    assert solvable.all() and np.array_equal(steps, np.linalg.solve(regular, rhs[[0, 2]][:, :, None])[:, :, 0])
