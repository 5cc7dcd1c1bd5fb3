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
