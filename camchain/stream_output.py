"""What the streaming smoother (`camchain.streaming.Localiser`) writes without a truth:
result.json's ``stream`` record and the smoothed robot trajectory (TUM)."""

from __future__ import annotations

import gtsam
import numpy as np

from camchain.geometry import invert_pose, rotation_angle_rad
from camchain.streaming import Localiser


def stream_record(stream: Localiser) -> dict:
    """result["stream"] without a truth (``camchain localise`` of a sequence): per epoch
    the smoothed robot position and its σ, and the self-calibrated mounts with their
    σ and their turn from the calibration, degrees."""
    robot = stream.chain.node_count - 1
    epochs = []
    for k in range(stream.epochs):
        est = stream.estimate(k)
        pose = est.world_from_node.get(robot)
        epochs.append({"epoch": k, "time_s": est.time_s, "robot_t_m": None if pose is None else pose[:3, 3].tolist(),
                       "robot_sigma_m": _sigma(est, robot) if pose is not None else None,
                       "nodes_placed": len(est.world_from_node)})
    mounts = []
    for cam, (mount, cov) in sorted(stream.calibration().items()):
        turn = invert_pose(stream.chain.nodes[cam].node_from_cam)[:3, :3] @ mount[:3, :3]
        mounts.append({"camera": cam, "node_from_cam": mount.tolist(),
                       "turn_from_calibration_deg": float(np.degrees(rotation_angle_rad(turn))),
                       "sigma_deg": float(np.degrees(np.sqrt(np.trace(cov[:3, :3]))))})
    return {"window_epochs": stream.window, "epochs": epochs, "mounts": mounts}


def _sigma(est, node: int) -> float | None:  # type: ignore[no-untyped-def]
    """√trace of the node's position covariance; None where it is unknown (the epochs
    before a smoother restart: JSON has no NaN)."""
    sigma = float(np.sqrt(np.trace(est.position_cov_world(node))))
    return sigma if np.isfinite(sigma) else None


def robot_tum(stream: Localiser) -> str:
    """The smoothed robot trajectory, TUM format (timestamp x y z qx qy qz qw)."""
    robot = stream.chain.node_count - 1
    lines = ["# timestamp x y z qx qy qz qw (camchain: smoothed robot pose)"]
    for k in range(stream.epochs):
        est = stream.estimate(k)
        if robot in est.world_from_node:
            pose = est.world_from_node[robot]
            q = gtsam.Rot3(pose[:3, :3]).toQuaternion()
            t = pose[:3, 3]
            lines.append(f"{est.time_s:.6f} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} {q.x():.9f} {q.y():.9f} {q.z():.9f} {q.w():.9f}")
    return "\n".join(lines) + "\n"
