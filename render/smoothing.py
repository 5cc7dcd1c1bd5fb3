"""The streaming localiser (`camchain.Localiser`) in the closed loop of a sequence
(``camchain run --scenario dynamic --frames N``), and its score: per frame the
snapshot (the frame-by-frame result), the filtered estimate (the smoother's at the
time that frame set arrived) and the smoothed one (after the whole sequence, or when
the epoch left the smoother's window), each with its error, σ and NEES; and the
self-calibrated mounts against the simulator's true ones. Truth scores only.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from camchain.evaluate import position_nees, robot_verdict
from camchain.frames import ChainTruth, Frame
from camchain.geometry import invert_pose, rotation_angle_rad
from camchain.pipeline import Localisation
from camchain.spec import ChainSpec
from camchain.stream_data import StreamEstimate
from camchain.streaming import Localiser


NAMES = ("snapshot", "filtered", "smoothed")


def stream_update(stream: Localiser, frames: list[Frame], time_s: float, extra_factors=None, *,  # type: ignore[no-untyped-def]
                  stamp: bool = False) -> tuple[Localisation, StreamEstimate]:
    """One frame set into ``stream`` at ``time_s`` (``stamp``: the run has no clock, so
    each frame's capture time is set to it); returns the epoch's snapshot and its
    filtered estimate."""
    for frame in frames:
        stream.add_frame(_stamped(frame, time_s) if stamp else frame)
    est = stream.update(time_s, extra_factors=extra_factors)
    assert est.snapshot is not None
    return est.snapshot, est


def _stamped(frame: Frame, time_s: float) -> Frame:
    return replace(frame, timestamp_s=float(time_s))


def _robot(est: StreamEstimate | None, truth: ChainTruth, robot: int) -> dict[str, Any]:
    if est is None or robot not in est.world_from_node:
        return {"error_m": None, "sigma_m": None, "nees": None, "verdict": "lost"}
    err = est.world_from_node[robot][:3, 3] - truth.world_from_node[robot][:3, 3]
    cov = est.position_cov_world(robot)
    if not np.all(np.isfinite(cov)):  # an epoch before a smoother restart: its σ is unknown
        return {"error_m": float(np.linalg.norm(err)), "sigma_m": None, "nees": None, "verdict": "σ unknown"}
    nees = position_nees(err, cov)
    return {"error_m": float(np.linalg.norm(err)), "sigma_m": float(np.sqrt(np.trace(cov))), "nees": nees,
            "verdict": robot_verdict(float(np.linalg.norm(err)), nees)}


def _node_nees(est: StreamEstimate, truth: ChainTruth) -> list[float]:
    return [position_nees(pose[:3, 3] - truth.world_from_node[n][:3, 3], est.position_cov_world(n))
            for n, pose in est.world_from_node.items() if n > 0]


def smoothing_record(
    stream: Localiser, filtered: list[StreamEstimate], truths: list[ChainTruth], world: ChainSpec, believed: ChainSpec,
) -> dict[str, Any]:
    """result["stream"]: per epoch the filtered and smoothed robot score, their RMS
    against the snapshots', mean NEES over all nodes, and the mounts' rotation error
    (true vs believed, and true vs self-calibrated) in degrees."""
    robot = world.node_count - 1
    per_epoch, smoothed_nees = [], []
    for k, (filt, truth) in enumerate(zip(filtered, truths)):
        smooth = stream.estimate(k)
        snap = filt.snapshot
        snap_est = None
        if snap is not None and robot in snap.estimate.world_from_node:
            snap_est = StreamEstimate(k, filt.time_s, {robot: snap.estimate.world_from_node[robot]},
                                      {robot: snap.estimate.covariance[robot]})
        per_epoch.append({"epoch": k, "time_s": filt.time_s, "snapshot": _robot(snap_est, truth, robot),
                          "filtered": _robot(filt, truth, robot), "smoothed": _robot(smooth, truth, robot),
                          "timings_s": filt.timings_s})
        smoothed_nees += _node_nees(smooth, truth)
    return {
        "window_epochs": stream.window,
        "motion_model": {"speed_m_s": stream.motion.speed_m_s, "turn_rad_s": stream.motion.turn_rad_s},
        "epochs": per_epoch,
        "robot_rms_m": {name: _rms([e[name]["error_m"] for e in per_epoch]) for name in NAMES},
        # over the epochs where every one of them has the robot (the others can differ in
        # which epochs they lose, and lost epochs are the hard ones)
        "robot_rms_common_m": {name: _rms([e[name]["error_m"] for e in per_epoch if all(
            e[other]["error_m"] is not None for other in NAMES)]) for name in NAMES},
        "robot_lost": {name: sum(e[name]["error_m"] is None for e in per_epoch) for name in NAMES},
        "robot_mean_nees": {name: _mean([e[name]["nees"] for e in per_epoch]) for name in NAMES},
        "nodes_mean_nees_smoothed": _mean(smoothed_nees),
        "mounts": mount_errors(stream, world, believed),
    }


def mount_errors(stream: Localiser, world: ChainSpec, believed: ChainSpec) -> dict[str, Any]:
    """Rotation error of each self-calibrated camera mount, degrees: the calibration's
    (believed vs true) and the estimate's (self-calibrated vs true), with the estimate's σ."""
    rows = []
    for cam, (mount, cov) in sorted(stream.calibration().items()):
        true = world.nodes[cam].node_from_cam
        before = float(np.degrees(rotation_angle_rad(invert_pose(believed.nodes[cam].node_from_cam)[:3, :3] @ true[:3, :3])))
        after = float(np.degrees(rotation_angle_rad(invert_pose(mount)[:3, :3] @ true[:3, :3])))
        rows.append({"camera": cam, "calibrated_error_deg": before, "self_calibrated_error_deg": after,
                     "sigma_deg": float(np.degrees(np.sqrt(np.trace(cov[:3, :3]))))})
    return {
        "per_camera": rows,
        "rms_calibrated_deg": _rms([r["calibrated_error_deg"] for r in rows]),
        "rms_self_calibrated_deg": _rms([r["self_calibrated_error_deg"] for r in rows]),
    }


def _rms(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.sqrt(np.mean(np.square(v)))) if v else None


def _mean(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.mean(v)) if v else None
