import numpy as np

from camchain.graph.consensus import consensus_start
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec
from camchain.graph.solve import Link


def _bent_chain(count: int, seed: int) -> list[np.ndarray]:
    """World poses of ``count`` nodes 1 m apart, each turned at random (0.1 rad)."""
    rng = np.random.default_rng(seed)
    poses = [np.eye(4)]
    for _ in range(count - 1):
        poses.append(poses[-1] @ make_pose(rotation_from_rotvec(rng.normal(0, 0.1, 3)), [1.0, 0, 0]))
    return poses


def test_a_wrong_link_is_outvoted_and_single_views_are_kept():
    poses = _bent_chain(8, 0)
    cov = np.eye(6) * 1e-4
    links = [Link(i, j, invert_pose(poses[i]) @ poses[j], cov) for i in range(8) for j in range(i + 1, min(i + 4, 8))]
    bad = next(ln for ln in links if (ln.from_id, ln.to_id) == (2, 5))
    bad.node_i_from_node_j[:3, 3] += [0.0, 0.8, 0.0]
    # Node 7 keeps a single view.
    links = [ln for ln in links if not (ln.to_id == 7 and ln.from_id != 6)]
    start = consensus_start(8, links, poses[0])
    assert set(start.rejected) == {(2, 5)}
    for k in range(8):
        np.testing.assert_allclose(start.world_from_node[k], poses[k], atol=1e-9)


def test_a_face_on_links_tilt_is_pulled_to_the_smooth_bend_and_a_sure_one_is_kept():
    from camchain.graph.consensus import bend_fused_start

    # A straight tether: node 1 is 1 m ahead with the same axis; the link says 20° of tilt.
    truth = make_pose(np.eye(3), [1.0, 0.0, 0.0])
    tilted = truth @ make_pose(rotation_from_rotvec(np.deg2rad([2.0, 0.0, 20.0])), np.zeros(3))
    cov = np.zeros((6, 6))
    cov[:3, :3] = np.diag(np.deg2rad([1.0, 10.0, 10.0]) ** 2)  # a face-on view's tilt
    cov[3:, 3:] = np.eye(3) * 1e-4
    fused = bend_fused_start(np.eye(4), tilted, cov, np.deg2rad(0.33))
    np.testing.assert_allclose(fused[:3, 0], [1.0, 0.0, 0.0], atol=np.deg2rad(0.5))  # axis from the bend
    np.testing.assert_allclose(fused[:3, 3], tilted[:3, 3])  # position from the link
    roll = np.arctan2(fused[2, 1], fused[1, 1])
    assert abs(roll - np.deg2rad(2.0)) < np.deg2rad(0.1)  # roll from the link
    cov[:3, :3] = np.diag(np.deg2rad([1.0, 0.01, 0.01]) ** 2)  # a view that fixes the tilt
    np.testing.assert_allclose(bend_fused_start(np.eye(4), tilted, cov, np.deg2rad(0.33)), tilted, atol=1e-3)


def test_a_wrong_link_that_wins_its_nodes_vote_is_outvoted_down_the_chain():
    # Shape 204 with ring70-peek: node 5 seen by 1 (a triplet with a foreign LED, 0.9 m
    # off) and by 4, whose triplet was ambiguous, so the unambiguous wrong view wins the
    # node; everything camera 4 sees beyond then disagrees with the chain it starts.
    poses = _bent_chain(10, 1)
    cov = np.eye(6) * 1e-4
    pairs = [(0, 1), (1, 2), (2, 3), (3, 4), (1, 5), (4, 5), (4, 6), (4, 7), (5, 6), (5, 7), (6, 7), (6, 8),
             (7, 8), (7, 9), (8, 9)]
    links = []
    for i, j in pairs:
        measured = invert_pose(poses[i]) @ poses[j]
        if (i, j) == (1, 5):
            measured[:3, 3] += [0.0, 0.9, 0.0]
        links.append(Link(i, j, measured, cov, ambiguous=(i, j) == (4, 5)))
    start = consensus_start(10, links, poses[0])
    assert set(start.rejected) == {(1, 5)}
    assert "outvoted down the chain" in start.rejected[(1, 5)]
    for k in range(10):
        np.testing.assert_allclose(start.world_from_node[k][:3, 3], poses[k][:3, 3], atol=1e-9)
    # With the walk alone, the wrong view would have stood and camera 4's three views
    # beyond node 4 gone: a walk that keeps fewer links never replaces it.
    assert len(start.links) == len(links) - 1


def _mirror_case():
    """A bent chain of 5 nodes whose node 2 is seen once, by node 1's camera, as a P3P
    pair: the prior's pick tilted 40° off (a mirror root: same place, other tilt), the
    truth second."""
    poses = _bent_chain(5, 3)
    cov = np.diag([1e-4, 3e-3, 3e-3, 1e-4, 1e-4, 1e-4])  # a face-on view: tilt σ ≈ 3°
    true_12 = invert_pose(poses[1]) @ poses[2]
    mirror_12 = true_12 @ make_pose(rotation_from_rotvec(np.deg2rad([0.0, 40.0, 0.0])), np.zeros(3))
    seen = Link(1, 2, mirror_12, cov, alternatives=((mirror_12, cov), (true_12, cov)))
    return poses, cov, seen


def test_a_mirror_root_is_outvoted_by_what_its_nodes_camera_sees_ahead():
    poses, cov, seen = _mirror_case()
    pairs = [(0, 1), (1, 3), (2, 3), (2, 4), (3, 4)]
    links = [seen] + [Link(i, j, invert_pose(poses[i]) @ poses[j], cov) for i, j in pairs]
    start = consensus_start(5, links, poses[0])
    # Under the mirror tilt node 2's camera sees node 3 0.7 m from where node 1's does.
    assert not start.rejected
    for k in range(5):
        np.testing.assert_allclose(start.world_from_node[k], poses[k], atol=1e-9)

