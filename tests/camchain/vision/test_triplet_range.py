"""The triplet pre-gate's range from the triangle's size: right face-on, a lower bound
only on a tilted view (foreshortening shrinks the image), so an oblique node within
reach is a candidate."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camchain.geometry import make_pose, transform_points
from camchain.spec import NODE_DESIGNS, ChainSpec
from camchain.vision.detect import FrameDetections, LedBlob
from camchain.vision.pnp import MAX_FACING_ANGLE_RAD
from camchain.vision.triplets import min_foreshortening, triplet_candidates


def _chain(design):
    return ChainSpec(length_m=8.0, spacing_m=1.0, design=design)


def _rotation(axis, angle_rad):
    """Rodrigues: a rotation by ``angle_rad`` about the unit ``axis``."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * k + (1 - np.cos(angle_rad)) * k @ k


def _view(chain, cam_id, k, range_m, tilt_rad, turn_rad):
    """Blobs of node cam_id+k's LEDs, the node ``range_m`` straight ahead of the camera,
    turned ``tilt_rad`` from facing it about an axis at ``turn_rad`` round the view."""
    node_from_cam = chain.nodes[cam_id].node_from_cam
    axis = np.array([0.0, np.cos(turn_rad), np.sin(turn_rad)])
    cam_pos = node_from_cam[:3, 3]
    node_i_from_node_j = make_pose(_rotation(axis, tilt_rad), cam_pos + [range_m, 0.0, 0.0])
    spec = chain.nodes[cam_id + k]
    points = transform_points(np.linalg.inv(node_from_cam) @ node_i_from_node_j, spec.led_positions_in_node)
    uv = chain.camera.project(points)
    assert chain.camera.in_image(uv).all()
    blobs = tuple(LedBlob(p, 0.1, c, np.ones(3), 150.0, 9, False) for p, c in zip(uv, spec.led_colours))
    return FrameDetections(cam_id, blobs, 1.5, 15.0)


def _found(chain, det, cam_id, node_id):
    return [t for t in triplet_candidates(det, chain.camera, chain, cam_id) if t.node_id == node_id
            and sorted(t.blob_index) == [0, 1, 2]]


@pytest.mark.parametrize("design", ["ring70-up30", "ring28"])
def test_face_on_range_guess_is_the_range(design):
    # The image's median side against the spec's median side: the mean side (the old
    # statistic) put it 22–24 % too far.
    chain = _chain(design)
    found = _found(chain, _view(chain, 0, 2, 2.0, 0.0, 0.0), 0, 2)
    assert len(found) == 1
    assert found[0].range_guess_m == pytest.approx(2.0 - 0.062, rel=0.02)  # to the LEDs, on the back face


@pytest.mark.parametrize("design", ["ring70-up30", "ring28"])
def test_oblique_node_within_reach_is_a_candidate(design):
    # Node 3 ahead at 3.2 m (reach 3·1.15 + 0.25 = 3.7 m), turned 60° sideways (a bend
    # about its vertical axis): its triangle looks narrower, its median side shorter,
    # so its size says it is past reach. It was rejected.
    chain = _chain(design)
    det = _view(chain, 1, 3, 3.2, np.deg2rad(60.0), np.pi / 2)
    found = _found(chain, det, 1, 4)
    assert len(found) == 1
    assert found[0].range_guess_m > 3.7  # the size alone is past reach


def test_a_face_on_node_beyond_reach_is_still_refused():
    # Node 1 ahead seen face-on at 4 m is beyond any tilt's excuse (reach 1.4 m, the
    # most foreshortening lets its size stand for ≤ 1.4 m / 0.42 ≈ 3.3 m).
    chain = _chain("ring70-up30")
    assert not _found(chain, _view(chain, 0, 1, 4.0, 0.0, 0.0), 0, 1)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(sorted(NODE_DESIGNS)), st.floats(1.0, 4.0), st.floats(0.0, 1.0), st.floats(0.0, 2 * np.pi))
def test_shrunk_range_guess_never_exceeds_the_range(design, range_m, tilt_frac, turn_rad):
    # Any view within the facing cone: the guess shrunk by the most a tilt foreshortens
    # is at most the range (to the perspective of the LEDs' depth spread, ≤ 0.15 m).
    chain = _chain(design)
    tilt = tilt_frac * MAX_FACING_ANGLE_RAD
    cam_id = 0
    det = _view(chain, cam_id, 4, range_m, tilt, turn_rad)
    guesses = [t.range_guess_m for t in triplet_candidates(det, chain.camera, chain, cam_id) if t.node_id == 4]
    if guesses:  # the triangle's shape test may refuse a very oblique view
        assert guesses[0] * min_foreshortening(chain, 4) <= range_m + 0.15
