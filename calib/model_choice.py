"""Choose the distortion model by how well it predicts views it was not fitted to, and
check that the views cover the image's corners.

A model with more terms always fits its own corners better; whether the terms are real
shows only on corners it has not seen. For each candidate model (`DIST_MODELS`), k-fold
cross-validation over the views: calibrate on the other folds, then for each held-out
view find the board's pose with that model's intrinsics fixed (PnP) and measure the RMS
reprojection error of its corners. The model with the least held-out RMS wins, except
that a simpler one within `SIMPLER_WITHIN` of it is preferred (the one-standard-error
rule: Hastie, Tibshirani & Friedman, *The Elements of Statistical Learning*, 2009,
§7.10): a term that does not buy a clear improvement on unseen views is noise fitted.

Coverage: distortion is largest at the image's corners, and a model fitted only near
the centre extrapolates there (on underwater pool images the default model's k3 came
out 1.9 ± 1.7 and its half-calibrations disagreed by 11–14 px). The image is split into
a 3×3 grid of cells; a corner cell with no board corner in it is reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from calib.boards import BoardDetection, BoardSpec
from calib.intrinsics import DIST_MODELS, IntrinsicsResult, calibrate_detections
from camchain.errors import CalibrationError

#: Candidates from the simplest; "auto" picks among them.
MODEL_ORDER = ("none", "k1k2", "k1k2p1p2", "k1k2p1p2k3")
#: A simpler model whose held-out RMS is within this share of the best one's is chosen.
SIMPLER_WITHIN = 0.05
MIN_VIEWS = 6  # k-fold needs views to hold out and views to fit
FOLDS = 5
COVERAGE_CELLS = 3


@dataclass(frozen=True)
class ModelScore:
    """A candidate model's fit (RMS on its own corners) and held-out RMS (px)."""

    dist_model: str
    fit_rms_px: float
    held_out_rms_px: float


@dataclass(frozen=True)
class ModelChoice:
    """The chosen model, every candidate's score, and why."""

    chosen: str
    scores: tuple[ModelScore, ...]
    reason: str

    def summary(self) -> dict:
        return {
            "chosen": self.chosen,
            "reason": self.reason,
            "held_out_rms_px": {s.dist_model: s.held_out_rms_px for s in self.scores},
            "fit_rms_px": {s.dist_model: s.fit_rms_px for s in self.scores},
            "folds": FOLDS,
        }


def held_out_rms_px(
    detections: Sequence[tuple[str, BoardDetection]], image_size: tuple[int, int], board: BoardSpec,
    dist_model: str, folds: int = FOLDS,
) -> float:
    """RMS reprojection error of every view's corners under a model calibrated without
    that view (k-fold over the views, interleaved), the board pose from PnP."""
    squared, count = 0.0, 0
    for fold in range(folds):
        held = [d for k, d in enumerate(detections) if k % folds == fold]
        fitted = [d for k, d in enumerate(detections) if k % folds != fold]
        if not held or len(fitted) < 2:
            continue
        camera = calibrate_detections(fitted, image_size, board, dist_model=dist_model).camera
        for _, det in held:
            ok, rvec, tvec = cv2.solvePnP(det.points_in_board.astype(np.float64), det.pixels_uv.astype(np.float64),
                                          camera.K, camera.dist, flags=cv2.SOLVEPNP_ITERATIVE)
            if not ok:
                raise CalibrationError("PnP failed on a held-out view")
            rotation = cv2.Rodrigues(rvec)[0]
            projected = camera.project(det.points_in_board @ rotation.T + tvec.ravel())
            squared += float(np.sum((projected - det.pixels_uv) ** 2))
            count += len(det)
    if count == 0:
        raise CalibrationError("no view could be held out")
    return float(np.sqrt(squared / count))


def choose_model(
    detections: Sequence[tuple[str, BoardDetection]], image_size: tuple[int, int], board: BoardSpec,
    candidates: Sequence[str] = MODEL_ORDER,
) -> ModelChoice:
    """Score every candidate by its held-out RMS and pick (see the module docstring)."""
    if len(detections) < MIN_VIEWS:
        raise CalibrationError(f"choosing the distortion model needs at least {MIN_VIEWS} views, got "
                               f"{len(detections)}: give --dist-model")
    unknown = [c for c in candidates if c not in DIST_MODELS]
    if unknown:
        raise CalibrationError(f"unknown distortion model(s) {unknown}; choose from {sorted(DIST_MODELS)}")
    scores = []
    for model in candidates:
        fit = calibrate_detections(detections, image_size, board, dist_model=model).rms_px
        scores.append(ModelScore(model, fit, held_out_rms_px(detections, image_size, board, model)))
    best = min(scores, key=lambda s: s.held_out_rms_px)
    chosen = next(s for s in scores if s.held_out_rms_px <= best.held_out_rms_px * (1.0 + SIMPLER_WITHIN))
    if chosen is best:
        reason = f"{chosen.dist_model} predicts held-out views best ({chosen.held_out_rms_px:.3f} px)"
    else:
        reason = (f"{chosen.dist_model} predicts held-out views within {100 * SIMPLER_WITHIN:g} % of the best, "
                  f"{best.dist_model} ({chosen.held_out_rms_px:.3f} vs {best.held_out_rms_px:.3f} px): "
                  "its extra terms do not pay on unseen views")
    return ModelChoice(chosen.dist_model, tuple(scores), reason)


def uncovered_corners(result: IntrinsicsResult, cells: int = COVERAGE_CELLS) -> list[str]:
    """The image's corner cells (of a cells × cells grid) no board corner falls in."""
    width, height = result.camera.size
    corners = np.concatenate([v.detection.pixels_uv for v in result.views])
    col = np.clip((corners[:, 0] * cells / width).astype(int), 0, cells - 1)
    row = np.clip((corners[:, 1] * cells / height).astype(int), 0, cells - 1)
    occupied = set(zip(row.tolist(), col.tolist()))
    names = {(0, 0): "top left", (0, cells - 1): "top right", (cells - 1, 0): "bottom left",
             (cells - 1, cells - 1): "bottom right"}
    return [name for cell, name in names.items() if cell not in occupied]
