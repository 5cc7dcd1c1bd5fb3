"""Simulated aiding sensors: what each node's accelerometer and pressure sensor and the
robot's gyro heading read, from the truth, with noise and a bias drawn once per node.

The figures (1-σ) are `camchain.aiding.SensorModel`'s, so the localiser states exactly
the spread the simulator draws from; it never sees the draws. Biases come from their
own seed stream ([seed, 14]: drawn once per run, like the hardware), the reading noise
from [seed, 15, frame index], so adding a sensor changes nothing else in a run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from camchain.aiding import (
    SENSOR_MODEL,
    AidingKind,
    AidingReadings,
    SensorModel,
    parse_aiding,
)
from camchain.frames import ChainTruth
from camchain.graph.aiding import WORLD_UP, yaw_of


@dataclass(frozen=True)
class SensorBiases:
    """Per-node biases, drawn once.

    accel_rad : (N, 3) small rotation vector per node (the accelerometer's offset and
        misalignment as a turn of the measured direction, node frame)
    depth_m : (N,) offset of each pressure sensor's depth, m
    depth_scale : relative error of the assumed ρ·g (one per run: one body of water)
    heading_rad : the robot heading's drift since alignment
    """

    accel_rad: np.ndarray
    depth_m: np.ndarray
    depth_scale: float
    heading_rad: float


def draw_biases(node_count: int, rng: np.random.Generator, model: SensorModel = SENSOR_MODEL) -> SensorBiases:
    """One draw of every sensor's bias (always the same number of draws, in the same
    order, whichever sensors are used)."""
    accel = rng.normal(0.0, model.accel_bias_rad, size=(node_count, 3))
    depth = rng.normal(0.0, model.depth_bias_m, size=node_count)
    scale = float(rng.normal(0.0, model.depth_scale))
    heading = float(rng.normal(0.0, model.heading_bias_rad))
    return SensorBiases(accel, depth, scale, heading)


def _turned(direction: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """``direction`` turned by the component of ``rotvec`` perpendicular to it (the
    part that moves it): small-angle, renormalised."""
    perpendicular = rotvec - (rotvec @ direction) * direction
    moved = direction + np.cross(perpendicular, direction)
    return moved / np.linalg.norm(moved)


def simulate_readings(
    truth: ChainTruth,
    kinds: Sequence[AidingKind | str],
    biases: SensorBiases,
    rng: np.random.Generator,
    model: SensorModel = SENSOR_MODEL,
) -> AidingReadings:
    """The readings of the sensors in ``kinds`` for one frame of the true chain.

    Every node but the surveyed base has an accelerometer and a pressure sensor; the
    last node (the robot) also has the heading. Noise draws are made for every sensor,
    used or not, so the readings of one kind do not depend on which others are on.
    """
    chosen = set(parse_aiding(list(kinds)))
    poses = truth.world_from_node
    count = len(poses)
    accel_noise = rng.normal(0.0, model.accel_noise_rad, size=(count, 3))
    depth_noise = rng.normal(0.0, model.depth_noise_m, size=count)
    heading_noise = float(rng.normal(0.0, model.heading_noise_rad))
    up_in_node: dict[int, np.ndarray] = {}
    depth: dict[int, float] = {}
    z_base = poses[0][2, 3]
    for k in range(1, count):
        if AidingKind.ACCEL in chosen:
            true_up = poses[k][:3, :3].T @ WORLD_UP
            up_in_node[k] = _turned(true_up, biases.accel_rad[k] + accel_noise[k])
        if AidingKind.DEPTH in chosen:
            below = z_base - poses[k][2, 3]
            depth[k] = float(below * (1.0 + biases.depth_scale) + biases.depth_m[k] + depth_noise[k])
    heading = None
    if AidingKind.HEADING in chosen:
        heading = yaw_of(poses[-1][:3, :3]) + biases.heading_rad + heading_noise
    return AidingReadings(up_in_node=up_in_node, depth_below_base_m=depth, robot_heading_rad=heading)
