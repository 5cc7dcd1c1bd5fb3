import numpy as np

from camchain.graph.consensus import consensus_start
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec
from camchain.graph.solve import Link


def test_a_wrong_link_is_outvoted_and_single_views_are_kept():
    rng = np.random.default_rng(0)
    poses = [np.eye(4)]
    for _ in range(7):
        poses.append(poses[-1] @ make_pose(rotation_from_rotvec(rng.normal(0, 0.1, 3)), [1.0, 0, 0]))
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
