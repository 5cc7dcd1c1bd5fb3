"""The solve's shortcuts give what the long way gives: a repeated coarse solve's marginals
at the kept optimum (zero iterations), the joint refinement's screened and warm-started
rounds against one cold, fully converged solve, and the sparse variance-component
estimate against its dense formula."""

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from camchain.graph import bundle
from camchain.graph.bundle import LedObservation, build_led_graph, refine_with_leds
from camchain.graph.solve import ChainEstimate, solve_chain
from camchain.graph.tether_prior import bend_residual, smooth_bend_factor
from camchain.graph.variance import variance_factor
from helpers import true_pixels
from render.shapes import make_shape
from camchain.spec import ChainSpec
from test_solve import chain_poses, links_for

BEND_SIGMA_RAD = float(np.deg2rad(0.5))


def test_marginals_at_a_kept_optimum_equal_a_fresh_solve():
    rng = np.random.default_rng(3)
    poses = chain_poses(10, rng)
    links = links_for(poses, rng)
    fresh = solve_chain(10, links, np.eye(4), bend_sigma_rad=BEND_SIGMA_RAD)
    first = solve_chain(10, links, np.eye(4), bend_sigma_rad=BEND_SIGMA_RAD, marginals=False)
    again = solve_chain(10, links, np.eye(4), bend_sigma_rad=BEND_SIGMA_RAD,
                        initial_world_from_node=first.world_from_node, max_iterations=0)
    assert again.iterations == 0
    for node in fresh.world_from_node:
        np.testing.assert_allclose(again.world_from_node[node], fresh.world_from_node[node], atol=1e-12)
        np.testing.assert_allclose(again.covariance[node], fresh.covariance[node], rtol=1e-8, atol=1e-14)
    assert again.link_chi2 == fresh.link_chi2


def _noisy_chain(seed: int):  # type: ignore[no-untyped-def]
    chain = ChainSpec(length_m=8.0)
    poses = make_shape("s-curve", chain.length_m).node_poses(chain.arc_lengths_m)
    rng = np.random.default_rng(seed)
    obs = [LedObservation(o.cam_id, o.node_id, o.led_index, o.uv_px + rng.normal(0, 0.3, 2), 0.3)
           for o in true_pixels(chain, poses)]
    # One wrong link: its three LEDs 15 px off, so a round rejects it and the next starts warm.
    wrong = (obs[3].cam_id, obs[3].node_id)
    obs = [LedObservation(o.cam_id, o.node_id, o.led_index, o.uv_px + 15.0, o.sigma_px)
           if (o.cam_id, o.node_id) == wrong else o for o in obs]
    start = {k: poses[k] @ gtsam.Pose3.Expmap(rng.normal(0, 0.01, 6)).matrix() for k in range(chain.node_count)}
    start[0] = poses[0]
    return chain, ChainEstimate(world_from_node=start, status={k: "localised" for k in start}), obs, wrong


def test_screened_warm_rounds_reach_the_cold_full_optimum():
    chain, estimate, obs, wrong = _noisy_chain(5)
    refined, rejected = refine_with_leds(chain, estimate, obs, chain.camera, bend_sigma_rad=BEND_SIGMA_RAD)
    assert wrong in rejected
    kept = [o for o in obs if (o.cam_id, o.node_id) not in rejected]
    cold = build_led_graph(chain, estimate.world_from_node, kept, chain.camera, robust=True,
                           bend_sigma_rad=refined.bend_sigma_rad, pose_links=[])
    _, result = bundle._optimise(cold.graph, cold.values, cold.keys)
    for node, pose in refined.world_from_node.items():
        np.testing.assert_allclose(pose[:3, 3], result.atPose3(X(node)).translation(), atol=2e-4)


def test_sparse_variance_factor_equals_the_dense_formula():
    chain, estimate, obs, _ = _noisy_chain(6)
    built = build_led_graph(chain, estimate.world_from_node, obs, chain.camera, robust=True,
                            bend_sigma_rad=BEND_SIGMA_RAD, pose_links=[])
    chi2, redundancy = variance_factor(built.graph, built.values, built.bend_factors)
    ordering = gtsam.Ordering()
    for key in built.keys:
        ordering.push_back(key)
    jac, rhs = built.graph.linearize(built.values).jacobian(ordering)
    rows = np.cumsum([0] + [built.graph.at(i).dim() for i in range(built.graph.size())])
    picked = np.concatenate([np.arange(rows[i], rows[i + 1]) for i in built.bend_factors])
    hat = np.trace(jac[picked] @ np.linalg.solve(jac.T @ jac, jac[picked].T))
    assert abs(chi2 / np.sum(rhs[picked] ** 2) - 1) < 1e-9
    assert abs(redundancy - (len(picked) - hat)) < 1e-6 * len(picked)


def test_bend_factor_error_alone_equals_the_residual():
    rng = np.random.default_rng(2)
    values = gtsam.Values()
    for k in range(2):
        values.insert(X(k), gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(0, 0.3, 3)), rng.normal(0, 1, 3)))
    a, b = values.atPose3(X(0)), values.atPose3(X(1))
    r, _, _ = bend_residual(a.rotation().matrix(), a.translation(), b.rotation().matrix(), b.translation())
    factor = smooth_bend_factor(X(0), X(1), 0.01, robust_k=None)
    np.testing.assert_allclose(factor.unwhitenedError(values), r, atol=1e-15)
    np.testing.assert_allclose(-factor.linearize(values).getb() * 0.01, r, atol=1e-12)
