"""Synthetic board images with exact geometry: a per-pixel ray caster (no OpenGL).

For every sub-pixel the camera's ray is intersected with the board plane and takes the
colour of the printed board there; the hit distance is the per-pixel range the water
model needs. Distortion is therefore exact (the image *is* the model's, or Snell's,
ray map), corners are anti-aliased by super-sampling, and the water and sensor steps
are render/'s (`render.water.apply_water`, `add_leds`, `apply_sensor`), not a copy.

Two optics for the in-water camera:
- ``model``: rays from the `CameraModel` itself (its pinhole + distortion polynomial);
- ``snell``: the physical flat port — an ideal in-air pinhole (focal ``f_air``) behind a
  thin flat port at the entrance pupil, every ray refracted by Snell's law,
  sin θ_water = sin θ_air / n (Treibitz, Schechner & Singh, PAMI 2012, single-viewpoint
  case). The in-water `CameraModel` (`camchain.camera.rpi_v2_camera`) is a polynomial fit
  of this map, so calibrating ``snell`` images also tests the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.boards import BoardSpec, board_image
from camchain.camera import CameraModel
from camchain.errors import ConfigError
from camchain.geometry import invert_pose

TEXTURE_PX_PER_SQUARE = 96  # board texture resolution; sub-pixels sample it nearest


@dataclass(frozen=True)
class RayGrid:
    """Rays (x, y, 1) in the optical frame for every sub-pixel of a camera.

    Parameters
    ----------
    camera : the camera whose image this is (size, fx for the LED model)
    rays : (H·s, W·s, 3) float — sub-pixel rays, z = 1
    supersample : s, sub-pixels per pixel side
    optics : "model" or "snell"
    """

    camera: CameraModel
    rays: np.ndarray
    supersample: int
    optics: str

    def true_rays(self, pixels_uv: np.ndarray, refractive_index: float | None = None) -> np.ndarray:
        """(N, 3) true rays of (N, 2) pixel positions, with this grid's optics."""
        if self.optics == "model":
            return self.camera.unproject(pixels_uv)
        return snell_rays(self.camera, pixels_uv, refractive_index or _n())


def _n() -> float:
    from camchain.constants import WATER_REFRACTIVE_INDEX

    return WATER_REFRACTIVE_INDEX


def snell_rays(camera_in_water: CameraModel, pixels_uv: np.ndarray, refractive_index: float) -> np.ndarray:
    """(N, 2) pixels -> (N, 3) water rays (x, y, 1) through an ideal flat port.

    The in-air pinhole has focal ``camera.fx / n`` (the water focal length is n·f_air)
    and the same principal point; tan θ_air = r_air, sin θ_water = sin θ_air / n.
    """
    n = refractive_index
    xa = (pixels_uv[:, 0] - camera_in_water.cx) / (camera_in_water.fx / n)
    ya = (pixels_uv[:, 1] - camera_in_water.cy) / (camera_in_water.fy / n)
    tan_air = np.hypot(xa, ya)
    sin_water = np.sin(np.arctan(tan_air)) / n
    tan_water = np.tan(np.arcsin(sin_water))
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(tan_air > 1e-12, tan_water / tan_air, 1.0 / n)
    return np.column_stack([xa * scale, ya * scale, np.ones(len(xa))])


def ray_grid(camera: CameraModel, supersample: int = 3, optics: str = "model") -> RayGrid:
    """Sub-pixel rays of ``camera`` (computed once, reused for every view)."""
    if optics not in ("model", "snell"):
        raise ConfigError(f"optics must be model or snell, got {optics!r}")
    if supersample < 1:
        raise ConfigError(f"supersample must be >= 1, got {supersample}")
    s = supersample
    offsets = (np.arange(s) + 0.5) / s - 0.5
    us = (np.arange(camera.width)[:, None] + offsets[None, :]).ravel()
    vs = (np.arange(camera.height)[:, None] + offsets[None, :]).ravel()
    u, v = np.meshgrid(us, vs)
    pixels = np.column_stack([u.ravel(), v.ravel()])
    if optics == "snell":
        rays = snell_rays(camera, pixels, _n())
    elif not np.any(camera.dist):  # an ideal pinhole: no iterative undistortion needed
        rays = np.column_stack([(pixels[:, 0] - camera.cx) / camera.fx, (pixels[:, 1] - camera.cy) / camera.fy,
                                np.ones(len(pixels))])
    else:
        rays = camera.unproject(pixels)
    return RayGrid(camera, rays.reshape(len(vs), len(us), 3), s, optics)


@dataclass(frozen=True)
class BoardTexture:
    """The printed board as an image in the board frame (white paper margin included)."""

    image: np.ndarray  # (Ht, Wt) float albedo in [0, 1]
    origin_m: np.ndarray  # (2,) board-frame (x, y) of the texture's top-left corner
    pixels_per_m: float

    @classmethod
    def of(cls, board: BoardSpec, margin_m: float | None = None,
           albedo_black: float = 0.04, albedo_white: float = 0.85) -> BoardTexture:
        margin = board.square_m * 0.5 if margin_m is None else margin_m
        ppm = TEXTURE_PX_PER_SQUARE / board.square_m
        grey = board_image(board, ppm, margin).astype(float) / 255.0
        albedo = albedo_black + (albedo_white - albedo_black) * grey
        return cls(albedo, board.squares_origin_m - margin, ppm)

    def sample(self, xy_in_board: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(..., 2) board-plane points -> albedo (...) and an inside-the-paper mask (...)."""
        col = np.floor((xy_in_board[..., 0] - self.origin_m[0]) * self.pixels_per_m).astype(np.int64)
        row = np.floor((xy_in_board[..., 1] - self.origin_m[1]) * self.pixels_per_m).astype(np.int64)
        inside = (col >= 0) & (row >= 0) & (col < self.image.shape[1]) & (row < self.image.shape[0])
        albedo = np.where(inside, self.image[np.clip(row, 0, self.image.shape[0] - 1),
                                             np.clip(col, 0, self.image.shape[1] - 1)], 0.0)
        return albedo, inside


def cast_board(
    grid: RayGrid, texture: BoardTexture, cam_from_board: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intersect every sub-pixel ray with the board plane.

    Returns
    -------
    albedo : (H·s, W·s) float, 0 where the ray misses the paper
    cos_incidence : (H·s, W·s) float, |cos| of the angle between ray and board normal
    range_m : (H·s, W·s) float, distance from the camera centre to the hit, 0 for a miss
    """
    board_from_cam = invert_pose(cam_from_board)
    rotation, origin = board_from_cam[:3, :3], board_from_cam[:3, 3]
    directions = grid.rays @ rotation.T  # board frame, unnormalised (z_cam = 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -origin[2] / directions[..., 2]
    t = np.where(np.isfinite(t) & (t > 0), t, 0.0)
    xy = origin[:2] + t[..., None] * directions[..., :2]
    albedo, inside = texture.sample(xy)
    norm = np.linalg.norm(directions, axis=-1)
    hit = inside & (t > 0)
    range_m = np.where(hit, t * norm, 0.0)
    cos_incidence = np.where(hit, np.abs(directions[..., 2]) / norm, 0.0)
    return np.where(hit, albedo, 0.0), cos_incidence, range_m


def downsample(image: np.ndarray, s: int) -> np.ndarray:
    """Average s×s blocks: (H·s, W·s[, C]) -> (H, W[, C])."""
    if s == 1:
        return image
    h, w = image.shape[0] // s, image.shape[1] // s
    return image.reshape(h, s, w, s, *image.shape[2:]).mean(axis=(1, 3))


def render_board_radiance(
    grid: RayGrid,
    texture: BoardTexture,
    cam_from_board: np.ndarray,
    water,  # render.water.WaterModel  # type: ignore[no-untyped-def]
    *,
    exposure: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Radiance at the camera (full-scale units, (H, W, 3) float32) and range (H, W).

    The board is Lambertian, lit by a lamp at the camera (radiance ∝ albedo · cos of
    incidence · ``exposure``); `render.water.apply_water` adds the water per sub-pixel
    (ranges differ inside a pixel at an edge), then the sub-pixels are averaged and the
    lens PSF (`render.water.OPTICS_PSF_SIGMA_PX`) blurs the image.
    """
    from render.water import OPTICS_PSF_SIGMA_PX, apply_water

    albedo, cos_incidence, range_m = cast_board(grid, texture, cam_from_board)
    surface = (albedo * cos_incidence * exposure).astype(np.float32)
    colour = np.repeat(surface[..., None], 3, axis=2)
    seen = apply_water(colour, range_m, water)
    radiance = downsample(seen, grid.supersample).astype(np.float32)
    radiance = cv2.GaussianBlur(radiance, (0, 0), OPTICS_PSF_SIGMA_PX)
    hit_fraction = downsample((range_m > 0).astype(np.float32), grid.supersample)
    mean_range = downsample(range_m, grid.supersample) / np.maximum(hit_fraction, 1e-6)
    return radiance, np.where(hit_fraction > 0.5, mean_range, 0.0)


def random_board_poses(
    camera: CameraModel,
    board: BoardSpec,
    count: int,
    rng: np.random.Generator,
    *,
    range_m: tuple[float, float] = (0.35, 0.9),
    max_tilt_rad: float = 0.7,
    margin_px: float = 12.0,
) -> list[np.ndarray]:
    """``count`` poses cam_from_board that show the whole board, spread over the image.

    The board centre is put on the ray of a random pixel (uniform over the image, so
    the corners get coverage too), at a random range, tilted by up to ``max_tilt_rad``
    about a random in-plane axis; a pose is kept only if every corner lands inside the
    image by ``margin_px``.
    """
    from camchain.geometry import make_pose, rotation_from_rotvec

    points = board.object_points()
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    poses: list[np.ndarray] = []
    for _ in range(200 * count):
        if len(poses) == count:
            break
        pixel = rng.uniform([0, 0], [camera.width - 1, camera.height - 1])[None]
        ray = camera.unproject(pixel)[0]
        ray = ray / np.linalg.norm(ray)
        position = ray * rng.uniform(*range_m)
        axis_angle = rng.uniform(0, 2 * np.pi)
        tilt = rng.uniform(0, max_tilt_rad) * np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0])
        spin = rng.uniform(-0.4, 0.4)
        rotation = rotation_from_rotvec(tilt) @ rotation_from_rotvec([0.0, 0.0, spin])
        cam_from_board = make_pose(rotation, position - rotation @ centre)
        in_cam = points @ rotation.T + cam_from_board[:3, 3]
        if np.any(in_cam[:, 2] <= 0.05):
            continue
        uv = camera.project(in_cam)
        if np.all(camera.in_image(uv, margin_px)):
            poses.append(cam_from_board)
    if len(poses) < count:
        raise ConfigError(f"could only place {len(poses)} of {count} board views in the image; try other ranges")
    return poses
