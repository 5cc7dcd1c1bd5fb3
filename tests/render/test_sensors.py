"""Simulated aiding sensors: reproducible by seed, spread as stated, and the localiser
gets readings, never the truth."""

from __future__ import annotations

import numpy as np
import pytest

from camchain.aiding import SENSOR_MODEL, AidingReadings
from camchain.frames import ChainTruth
from camchain.geometry import make_pose, rotation_from_rotvec
from camchain.graph.aiding import WORLD_UP, wrap_angle, yaw_of
from render import closed_loop
from render.sensors import draw_biases, simulate_readings


def _truth(count: int = 12, seed: int = 0) -> ChainTruth:
    rng = np.random.default_rng(seed)
    poses = [np.eye(4)]
    for _ in range(count - 1):
        poses.append(poses[-1] @ make_pose(rotation_from_rotvec(rng.normal(0, 0.2, 3)), [1.0, 0, 0]))
    return ChainTruth(world_from_node=np.array(poses), arc_lengths_m=np.arange(count, dtype=float))


def _read(seed: int, truth: ChainTruth, kinds=("all",)) -> AidingReadings:
    biases = draw_biases(len(truth.world_from_node), np.random.default_rng([seed, 14]))
    return simulate_readings(truth, kinds, biases, np.random.default_rng([seed, 15, 0]))


def test_same_seed_same_readings_other_seed_other_readings():
    truth = _truth()
    a, b, c = _read(4, truth), _read(4, truth), _read(5, truth)
    for k in a.up_in_node:
        np.testing.assert_array_equal(a.up_in_node[k], b.up_in_node[k])
        assert not np.allclose(a.up_in_node[k], c.up_in_node[k])
    assert a.depth_below_base_m == b.depth_below_base_m != c.depth_below_base_m
    assert a.robot_heading_rad == b.robot_heading_rad != c.robot_heading_rad
    # One kind's readings do not depend on which others are on.
    only_depth = _read(4, truth, ("depth",))
    assert only_depth.depth_below_base_m == a.depth_below_base_m and not only_depth.up_in_node


def test_readings_spread_as_the_stated_sigma():
    """Over many runs (bias and noise redrawn) the errors' spread matches the stated σ."""
    truth = _truth(count=30)
    tilt, depth, heading = [], [], []
    for seed in range(60):
        r = _read(seed, truth)
        for k, up in r.up_in_node.items():
            true_up = truth.world_from_node[k][:3, :3].T @ WORLD_UP
            tilt.append(np.arccos(np.clip(up @ true_up, -1, 1)))
        for k, d in r.depth_below_base_m.items():
            depth.append(d - (truth.world_from_node[0][2, 3] - truth.world_from_node[k][2, 3]))
        heading.append(wrap_angle(r.robot_heading_rad - yaw_of(truth.world_from_node[-1][:3, :3])))
    # Tilt is a 2-dof angle: its RMS is √2·σ per axis.
    assert np.sqrt(np.mean(np.square(tilt))) == pytest.approx(np.sqrt(2) * SENSOR_MODEL.accel_sigma_rad, rel=0.1)
    assert np.std(depth) == pytest.approx(SENSOR_MODEL.depth_sigma_m(0.0), rel=0.25)  # shallow chain
    assert np.std(heading) == pytest.approx(SENSOR_MODEL.heading_sigma_rad, rel=0.3)


def test_the_localiser_gets_readings_not_the_truth(monkeypatch):
    """run_closed_loop hands the localiser an ExtraFactors built from AidingReadings;
    the factors it builds do not sit exactly at the truth."""
    seen = {}
    real = closed_loop.aiding_factors

    def spy(readings, chain, kinds):
        seen["readings"] = readings
        return real(readings, chain, kinds)

    monkeypatch.setattr(closed_loop, "aiding_factors", spy)
    out = closed_loop.run_closed_loop(length_m=4.0, progress=False, aiding="accel,depth")
    readings = seen["readings"]
    assert isinstance(readings, AidingReadings)
    truth = out.truth.world_from_node
    for k, up in readings.up_in_node.items():
        assert not np.allclose(up, truth[k][:3, :3].T @ WORLD_UP, atol=1e-6)
    assert out.result["config"]["aiding"]["sensors"] == ["accel", "depth"]
    assert out.result["config"]["aiding"]["sigma"]["accel"]["stated_sigma_deg"] == pytest.approx(0.32, abs=0.01)
    assert out.result["robot"]["error_m"] < 0.1
