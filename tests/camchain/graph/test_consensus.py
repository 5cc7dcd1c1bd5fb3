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
