"""Closed loop on analytic LED images (no renderer): detect → triplets → PnP → gtsam."""

import numpy as np

from camchain.pipeline import localise
from camchain.spec import ChainSpec
from helpers import synthetic_chain_frames
from render.shapes import make_shape


def test_short_chain_is_localised_from_synthetic_pixels():
    chain = ChainSpec(length_m=8.0)
    poses = make_shape("s-curve", chain.length_m).node_poses(chain.arc_lengths_m)
    frames = synthetic_chain_frames(chain, poses, rng=np.random.default_rng(7))
    loc = localise(frames, chain)
    est = loc.estimate
    assert all(est.status[k] in ("base", "localised") for k in range(chain.node_count))
    errors = [np.linalg.norm(est.world_from_node[k][:3, 3] - poses[k][:3, 3]) for k in range(chain.node_count)]
    assert max(errors) < 0.10  # 10 cm over 8 m on clean synthetic spots
    # Every node ahead is seen by more than one camera somewhere along the chain.
    used = [r for r in loc.links if r.used]
    assert len(used) > chain.node_count
    # A camera that has a frame but no triplet for a node says why.
    assert all(r.reason for r in loc.links if not r.used)


def test_missing_frame_does_not_break_the_chain():
    chain = ChainSpec(length_m=6.0)
    poses = make_shape("s-curve", chain.length_m).node_poses(chain.arc_lengths_m)
    frames = [f for f in synthetic_chain_frames(chain, poses, rng=np.random.default_rng(8)) if f.node_id != 2]
    loc = localise(frames, chain)
    assert loc.failed_frames == {2: "no frame"}
    assert loc.estimate.status[chain.robot_id] == "localised"
    assert all(r.reason == "no frame from this camera" for r in loc.links if r.from_id == 2)


def test_a_node_beyond_the_tethers_reach_is_not_vouched_for():
    from camchain.graph.solve import ChainEstimate
    from camchain.pipeline import flag_beyond_reach

    chain = ChainSpec(length_m=4.0)
    poses = {k: np.eye(4) for k in range(chain.node_count)}
    for k in poses:
        poses[k][0, 3] = float(chain.arc_lengths_m[k])  # a straight tether: exactly its reach
    est = ChainEstimate(world_from_node=dict(poses), status={k: "localised" for k in poses})
    flag_beyond_reach(chain, est)
    assert all(v == "localised" for v in est.status.values())
    far = np.eye(4)
    far[0, 3] = 40.0  # node 3 at 40 m on a 4 m tether
    est.world_from_node[3] = far
    flag_beyond_reach(chain, est)
    assert est.status[2] == "localised"
    assert est.status[3].startswith("inconsistent (node 3 estimated 40.0 m") and est.status[4].startswith("inconsistent")
