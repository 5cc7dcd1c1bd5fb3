"""The distortion warp: a camera's distorted image from an ideal pinhole render
(`render.scene.ChainScene` renders the pinhole view, this maps it to the lens)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from camchain.camera import CameraModel
from camchain.errors import ConfigError


# --- distortion --------------------------------------------------------------------------
@dataclass(frozen=True)
class DistortionWarp:
    """Maps from an ideal pinhole render to a camera's distorted image.

    Attributes
    ----------
    pinhole : CameraModel
        The undistorted camera to render (same fx, fy; size and principal point chosen
        so its field of view covers every distorted pixel).
    map_u, map_v : (H, W) float32
        For each distorted pixel, the pinhole pixel it sees (for cv2.remap).
    ray_norm : (H, W) float32
        ‖(x, y, 1)‖ of each distorted pixel's ray: range = depth · ray_norm.
    """

    pinhole: CameraModel
    map_u: np.ndarray
    map_v: np.ndarray
    ray_norm: np.ndarray

    @classmethod
    def for_camera(
        cls, camera: CameraModel, margin_px: int = 3, pinhole: CameraModel | None = None
    ) -> DistortionWarp:
        """The warp to ``camera``'s image from a pinhole render: ``pinhole`` if given (a
        shared render for cameras that differ a little, `ChainScene`'s per-node
        intrinsics; what it does not cover stays black), else one sized to cover it
        with ``margin_px`` to spare."""
        width, height = camera.size
        rays = _rays(camera)
        if not np.all(np.isfinite(rays)):
            raise ConfigError(f"camera {camera.name!r}: distortion cannot be inverted over the image")
        x = rays[..., 0] * camera.fx  # pinhole pixel offsets from the principal point
        y = rays[..., 1] * camera.fy
        if pinhole is None:
            cx = math.ceil(-float(x.min())) + margin_px
            cy = math.ceil(-float(y.min())) + margin_px
            pinhole = CameraModel(
                int(cx + math.ceil(float(x.max())) + margin_px + 1), int(cy + math.ceil(float(y.max())) + margin_px + 1),
                camera.fx, camera.fy, float(cx), float(cy), np.zeros(5), f"{camera.name} (pinhole render)",
            )
        map_u = (rays[..., 0] * pinhole.fx + pinhole.cx).astype(np.float32)
        map_v = (rays[..., 1] * pinhole.fy + pinhole.cy).astype(np.float32)
        ray_norm = np.sqrt(rays[..., 0] ** 2 + rays[..., 1] ** 2 + 1.0).astype(np.float32)
        return cls(pinhole, map_u, map_v, ray_norm)

    def warp(self, colour: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinhole (colour bilinear, depth nearest) -> distorted image."""
        colour_d = cv2.remap(
            colour, self.map_u, self.map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
        )
        depth_d = cv2.remap(
            depth, self.map_u, self.map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT
        )
        return colour_d, depth_d


#: The distortion is smooth: rays are found exactly (iterative undistortion) on a grid of
#: this pitch and interpolated between (bicubic; < 1e-4 px from exact at 640×480 and
#: 1640×1232, `tests/render/test_scene.py`), 60× fewer undistortions than per pixel.
RAY_GRID_PX = 4


def _rays(camera: CameraModel) -> np.ndarray:
    """(H, W, 2) the undistorted ray (x, y) of every pixel (z = 1)."""
    from scipy.ndimage import map_coordinates

    width, height = camera.size
    pad = 8 * RAY_GRID_PX  # the spline's edge effects (they decay ×0.27 a node) fall outside the image
    gu = np.arange(-pad, width - 1 + pad + 1, RAY_GRID_PX, dtype=float)
    gv = np.arange(-pad, height - 1 + pad + 1, RAY_GRID_PX, dtype=float)
    grid_u, grid_v = np.meshgrid(gu, gv)
    grid = camera.unproject(np.column_stack([grid_u.ravel(), grid_v.ravel()]))[:, :2].reshape(len(gv), len(gu), 2)
    if not np.all(np.isfinite(grid)):
        return np.full((height, width, 2), np.nan)
    fv, fu = np.meshgrid((np.arange(height) + pad) / RAY_GRID_PX, (np.arange(width) + pad) / RAY_GRID_PX, indexing="ij")
    coords = np.stack([fv, fu])
    return np.stack([map_coordinates(grid[..., k], coords, order=3, mode="nearest") for k in range(2)], axis=-1)
