"""A link the triplet size pre-gate refused says so (camchain.vision.observe), rather
than blaming P3P for a triplet it never solved."""

import numpy as np

from camchain.geometry import invert_pose, transform_points
from camchain.spec import ChainSpec
from camchain.vision.detect import FrameDetections, LedBlob
from camchain.vision.observe import observe_detections
from camchain.vision.triplets import TripletConfig, triplet_candidates
from render import make_shape

CHAIN = ChainSpec(length_m=4.0)


def _node_blobs(shrink: float) -> tuple[LedBlob, ...]:
    """Node 1's three LEDs as camera 0 sees them on a straight tether, their triangle
    shrunk about its centre by ``shrink`` (so it looks ``1/shrink`` times as far)."""
    poses = make_shape("straight", CHAIN.length_m).node_poses(CHAIN.arc_lengths_m)
    cam_from_world = invert_pose(poses[0] @ CHAIN.nodes[0].node_from_cam)
    uv = CHAIN.camera.project(transform_points(cam_from_world @ poses[1], CHAIN.nodes[1].led_positions_in_node))
    uv = uv.mean(axis=0) + shrink * (uv - uv.mean(axis=0))
    return tuple(LedBlob(p, 0.1, c, np.full(3, 500.0), 120.0, 12, False)
                 for p, c in zip(uv, CHAIN.nodes[1].led_colours))


def _observe(blobs):  # type: ignore[no-untyped-def]
    return observe_detections(FrameDetections(0, blobs, 1.5, 15.0), CHAIN.camera, CHAIN, 0, triplets=TripletConfig(),
                              reach_slack=0.5, max_curvature_per_m=0.6)


def test_a_triplet_too_small_for_its_reach_is_reported_as_refused_by_its_size():
    refused: dict[int, tuple[float, float]] = {}
    assert not [t for t in triplet_candidates(FrameDetections(0, _node_blobs(0.1), 1.5, 15.0), CHAIN.camera, CHAIN, 0,
                                              refused=refused) if t.node_id == 1]
    guess, reach = refused[1]
    assert guess > reach > 0 and 8.0 < guess < 12.0  # ten times the true 1 m
    note = _observe(_node_blobs(0.1)).notes[1]
    assert note.startswith("rejected: its triplet looks too small to be within reach (range guess")
    assert "P3P" not in note


def test_a_triplet_the_gate_passes_is_solved_and_noted_nowhere():
    refused: dict[int, tuple[float, float]] = {}
    triplet_candidates(FrameDetections(0, _node_blobs(1.0), 1.5, 15.0), CHAIN.camera, CHAIN, 0, refused=refused)
    assert 1 not in refused
    obs = _observe(_node_blobs(1.0))
    assert 1 in obs.solutions and 1 not in obs.notes
