"""Asynchronous capture (render.capture): the cameras' clocks, the dynamics sampled at
every capture time, each view rendered at its own time, and `camchain run`'s options."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from camchain.camera import rpi_v2_camera
from camchain.cli.main import main
from camchain.errors import ConfigError
from camchain.geometry import invert_pose, transform_points
from camchain.io.dataset import load_dataset
from camchain.spec import ChainSpec
from render import WaterModel, capture_schedule, simulate_chain
from render.capture import check_capture, interpolate_records
from render.dynamics.scenario import CAPTURE_RECORD_S, RAMP_S, run_dynamic

LENGTH = 4.0  # short and small, to keep the tests fast
CAMERAS = [0, 1, 2, 3]


def test_capture_times_follow_period_phase_and_jitter():
    s = capture_schedule(CAMERAS, 30, period_s=0.1, jitter_s=0.02, rng=np.random.default_rng(3), start_s=2.0)
    assert s.times_s.shape == (30, 4) and s.camera_ids == (0, 1, 2, 3)
    assert np.all((0.0 <= s.phase_s) & (s.phase_s < 0.1)) and len(set(np.round(s.phase_s, 9))) == 4
    ticks = 2.0 + 0.1 * np.arange(30)[:, None] + s.phase_s[None, :]
    offset = s.times_s - ticks
    assert np.abs(offset).max() <= 0.02 and np.abs(offset).max() > 0.015  # bounded, and used
    assert abs(offset.mean()) < 0.005 and offset.std() > 0.005  # zero-mean, per node per frame
    assert np.all(np.diff(s.times_s, axis=0) > 0)  # each camera's captures stay in order
    assert np.allclose(s.reference_times_s, 2.0 + 0.1 * (np.arange(30) + 0.5))
    assert s.frame_times(4) == {c: float(t) for c, t in zip(CAMERAS, s.times_s[4])}
    same = capture_schedule(CAMERAS, 30, period_s=0.1, jitter_s=0.02, rng=np.random.default_rng(3), start_s=2.0)
    other = capture_schedule(CAMERAS, 30, period_s=0.1, jitter_s=0.02, rng=np.random.default_rng(4), start_s=2.0)
    assert np.array_equal(same.times_s, s.times_s) and not np.allclose(other.times_s, s.times_s)
    trigger = capture_schedule(CAMERAS, 3, period_s=0.1, jitter_s=0.0, rng=np.random.default_rng(3),
                               free_running=False)
    assert np.allclose(trigger.times_s, trigger.reference_times_s[:, None])  # one shared trigger


@pytest.mark.parametrize("period, jitter, message", [
    (-0.1, 0.0, "positive number of seconds"),
    (0.0, 0.0, "positive number of seconds"),
    (float("nan"), 0.0, "positive number of seconds"),
    (0.1, 0.05, "below half the period"),
    (0.1, -0.01, "below half the period"),
    (None, 0.02, "needs a capture period"),
])
def test_bad_capture_values_are_refused(period, jitter, message):
    with pytest.raises(ConfigError, match=message):
        check_capture(period, jitter)


def test_interpolation_between_records_is_linear():
    times = np.array([0.0, 0.01, 0.02])
    values = np.array([[0.0, 1.0], [1.0, 1.0], [3.0, 0.0]])
    assert np.allclose(interpolate_records(times, values, 0.015), [2.0, 0.5])
    assert np.allclose(interpolate_records(times, values, np.array([0.0, 0.02])), values[[0, 2]])
    with pytest.raises(ConfigError, match="outside the simulated"):
        interpolate_records(times, values, 0.03)


@pytest.fixture(scope="module")
def moving():
    """A short dynamic run at cruising speed, cameras 0.15 s apart so the robot moves ~3 cm."""
    schedule = capture_schedule(CAMERAS, 1, period_s=0.6, jitter_s=0.0, rng=np.random.default_rng(1),
                                start_s=RAMP_S + 1.0)
    schedule = dataclasses.replace(schedule, times_s=np.array([[0.05, 0.2, 0.35, 0.5]]) + RAMP_S + 1.0)
    return run_dynamic(LENGTH, 1, rng=np.random.default_rng(2), segments=20, capture=schedule)


def test_the_dynamics_are_sampled_at_every_capture_time(moving):
    sim = moving.simulation
    assert np.allclose(np.diff(sim.times_s), CAPTURE_RECORD_S)
    assert sim.times_s[-1] >= moving.capture.times_s.max()
    assert np.allclose(moving.times_s, moving.capture.reference_times_s)
    own = moving.camera_shapes(0)
    assert set(own) == set(CAMERAS)
    for cam, t in moving.capture.frame_times(0).items():  # the robot end is where its path puts it
        assert np.allclose(own[cam].points_m[-1], moving.path.position_m(t), atol=2e-3)
    assert np.linalg.norm(own[3].points_m[-1] - own[0].points_m[-1]) > 0.05  # it moved between the captures
    assert np.allclose(own[0].node_poses(np.array([0.0]))[0], moving.shapes[0].node_poses(np.array([0.0]))[0])


def _project(chain, truth, cam, node):
    world_from_cam = truth.world_from_node[cam] @ chain.nodes[cam].node_from_cam
    leds_world = transform_points(truth.world_from_node[node], chain.nodes[node].led_positions_in_node)
    return chain.camera.project(transform_points(invert_pose(world_from_cam), leds_world))


def test_each_view_is_rendered_at_its_own_capture_time(moving):
    chain = ChainSpec(length_m=LENGTH, spacing_m=1.0, camera=rpi_v2_camera((320, 240)))
    own = moving.camera_shapes(0)
    sim = simulate_chain(chain, moving.shapes[0], WaterModel(0.0), np.random.default_rng(1), progress=False,
                         camera_shapes=own)
    robot, checked = chain.robot_id, 0
    for cam in (1, 2, 3):
        leds = sim.led_truth[cam].for_node(robot)
        if len(leds.led_index) < 3:  # the robot is out of this camera's view
            continue
        checked += 1
        at_own = _project(chain, sim.camera_truth[cam], cam, robot)[leds.led_index]
        at_reference = _project(chain, sim.truth, cam, robot)[leds.led_index]
        assert np.allclose(leds.pixels_uv, at_own, atol=1e-6)
        # the robot moved between the reference time and this capture, and the image shows it where it was
        shift = np.linalg.norm(at_own - at_reference, axis=1).min()
        assert shift > 1.0, f"camera {cam}: the robot's LEDs moved only {shift:.2f} px"
        image = next(f for f in sim.frames if f.node_id == cam).image_rgb.astype(float).sum(axis=2)
        for own_uv, reference_uv in zip(at_own[leds.visible], at_reference[leds.visible]):
            glow, there = (image[int(round(v)), int(round(u))] if 0 <= round(u) < 320 and 0 <= round(v) < 240 else 0.0
                           for u, v in (own_uv, reference_uv))
            assert glow > there + 50, f"camera {cam}: the LED's core is not where its capture time puts it"
    assert checked >= 2
    # the robot itself (a camera's truth per capture): where the dynamics put it then
    t1, t3 = moving.capture.frame_times(0)[1], moving.capture.frame_times(0)[3]
    moved = sim.camera_truth[3].world_from_node[robot][:3, 3] - sim.camera_truth[1].world_from_node[robot][:3, 3]
    assert np.allclose(moved, moving.path.position_m(t3) - moving.path.position_m(t1), atol=3e-3)


def test_one_shared_shape_renders_as_the_synchronous_simulator(moving):
    chain = ChainSpec(length_m=LENGTH, spacing_m=1.0, camera=rpi_v2_camera((160, 120)))
    shape = moving.shapes[0]
    plain = simulate_chain(chain, shape, WaterModel(0.3), np.random.default_rng(5), progress=False)
    moved = simulate_chain(chain, shape, WaterModel(0.3), np.random.default_rng(5), progress=False,
                           camera_shapes={k: shape for k in chain.camera_ids()})
    for a, b in zip(plain.frames, moved.frames):
        assert np.array_equal(a.image_rgb, b.image_rgb)


RUN = ["run", "--scenario", "dynamic", "--length", str(LENGTH), "--resolution", "160x120", "--no-progress"]


@pytest.mark.parametrize("argv, message", [
    (["--capture-period", "-0.1"], "must be > 0"),
    (["--capture-period", "0.1", "--capture-jitter", "0.05"], "--capture-jitter must be >= 0 and below half"),
    (["--capture-jitter", "0.01"], "need --capture-period"),
    (["--capture-sync"], "need --capture-period"),
    (["--capture-period", "0.1", "--scenario", "arc"], "needs a moving tether"),
])
def test_bad_capture_options_are_one_line(argv, message, capsys):
    assert main([*RUN, *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_a_run_records_and_its_dataset_keeps_every_frames_capture_time(tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*RUN, "--frames", "2", "--capture-period", "0.1", "--capture-jitter", "0.02", "--seed", "1",
                 "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert re.search(r"frame 1: robot error .* links used, captured 2\.\d{3}–2\.\d{3} s", table), table
    result = json.loads((out / "result.json").read_text())
    assert result["config"]["capture"]["period_s"] == 0.1 and result["config"]["capture_jitter_s"] == 0.02
    first, last = (f["capture"] for f in result["frames"])
    assert last == result["capture"]
    assert last["reference_time_s"] == pytest.approx(first["reference_time_s"] + 0.1)
    stamps = {int(k): v for k, v in last["capture_times_s"].items()}
    assert set(stamps) == {0, 1, 2, 3} and len(set(stamps.values())) == 4
    for cam, t in stamps.items():  # period + the camera's phase + its jitter
        tick = RAMP_S + 0.1 + result["config"]["capture"]["phase_s"][str(cam)]
        assert abs(t - tick) <= 0.02
        assert float(first["capture_times_s"][str(cam)]) == pytest.approx(t - 0.1, abs=0.04)
    dataset = load_dataset(out)
    assert {f.node_id: f.timestamp_s for f in dataset.frames} == pytest.approx(stamps, abs=1e-9)


def test_captures_past_the_end_of_the_drive_are_refused(capsys):
    assert main([*RUN, "--frames", "100", "--capture-period", "1.0", "--seed", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "outside the robot's drive" in err
