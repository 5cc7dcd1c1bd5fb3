"""How far apart two camera models project, and split-half cross-validation.

The RMS reprojection error measures how well a model fits *its own* corners; it says
little about how well the model predicts rays elsewhere in the image (few views,
correlated distortion terms). Calibrating two disjoint halves of the views and
comparing where the two models send the same ray is a truer figure: for every pixel
p on a grid, take the ray of model A through p and project it with model B; the
distance |B(A⁻¹(p)) − p| is the disagreement in pixels (the "mapping error" of
Hagemann et al., "Inferring bias and uncertainty in camera calibration", IJCV 2022,
without their homography compensation).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from calib.boards import BoardDetection, BoardSpec
from calib.intrinsics import IntrinsicsResult, calibrate_detections
from camchain.camera import CameraModel
from camchain.errors import CalibrationError


@dataclass(frozen=True)
class Disagreement:
    """Per-pixel distance between two models over a grid.

    Parameters
    ----------
    pixels_uv : (N, 2) grid pixels in model A's image
    distance_px : (N,) |B(A⁻¹(p)) − p| in pixels
    """

    pixels_uv: np.ndarray
    distance_px: np.ndarray

    @property
    def mean_px(self) -> float:
        return float(np.mean(self.distance_px))

    @property
    def max_px(self) -> float:
        return float(np.max(self.distance_px))

    def inside(self, outline_uv: np.ndarray) -> np.ndarray:
        """(N,) distances at grid pixels inside the polygon ``outline_uv`` (M, 2)."""
        polygon = outline_uv.astype(np.float32).reshape(-1, 1, 2)
        keep = [cv2.pointPolygonTest(polygon, (float(u), float(v)), False) >= 0 for u, v in self.pixels_uv]
        return self.distance_px[np.asarray(keep, dtype=bool)]


def pixel_grid(width: int, height: int, step_px: float = 16.0) -> np.ndarray:
    """(N, 2) pixel centres on a regular grid covering the image edge to edge."""
    us = np.linspace(0.0, width - 1.0, max(2, int(round((width - 1) / step_px)) + 1))
    vs = np.linspace(0.0, height - 1.0, max(2, int(round((height - 1) / step_px)) + 1))
    u, v = np.meshgrid(us, vs)
    return np.column_stack([u.ravel(), v.ravel()])


def model_disagreement(
    model_a: CameraModel, model_b: CameraModel, step_px: float = 16.0, *, compensate_rotation: bool = False
) -> Disagreement:
    """Distance between where A and B image the same ray, over A's whole image.

    With ``compensate_rotation`` the rays are first turned by the small rotation that
    best aligns the two models (least squares over the grid): a common rotation of
    every ray (e.g. a shifted principal point) is absorbed by any extrinsic
    calibration made with the same model, so this is the part no pose can hide
    (Hagemann et al. 2022 compensate a homography likewise).
    """
    if model_a.size != model_b.size:
        raise CalibrationError(f"models have different image sizes {model_a.size} and {model_b.size}")
    grid = pixel_grid(model_a.width, model_a.height, step_px)
    rays = model_a.unproject(grid)
    if compensate_rotation:
        from scipy.optimize import least_squares
        from scipy.spatial.transform import Rotation

        def residual(rotvec: np.ndarray) -> np.ndarray:
            turned = rays @ Rotation.from_rotvec(rotvec).as_matrix().T
            return (model_b.project(turned) - grid).ravel()

        rotvec = least_squares(residual, np.zeros(3), x_scale=1e-3).x
        rays = rays @ Rotation.from_rotvec(rotvec).as_matrix().T
    distance = np.linalg.norm(model_b.project(rays) - grid, axis=1)
    return Disagreement(grid, distance)


@dataclass(frozen=True)
class CrossValidation:
    """Two half-calibrations and how far apart they project."""

    half_a: IntrinsicsResult
    half_b: IntrinsicsResult
    disagreement: Disagreement
    split: str
    covered_px: np.ndarray  # distances inside the convex hull of all corners
    rotation_compensated: Disagreement | None = None

    def summary(self) -> dict:
        covered = self.covered_px if len(self.covered_px) else np.array([np.nan])
        return {
            "split": self.split,
            "views": [len(self.half_a.views), len(self.half_b.views)],
            "rms_px": [self.half_a.rms_px, self.half_b.rms_px],
            "fx": [self.half_a.camera.fx, self.half_b.camera.fx],
            "fy": [self.half_a.camera.fy, self.half_b.camera.fy],
            "disagreement_mean_px": self.disagreement.mean_px,
            "disagreement_max_px": self.disagreement.max_px,
            "covered_mean_px": float(np.mean(covered)),
            "covered_max_px": float(np.max(covered)),
            **({} if self.rotation_compensated is None else {
                "rotation_compensated_mean_px": self.rotation_compensated.mean_px,
                "rotation_compensated_max_px": self.rotation_compensated.max_px,
            }),
        }


def split_halves(count: int, split: str = "alternate") -> tuple[np.ndarray, np.ndarray]:
    """Indices of two halves: ``alternate`` (even / odd views, so both halves span the
    whole capture session) or ``first-second`` (first half / second half)."""
    index = np.arange(count)
    if split == "alternate":
        return index[0::2], index[1::2]
    if split == "first-second":
        return index[: (count + 1) // 2], index[(count + 1) // 2 :]
    raise CalibrationError(f"split must be alternate or first-second, got {split!r}")


def cross_validate(
    detections: Sequence[tuple[str, BoardDetection]],
    image_size: tuple[int, int],
    board: BoardSpec,
    *,
    dist_model: str = "k1k2p1p2k3",
    split: str = "alternate",
    step_px: float = 16.0,
) -> CrossValidation:
    """Calibrate two disjoint halves of the views and compare the two models."""
    if len(detections) < 6:
        raise CalibrationError(f"cross-validation needs at least 6 views (3 per half), got {len(detections)}")
    first, second = split_halves(len(detections), split)
    half_a = calibrate_detections([detections[k] for k in first], image_size, board, dist_model=dist_model)
    half_b = calibrate_detections([detections[k] for k in second], image_size, board, dist_model=dist_model)
    disagreement = model_disagreement(half_a.camera, half_b.camera, step_px)
    corners = np.concatenate([d.pixels_uv for _, d in detections]).astype(np.float32)
    covered = disagreement.inside(cv2.convexHull(corners).reshape(-1, 2))
    compensated = model_disagreement(half_a.camera, half_b.camera, step_px, compensate_rotation=True)
    return CrossValidation(half_a, half_b, disagreement, split, covered, compensated)
