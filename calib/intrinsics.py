"""Intrinsic calibration: pinhole + OpenCV distortion from views of a planar board.

Zhang's method ("A flexible new technique for camera calibration", PAMI 2000) as
implemented by `cv2.calibrateCameraExtended`, which also returns the parameters'
standard deviations (from the Gauss–Newton normal matrix scaled by the residual
variance) and the per-view RMS errors.

Flow: `detect_views` (images -> `BoardDetection` per image, with every dropped image
and why) -> `calibrate_detections` (-> `IntrinsicsResult`). `calibrate_intrinsics` runs
both, and optionally drops views whose RMS error is an outlier and calibrates again.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from calib.boards import MIN_CORNERS_PER_VIEW, BoardDetection, BoardSpec, detect_board, larger_board_side
from camchain.camera import CameraModel
from camchain.errors import CalibrationError, CamchainError
from camchain.io.files import read_bounded

log = logging.getLogger(__name__)

# Distortion models: name -> OpenCV flags (coefficients not in the name are held at 0).
DIST_MODELS = {
    "k1k2p1p2k3": 0,
    "k1k2p1p2": cv2.CALIB_FIX_K3,
    "k1k2": cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "none": cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
}
STD_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
CALIB_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
MAX_IMAGE_FILE_BYTES = 256 << 20
# Two views whose corners all lie within this of each other are the same view (px).
SAME_VIEW_PX = 0.5
# Plausibility of a fit: a focal length determined worse than this (1-σ, relative) is not a calibration.
MAX_FOCAL_STD_REL = 0.02
MAX_ASPECT = 2.0  # fx / fy (or fy / fx) beyond this is not a real sensor and lens
VIEW_RMS_OUTLIER = 3.0  # a view with an RMS over this many times the median (and > 0.5 px) is flagged


@dataclass(frozen=True)
class DroppedImage:
    """An input image the calibration did not use, and why."""

    name: str
    reason: str


@dataclass(frozen=True)
class ViewResult:
    """One used view: its RMS error (px), corners, board pose and residuals.

    Parameters
    ----------
    name : the image's name (its path, or ``image<k>``)
    rms_px : RMS reprojection error of this view's corners in pixels
    detection : the corners
    cam_from_board : (4, 4) board pose in the optical frame
    residuals_uv : (N, 2) projected − detected, pixels
    """

    name: str
    rms_px: float
    detection: BoardDetection
    cam_from_board: np.ndarray
    residuals_uv: np.ndarray


@dataclass(frozen=True)
class IntrinsicsResult:
    """A calibrated camera and the figures that say how good it is.

    ``std`` holds one standard deviation per parameter (``STD_NAMES``: pixels for
    fx, fy, cx, cy; unitless for distortion).
    """

    camera: CameraModel
    rms_px: float
    views: tuple[ViewResult, ...]
    dropped: tuple[DroppedImage, ...]
    std: dict[str, float]
    board: BoardSpec
    dist_model: str
    extra: dict = field(default_factory=dict)

    @property
    def corner_count(self) -> int:
        return sum(len(v.detection) for v in self.views)

    def summary(self) -> dict:
        """Plain-data summary (JSON-ready)."""
        cam = self.camera
        return {
            "board": str(self.board),
            "image_size": [cam.width, cam.height],
            "dist_model": self.dist_model,
            "rms_px": self.rms_px,
            "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
            "dist_k1k2p1p2k3": [float(d) for d in cam.dist[:5]],
            "std": self.std,
            "views_used": len(self.views),
            "corners_used": self.corner_count,
            "per_view_rms_px": {v.name: v.rms_px for v in self.views},
            "dropped": {d.name: d.reason for d in self.dropped},
            **self.extra,
        }


def _read_image(path: str) -> tuple[np.ndarray | None, str, bytes]:
    """(image or None, why not, SHA-256 of the file) — read as bytes, so that the same
    file given twice is recognised, and only from a regular file of bounded size."""
    try:
        data = read_bounded(path, "image", MAX_IMAGE_FILE_BYTES)
    except CamchainError as exc:
        return None, f"unreadable: {exc}", b""
    digest = hashlib.sha256(data).digest()
    try:
        image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    return image, "unreadable (not an image)", digest


def _array_digest(image: np.ndarray) -> bytes:
    return hashlib.sha256(repr((image.shape, image.dtype.str)).encode() + np.ascontiguousarray(image).tobytes()).digest()


def _refuse_duplicates(digests: Sequence[tuple[str, bytes]]) -> None:
    """`CalibrationError` when one image is given twice: it would count as two views of
    one pose and pull the fit (the same image three times gives fx 977 for 515)."""
    first: dict[bytes, str] = {}
    pairs = []
    for name, digest in digests:
        if digest in first:
            pairs.append(f"{name} = {first[digest]}")
        else:
            first[digest] = name
    if pairs:
        shown = "; ".join(pairs[:10]) + (" ..." if len(pairs) > 10 else "")
        raise CalibrationError(f"the same image is given more than once ({shown}); give each view once")


def detect_views(
    images: Sequence[str | np.ndarray], board: BoardSpec, names: Sequence[str] | None = None,
    *, min_views: int = 2,
) -> tuple[list[tuple[str, BoardDetection]], list[DroppedImage], tuple[int, int]]:
    """Find the board in every image.

    Parameters
    ----------
    images : paths or (H, W[, 3]) arrays
    board : the board
    names : names for array inputs (default ``image<k>``)
    min_views : fewer usable views than this is an error

    Returns
    -------
    (name, detection) for every usable image, the dropped images (unreadable, board
    not found) with reasons, and the image size (width, height).

    Raises
    ------
    CalibrationError
        When fewer than ``min_views`` images are usable (the message lists every file and why),
        or when the readable images differ in size (it lists the odd ones).
    """
    if len(images) == 0:
        raise CalibrationError("no images given")
    loaded, dropped = _load_images(images, names)
    sizes = [(im.shape[1], im.shape[0]) for _, im, _ in loaded]
    if not sizes:
        if min_views <= 0:
            return [], dropped, (0, 0)
        raise CalibrationError(_no_views_message(dropped, board))
    common = max(set(sizes), key=sizes.count)
    odd = [(name, size) for (name, _, _), size in zip(loaded, sizes) if size != common]
    if odd:
        listing = ", ".join(f"{name} ({w}x{h})" for name, (w, h) in odd[:20])
        raise CalibrationError(
            f"images differ in size: {sizes.count(common)} are {common[0]}x{common[1]} but {listing}"
            f"{' ...' if len(odd) > 20 else ''}; calibrate one camera and one sensor mode at a time"
        )
    detections = _detect_all(loaded, board, dropped)
    for item in dropped:
        log.debug("dropped %s: %s", item.name, item.reason)
    if len(detections) < min_views:
        raise CalibrationError(_no_views_message(dropped, board, len(detections)))
    return detections, dropped, common


def _load_images(
    images: Sequence[str | np.ndarray], names: Sequence[str] | None
) -> tuple[list[tuple[str, np.ndarray, bytes]], list[DroppedImage]]:
    """(name, image, SHA-256) of every readable input, and the unreadable ones."""
    loaded: list[tuple[str, np.ndarray, bytes]] = []
    dropped: list[DroppedImage] = []
    for k, item in enumerate(images):
        if isinstance(item, np.ndarray):
            name = names[k] if names is not None else f"image{k}"
            loaded.append((name, item, _array_digest(item)))
            continue
        name = os.fspath(item)
        image, why, digest = _read_image(name)
        if image is None:
            dropped.append(DroppedImage(name, why))
        else:
            loaded.append((name, image, digest))
    return loaded, dropped


def _detect_all(
    loaded: Sequence[tuple[str, np.ndarray, bytes]], board: BoardSpec, dropped: list[DroppedImage]
) -> list[tuple[str, BoardDetection]]:
    """The board in every image; drops (into ``dropped``, with the reason) images without it,
    with too few corners, with a larger board than ``board`` (a sub-grid was found), or
    with the board where an earlier view has it; `CalibrationError` when one image with
    the board is given twice."""
    found: list[tuple[str, BoardDetection, bytes]] = []
    for name, image, digest in loaded:
        detection = detect_board(image, board)
        if detection is None:
            dropped.append(DroppedImage(name, f"board {board} not found"))
            continue
        if len(detection) < MIN_CORNERS_PER_VIEW:
            dropped.append(DroppedImage(name, f"only {len(detection)} corners found"))
            continue
        side = larger_board_side(image, detection, board)
        if side is not None:
            dropped.append(DroppedImage(name, f"a larger board than {board}: more corners beyond the {side} "
                                              "edge of the grid found"))
            continue
        found.append((name, detection, digest))
    _refuse_duplicates([(name, digest) for name, _, digest in found])
    detections: list[tuple[str, BoardDetection]] = []
    for name, detection, _ in found:
        same = next((n for n, d in detections if _same_view(d, detection)), None)
        if same is not None:
            dropped.append(DroppedImage(name, f"the board is where it is in {same} (corners within "
                                              f"{SAME_VIEW_PX:g} px): a repeated view"))
            continue
        detections.append((name, detection))
    return detections


def _same_view(a: BoardDetection, b: BoardDetection) -> bool:
    if len(a) != len(b) or not np.array_equal(a.ids, b.ids):
        return False
    return bool(np.max(np.linalg.norm(a.pixels_uv - b.pixels_uv, axis=1)) < SAME_VIEW_PX)


def _no_views_message(dropped: list[DroppedImage], board: BoardSpec, usable: int = 0) -> str:
    listing = "; ".join(f"{d.name}: {d.reason}" for d in dropped[:20])
    more = f" (and {len(dropped) - 20} more)" if len(dropped) > 20 else ""
    hint = ""
    if any("larger board" in d.reason for d in dropped):
        hint = f" — the images show a larger board than {board}: check --board (inner corners)"
    elif any("not found" in d.reason for d in dropped):
        hint = (
            f" — check the pattern size: {board} counts inner corners for a chessboard "
            "(a board of 10x7 squares is 9x6) and squares for ChArUco"
        )
    return f"need at least 2 images with the board, got {usable}; {listing}{more}{hint}"


def calibrate_detections(
    detections: Sequence[tuple[str, BoardDetection]],
    image_size: tuple[int, int],
    board: BoardSpec,
    *,
    dist_model: str = "k1k2p1p2k3",
    dropped: Sequence[DroppedImage] = (),
    name: str = "",
) -> IntrinsicsResult:
    """Calibrate from board detections with `cv2.calibrateCameraExtended`.

    Parameters
    ----------
    detections : (name, detection) per view, at least 2 views
    image_size : (width, height) pixels
    board : the board (for the report)
    dist_model : one of `DIST_MODELS`
    dropped : images already dropped (carried into the result)
    """
    if dist_model not in DIST_MODELS:
        raise CalibrationError(f"dist_model must be one of {sorted(DIST_MODELS)}, got {dist_model!r}")
    if len(detections) < 2:
        raise CalibrationError(f"need at least 2 views to calibrate, got {len(detections)}")
    object_points = [d.points_in_board.astype(np.float32).reshape(-1, 1, 3) for _, d in detections]
    image_points = [d.pixels_uv.astype(np.float32).reshape(-1, 1, 2) for _, d in detections]
    try:
        rms, K, dist, rvecs, tvecs, std_intr, _std_extr, per_view = cv2.calibrateCameraExtended(
            object_points, image_points, tuple(image_size), None, None,
            flags=DIST_MODELS[dist_model], criteria=CALIB_CRITERIA,
        )
    except cv2.error as exc:
        raise CalibrationError(f"cv2.calibrateCameraExtended failed: {exc.err}") from None
    dist = np.asarray(dist, dtype=float).ravel()[:5]
    camera = CameraModel(
        width=image_size[0], height=image_size[1],
        fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
        dist=dist, name=name or f"calibrated from {len(detections)} views of {board}",
    )
    std = {n: float(s) for n, s in zip(STD_NAMES, np.asarray(std_intr).ravel())}
    views = []
    for (view_name, det), rvec, tvec, err in zip(detections, rvecs, tvecs, np.asarray(per_view).ravel()):
        rotation = cv2.Rodrigues(rvec)[0]
        cam_from_board = np.eye(4)
        cam_from_board[:3, :3] = rotation
        cam_from_board[:3, 3] = np.asarray(tvec).ravel()
        projected = camera.project(det.points_in_board @ rotation.T + cam_from_board[:3, 3])
        views.append(ViewResult(view_name, float(err), det, cam_from_board, projected - det.pixels_uv))
    return IntrinsicsResult(camera, float(rms), tuple(views), tuple(dropped), std, board, dist_model)


def calibrate_intrinsics(
    images: Sequence[str | np.ndarray],
    board: BoardSpec,
    *,
    dist_model: str = "k1k2p1p2k3",
    max_view_rms_px: float | None = None,
    names: Sequence[str] | None = None,
) -> IntrinsicsResult:
    """Detect the board in ``images`` and calibrate.

    Parameters
    ----------
    images : paths or arrays
    board : the board
    dist_model : one of `DIST_MODELS`, or "auto"
    max_view_rms_px : if given, views whose RMS error exceeds it are dropped (reason
        stated) and the camera is calibrated again without them
    names : names of array inputs

    ``dist_model="auto"`` chooses the model by its error on held-out views
    (`calib.model_choice`; the choice and every candidate's score go to the result's
    ``extra["model_choice"]``); with fewer than 6 views it takes ``k1k2``, the most a
    handful of views determines, and says so.
    """
    detections, dropped, size = detect_views(images, board, names)
    extra: dict = {}
    if dist_model == "auto":
        from calib.model_choice import MIN_VIEWS, choose_model

        if len(detections) >= MIN_VIEWS:
            choice = choose_model(detections, size, board)
            dist_model, extra["model_choice"] = choice.chosen, choice.summary()
            log.info("distortion model %s: %s", choice.chosen, choice.reason)
        else:
            dist_model = "k1k2"
            extra["model_choice"] = {"chosen": dist_model, "reason": f"only {len(detections)} views (auto needs "
                                     f"{MIN_VIEWS}): k1k2, the most so few views determine"}
            log.warning("only %d views: distortion model k1k2 (choosing one needs %d)", len(detections), MIN_VIEWS)
    result = calibrate_detections(detections, size, board, dist_model=dist_model, dropped=dropped)
    if max_view_rms_px is not None:
        bad = {v.name: v.rms_px for v in result.views if v.rms_px > max_view_rms_px}
        if bad:
            kept = [(n, d) for n, d in detections if n not in bad]
            dropped = list(dropped) + [
                DroppedImage(n, f"view RMS {e:.3f} px > {max_view_rms_px:g} px") for n, e in bad.items()
            ]
            result = calibrate_detections(kept, size, board, dist_model=dist_model, dropped=dropped)
    result.extra.update(extra)
    return result


def implausible(result: IntrinsicsResult) -> list[str]:
    """Why ``result`` is not a calibration to use (empty when it is plausible): a focal
    length determined worse than `MAX_FOCAL_STD_REL` (1-σ), the principal point off the
    image, or an aspect ratio beyond `MAX_ASPECT` — what too few or wrong views give."""
    cam, std = result.camera, result.std
    problems = []
    for key in ("fx", "fy"):
        rel = std.get(key, 0.0) / getattr(cam, key)
        if not np.isfinite(rel) or rel > MAX_FOCAL_STD_REL:
            problems.append(f"{key} {getattr(cam, key):.1f} ± {100 * rel:.1f} % (limit {100 * MAX_FOCAL_STD_REL:g} %)")
    if not (0 <= cam.cx < cam.width and 0 <= cam.cy < cam.height):
        problems.append(f"principal point ({cam.cx:.1f}, {cam.cy:.1f}) is off the {cam.width}x{cam.height} image")
    if not 1.0 / MAX_ASPECT <= cam.fx / cam.fy <= MAX_ASPECT:
        problems.append(f"fx / fy = {cam.fx / cam.fy:.2f}")
    return problems


def view_rms_outliers(result: IntrinsicsResult) -> dict[str, float]:
    """Views whose RMS error is over `VIEW_RMS_OUTLIER` times the median and over 0.5 px
    (a wrong or blurred detection): name -> RMS, px."""
    if len(result.views) < 3:
        return {}
    median = float(np.median([v.rms_px for v in result.views]))
    return {v.name: v.rms_px for v in result.views if v.rms_px > max(VIEW_RMS_OUTLIER * median, 0.5)}
