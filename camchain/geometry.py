"""Rigid-body helpers on plain arrays: 4x4 homogeneous poses, quaternions (w, x, y, z).

Names follow ``a_from_b``: ``world_from_node @ point_in_node = point_in_world``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from camchain.errors import ConfigError


def check_pose(pose: np.ndarray, name: str = "pose") -> np.ndarray:
    """Return ``pose`` as a float (4, 4) array or raise `ConfigError`."""
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4):
        raise ConfigError(f"{name} must be a 4x4 homogeneous matrix, got shape {pose.shape}")
    return pose


def check_points(points: np.ndarray, name: str = "points", dim: int = 3) -> np.ndarray:
    """Return ``points`` as a float (N, dim) array or raise `ConfigError`."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != dim:
        raise ConfigError(f"{name} must have shape (N, {dim}), got {points.shape}")
    return points


def make_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation and (3,) translation -> (4, 4) homogeneous pose."""
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = np.asarray(translation, dtype=float).reshape(3)
    return pose


def invert_pose(pose: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) pose, using R^T rather than a general inverse."""
    rotation_t = pose[:3, :3].T
    return make_pose(rotation_t, -rotation_t @ pose[:3, 3])


def transform_points(a_from_b: np.ndarray, points_in_b: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) pose to (N, 3) points."""
    return points_in_b @ a_from_b[:3, :3].T + a_from_b[:3, 3]


def quat_wxyz_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> unit quaternion (w, x, y, z) with w >= 0."""
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    quat_wxyz = np.array([w, x, y, z])
    return quat_wxyz if w >= 0 else -quat_wxyz


def matrix_from_quat_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) -> (3, 3) rotation."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float)
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def rotation_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle (3,) in radians -> (3, 3) rotation (the SO(3) exponential)."""
    return Rotation.from_rotvec(np.asarray(rotvec, dtype=float).reshape(3)).as_matrix()


def rotvec_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> axis-angle (3,) in radians (the SO(3) logarithm)."""
    return Rotation.from_matrix(rotation).as_rotvec()


def rotation_angle_rad(rotation: np.ndarray) -> float:
    """Angle of a (3, 3) rotation in radians, in [0, pi]."""
    cos_angle = (np.trace(rotation) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos_angle, -1.0, 1.0)))
