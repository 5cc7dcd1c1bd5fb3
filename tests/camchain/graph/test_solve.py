import numpy as np

from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec
from camchain.graph.bundle import links_to_drop
from camchain.graph.solve import Link, solve_chain, worst_per_neighbourhood


def chain_poses(n, rng):
    poses = [np.eye(4)]
    for _ in range(n - 1):
        step = make_pose(rotation_from_rotvec(rng.normal(0, 0.1, 3)), [1.0, 0, 0])
        poses.append(poses[-1] @ step)
    return np.array(poses)


def links_for(poses, rng, sigma_t=0.005, sigma_r=0.02, ahead=3, skip=()):
    cov = np.diag([sigma_r**2] * 3 + [sigma_t**2] * 3)
    out = []
    for i in range(len(poses)):
        for j in range(i + 1, min(i + ahead + 1, len(poses))):
            if (i, j) in skip:
                continue
            rel = invert_pose(poses[i]) @ poses[j]
            noise = make_pose(rotation_from_rotvec(rng.normal(0, sigma_r, 3)), rng.normal(0, sigma_t, 3))
            out.append(Link(i, j, rel @ noise, cov))
    return out


def test_noise_free_links_give_the_truth():
    rng = np.random.default_rng(0)
    poses = chain_poses(8, rng)
    links = links_for(poses, rng, sigma_t=1e-9, sigma_r=1e-9)
    for ln in links:
        ln.covariance[:] = np.diag([1e-4] * 3 + [1e-4] * 3)
    est = solve_chain(8, links, poses[0])
    for k in range(8):
        np.testing.assert_allclose(est.world_from_node[k], poses[k], atol=1e-6)


def test_missing_links_skip_nodes_and_unreachable_nodes_are_reported():
    rng = np.random.default_rng(1)
    poses = chain_poses(8, rng)
    # Nobody sees node 3; nodes 6 and 7 are cut off from everything before them.
    links = [ln for ln in links_for(poses, rng) if ln.to_id != 3 and ln.from_id != 3]
    links = [ln for ln in links if not (ln.from_id < 6 <= ln.to_id)]
    est = solve_chain(8, links, poses[0])
    assert est.status[3] == "not seen"
    assert est.status[4] == "localised"  # skipped over node 3
    assert est.status[6] == "not seen" and est.status[7] == "disconnected"
    assert set(est.world_from_node) == {0, 1, 2, 4, 5}
    assert np.linalg.norm(est.world_from_node[5][:3, 3] - poses[5][:3, 3]) < 0.2


def test_covariance_grows_along_the_chain_and_outlier_is_flagged():
    rng = np.random.default_rng(2)
    poses = chain_poses(10, rng)
    links = links_for(poses, rng)
    est = solve_chain(10, links, poses[0])
    sig = [np.trace(est.position_cov_world[k]) for k in range(10)]
    assert sig[9] > sig[5] > sig[1]
    assert not est.rejected_links
    bad = links[5]
    bad.node_i_from_node_j[:3, 3] += [0.0, 0.5, 0.0]
    est = solve_chain(10, links, poses[0])
    assert (bad.from_id, bad.to_id) in est.rejected_links


def test_one_round_drops_only_the_worst_of_overlapping_spans():
    # A wrong skip-ahead link 25→29 bends nodes 26–28 out of shape, so the right link
    # 27→28 fails too (held-out shape 107, ring70-peek): it must be judged again after
    # the worst is gone, not dropped beside it. Disjoint spans are dropped together.
    chi2 = {(25, 29): 290542.0, (27, 28): 156858.0, (26, 28): 5047.0, (10, 12): 900.0, (12, 13): 50.0}
    assert worst_per_neighbourhood(chi2) == [(25, 29), (10, 12)]


def test_a_refinement_round_drops_the_failing_suspects_first():
    # Held-out shape 116 (ring70-peek): the coarse solve rejected a false triplet 20→23
    # (3 m); back in the per-LED refinement it pulled node 23 so far that the right 1-m
    # link 22→23 failed worse (χ² 68041 against 17433) and was dropped instead.
    bad = {(22, 23): 68041.0, (20, 23): 17433.0, (5, 6): 40.0}
    assert links_to_drop(bad, {(20, 23), (1, 2)}) == [(20, 23)]
    assert links_to_drop(bad, set()) == [(22, 23), (5, 6)]
