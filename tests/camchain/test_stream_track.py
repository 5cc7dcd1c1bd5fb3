"""Tracking in the streaming localiser (`camchain.stream_track`, ``Localiser(tracking=True)``):
the windowed detector finds what the whole-frame one does, the joint association tells
a swap of two same-coloured LEDs from the truth and refuses an ambiguous one, a
tracked sequence gives the snapshot path's estimate, and a lost node falls back to the
snapshot."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from camchain import ChainSpec, Localiser
from camchain.errors import ConfigError
from camchain.frames import Frame
from camchain.geometry import make_pose, rotation_from_rotvec
from camchain.spec import LedColour
from camchain.stream_track import associate, detect_in_windows, gate_windows
from camchain.vision import detect_leds
from camchain.vision.detect import LedBlob
from tests.helpers import draw_spots, synthetic_chain_frames

PERIOD_S = 0.1


def _blob(uv, colour, sigma=0.1) -> LedBlob:  # type: ignore[no-untyped-def]
    return LedBlob(np.asarray(uv, dtype=float), sigma, colour, np.ones(3), 100.0, 10, False)


def test_detection_in_windows_finds_the_whole_frames_blobs():
    spec = ChainSpec(length_m=3.0)
    uv = np.array([[100.3, 200.7], [110.2, 195.1], [400.6, 300.2]])
    colours = [LedColour.RED, LedColour.GREEN, LedColour.BLUE]
    image = draw_spots(spec.camera, uv, colours, rng=np.random.default_rng(3))
    whole = detect_leds(image, 0)
    cov = np.repeat(np.eye(2)[None] * 4.0, 3, axis=0)
    windows = gate_windows(uv, cov, image.shape[:2], 40)
    assert len(windows) == 2  # the two near spots share one window
    found = detect_in_windows(image, 0, windows, (whole.noise_dn, whole.shot_gain_dn))
    assert len(found.blobs) == len(whole.blobs) == 3
    for a, b in zip(whole.blobs, found.blobs):
        assert np.allclose(a.uv_px, b.uv_px) and a.sigma_px == pytest.approx(b.sigma_px) and a.colour is b.colour


def test_the_joint_gate_tells_a_swap_from_the_truth_and_refuses_ambiguity():
    green, blue = LedColour.GREEN, LedColour.BLUE
    uv = np.array([[300.0, 240.0], [306.0, 236.0], [312.0, 240.0]])  # two greens 6 px apart
    colours = [green, green, blue]
    # a node's LEDs move together: a common 4-px shift (σ), each LED 0.3 px on its own
    cov = np.kron(np.ones((3, 3)), np.eye(2) * 16.0) + np.eye(6) * 0.09
    shift = np.array([3.0, -2.0])
    blobs = [_blob(uv[1] + shift, green), _blob(uv[2] + shift, blue), _blob(uv[0] + shift, green)]
    match, why = associate(blobs, uv, cov, colours, [[0, 1, 2]], np.full(3, 0.1))
    assert match == [2, 0, 1] and why == ["", "", ""]
    # with only a common shift known (no geometry), the two greens can be swapped
    loose = np.eye(6) * 16.0
    match, why = associate(blobs, uv, loose, colours, [[0, 1, 2]], np.full(3, 0.1))
    assert match == [None, None, None] and why[0] == "ambiguous"
    # an LED with no blob of its colour in its gate is lost; its node goes on
    match, why = associate(blobs[:2], uv, cov, colours, [[0, 1, 2]], np.full(3, 0.1))
    assert why[0] == "lost" and match[1:] == [0, 1]


def _spec() -> ChainSpec:
    return ChainSpec(length_m=4.0)


def _poses(spec: ChainSpec, time_s: float) -> np.ndarray:
    """A chain bending evenly, swaying slowly (about 1 cm and 0.3° per epoch at the end)."""
    poses = [spec.world_from_base]
    for i in range(1, spec.node_count):
        turn = np.array([0.0, 0.05 * np.cos(0.6 * time_s + 0.3 * i), 0.05 * np.sin(0.5 * time_s + 0.2 * i)])
        chord = poses[-1][:3, :3] @ rotation_from_rotvec(turn / 2) @ np.array([1.0, 0.0, 0.0])
        poses.append(make_pose(poses[-1][:3, :3] @ rotation_from_rotvec(turn), poses[-1][:3, 3] + chord))
    return np.array(poses)


@pytest.fixture(scope="module")
def sequence():
    spec = _spec()
    rng = np.random.default_rng(5)
    sets = []
    for k in range(6):
        frames = synthetic_chain_frames(spec, _poses(spec, k * PERIOD_S), rng=rng)
        sets.append([replace(f, timestamp_s=k * PERIOD_S) for f in frames])
    return spec, sets


def _run(spec, sets, **kwargs):  # type: ignore[no-untyped-def]
    loc = Localiser(spec, covariances="robot", **kwargs)
    estimates = []
    for k, frames in enumerate(sets):
        for frame in frames:
            loc.add_frame(frame)
        estimates.append(loc.update(k * PERIOD_S))
    return loc, estimates


def test_a_tracked_sequence_gives_the_snapshot_paths_estimate(sequence):
    spec, sets = sequence
    _, snapshots = _run(spec, sets)
    tracker, tracked = _run(spec, sets, tracking=True, check_epochs=100)
    assert sum(e.snapshot is None for e in tracked) >= 3, tracker.track_log  # most epochs tracked
    robot = spec.node_count - 1
    for a, b in zip(snapshots, tracked):
        assert set(a.world_from_node) == set(b.world_from_node)
        gap = np.linalg.norm(a.world_from_node[robot][:3, 3] - b.world_from_node[robot][:3, 3])
        sigma = np.sqrt(np.trace(a.covariance[robot][3:, 3:]))
        assert gap < max(2.0 * sigma, 0.01), (a.epoch, gap, sigma)
    truth = _poses(spec, (len(sets) - 1) * PERIOD_S)[robot]
    assert np.linalg.norm(tracked[-1].world_from_node[robot][:3, 3] - truth[:3, 3]) < 0.05


def test_a_lost_node_falls_back_to_the_snapshot(sequence):
    spec, sets = sequence
    dark = sets[3][0]  # camera 0 sees no LED at all in epoch 3: every node it tracked is lost
    blank = Frame(dark.node_id, draw_spots(spec.camera, np.zeros((0, 2)), [], rng=np.random.default_rng(1)),
                  dark.camera, dark.timestamp_s)
    tracker, estimates = _run(spec, sets[:3] + [[blank] + sets[3][1:]] + sets[4:], tracking=True, check_epochs=100)
    assert estimates[3].snapshot is not None and "timings_s" and "snapshot" in estimates[3].timings_s
    assert any(epoch == 3 and "node lost" in why for epoch, why in tracker.track_log), tracker.track_log
    assert estimates[4].snapshot is None  # and tracking resumes from that snapshot
    assert tracker.covariance(1).shape == (6, 6) and 1 not in estimates[-1].covariance  # on request


def test_periodic_check_and_options():
    spec = _spec()
    with pytest.raises(ConfigError, match="check_epochs"):
        Localiser(spec, tracking=True, check_epochs=0)
    with pytest.raises(ConfigError, match="relinearize_skip"):
        Localiser(spec, relinearize_skip=0)
    with pytest.raises(ConfigError, match="covariances"):
        Localiser(spec, covariances="some")
