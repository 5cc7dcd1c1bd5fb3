"""Calibration boards: their geometry, their detection in an image, their printable image.

Two kinds, both planar with the board frame's z = 0 on the printed face, x along the
board's columns and y along its rows (OpenCV's convention), origin at the first inner
corner (chessboard) or at the top-left outer corner of the squares (ChArUco):

- ``chessboard:COLSxROWS[:SQUARE_M]`` — COLS×ROWS *inner* corners (a 9x6 board has
  10×7 squares); square size in metres (default 1.0, i.e. calibrate in square units).
  The whole board must be visible for a detection.
- ``charuco:COLSxROWS:SQUARE_M:MARKER_M[:DICT]`` — COLS×ROWS *squares* with ArUco
  markers in the white squares (DICT default ``DICT_4X4_50``); partial views and
  occlusion are fine, every corner carries its id.

A detection is refined to sub-pixel accuracy (`cv2.cornerSubPix` for the chessboard,
ChArUco's own interpolation + `cornerSubPix`).
"""

from __future__ import annotations

import enum
import logging
import re
from dataclasses import dataclass

import cv2
import numpy as np

from camchain.errors import CalibrationError, ConfigError

log = logging.getLogger(__name__)

MIN_CORNERS_PER_VIEW = 6  # fewer than this constrains a pose + intrinsics too weakly
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
# A printable board: the dpi range, and at most this many pixels on the page.
MIN_DPI, MAX_DPI = 50.0, 1200.0
MAX_PAGE_PIXELS = 150e6
# Sub-grid test: an extrapolated corner is a chessboard X-corner when the 2nd harmonic of
# the grey values on a ring around it dominates, with at least half an inner corner's
# contrast; a side whose extrapolated row is mostly such corners has more board beyond it.
X_CORNER_HARMONIC_RATIO = 0.5
LARGER_BOARD_FRACTION = 0.6


class BoardKind(enum.Enum):
    CHESSBOARD = "chessboard"
    CHARUCO = "charuco"


@dataclass(frozen=True)
class BoardSpec:
    """A planar calibration board.

    Parameters
    ----------
    kind : `BoardKind`
    cols, rows : int
        Chessboard: inner corners per row / per column. ChArUco: squares.
    square_m : float
        Side of one square in metres.
    marker_m : float or None
        ChArUco marker side in metres (None for a chessboard).
    dictionary : str
        ChArUco ArUco dictionary name, e.g. ``DICT_4X4_50``.
    """

    kind: BoardKind
    cols: int
    rows: int
    square_m: float = 1.0
    marker_m: float | None = None
    dictionary: str = "DICT_4X4_50"

    def __post_init__(self) -> None:
        min_size = 2 if self.kind is BoardKind.CHESSBOARD else 3
        if self.cols < min_size or self.rows < min_size:
            raise ConfigError(f"board needs at least {min_size}x{min_size}, got {self.cols}x{self.rows}")
        if not (np.isfinite(self.square_m) and self.square_m > 0):
            raise ConfigError(f"square size must be positive, got {self.square_m}")
        if self.kind is BoardKind.CHARUCO:
            if self.marker_m is None or not (0 < self.marker_m < self.square_m):
                raise ConfigError(
                    f"ChArUco marker size must be in (0, square size {self.square_m}), got {self.marker_m}"
                )
            if not hasattr(cv2.aruco, self.dictionary):
                raise ConfigError(f"unknown ArUco dictionary {self.dictionary!r}")

    # --- parsing ------------------------------------------------------------------------
    @classmethod
    def parse(cls, text: str) -> BoardSpec:
        """``chessboard:9x6[:0.025]`` or ``charuco:7x5:0.04:0.03[:DICT_4X4_50]``."""
        parts = text.strip().split(":")
        kind_text = parts[0].lower()
        try:
            kind = BoardKind(kind_text)
        except ValueError:
            raise ConfigError(f"board kind must be chessboard or charuco, got {parts[0]!r}") from None
        if len(parts) < 2 or not re.fullmatch(r"\d+[xX]\d+", parts[1]):
            raise ConfigError(f"board size must look like 9x6 in {text!r}")
        cols, rows = (int(p) for p in parts[1].lower().split("x"))
        try:
            numbers = [float(p) for p in parts[2:4]] if kind is BoardKind.CHARUCO else [float(p) for p in parts[2:3]]
        except ValueError:
            raise ConfigError(f"board sizes must be numbers (metres) in {text!r}") from None
        if kind is BoardKind.CHESSBOARD:
            if len(parts) > 3:
                raise ConfigError(f"chessboard spec is chessboard:COLSxROWS[:SQUARE_M], got {text!r}")
            return cls(kind, cols, rows, numbers[0] if numbers else 1.0)
        if len(numbers) != 2 or len(parts) > 5:
            raise ConfigError(f"ChArUco spec is charuco:COLSxROWS:SQUARE_M:MARKER_M[:DICT], got {text!r}")
        dictionary = parts[4].upper() if len(parts) == 5 else "DICT_4X4_50"
        return cls(kind, cols, rows, numbers[0], numbers[1], dictionary)

    def __str__(self) -> str:
        if self.kind is BoardKind.CHESSBOARD:
            return f"chessboard:{self.cols}x{self.rows}:{self.square_m:g}"
        return f"charuco:{self.cols}x{self.rows}:{self.square_m:g}:{self.marker_m:g}:{self.dictionary}"

    # --- geometry -----------------------------------------------------------------------
    @property
    def corner_count(self) -> int:
        if self.kind is BoardKind.CHESSBOARD:
            return self.cols * self.rows
        return (self.cols - 1) * (self.rows - 1)

    @property
    def squares(self) -> tuple[int, int]:
        """(columns, rows) of squares."""
        if self.kind is BoardKind.CHESSBOARD:
            return (self.cols + 1, self.rows + 1)
        return (self.cols, self.rows)

    @property
    def squares_origin_m(self) -> np.ndarray:
        """(2,) board-frame position of the outer top-left corner of the squares."""
        if self.kind is BoardKind.CHESSBOARD:
            return np.array([-self.square_m, -self.square_m])
        return np.zeros(2)

    def object_points(self) -> np.ndarray:
        """(N, 3) float, metres, board frame: every corner, indexed by corner id.

        Chessboard ids run row by row (OpenCV's order: id = row·cols + col).
        """
        if self.kind is BoardKind.CHARUCO:
            return np.asarray(self.charuco_board().getChessboardCorners(), dtype=float).reshape(-1, 3)
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_m
        return np.column_stack([grid, np.zeros(len(grid))])

    def charuco_board(self) -> cv2.aruco.CharucoBoard:
        if self.kind is not BoardKind.CHARUCO:
            raise ConfigError("not a ChArUco board")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_m, self.marker_m, dictionary)

    def is_white_square(self, col: np.ndarray, row: np.ndarray) -> np.ndarray:
        """True where square (col, row) (counted from the outer top-left) is white.

        The top-left square is black on both kinds (OpenCV's printed patterns).
        """
        return (np.asarray(col) + np.asarray(row)) % 2 == 1


@dataclass(frozen=True)
class BoardDetection:
    """The corners of one board found in one image.

    Parameters
    ----------
    ids : (N,) int — corner ids (rows of `BoardSpec.object_points`)
    pixels_uv : (N, 2) float — sub-pixel corner positions
    points_in_board : (N, 3) float, metres, board frame
    image_size : (width, height) of the image in pixels
    """

    ids: np.ndarray
    pixels_uv: np.ndarray
    points_in_board: np.ndarray
    image_size: tuple[int, int]

    def __len__(self) -> int:
        return len(self.ids)


def to_grey(image: np.ndarray) -> np.ndarray:
    """(H, W) or (H, W, 3) uint8/float image -> (H, W) uint8 grey."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        scale = 255.0 if image.size and float(np.nanmax(image)) <= 1.0 else 1.0
        image = np.clip(np.nan_to_num(image) * scale, 0, 255).astype(np.uint8)
    if image.ndim == 3:
        image = cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2GRAY)
    if image.ndim != 2:
        raise CalibrationError(f"image must be (H, W) or (H, W, 3), got shape {image.shape}")
    return image


def _subpix_window(pixels_uv: np.ndarray, cols: int) -> int:
    """Half window for cornerSubPix: under half the smallest corner spacing, in [2, 11]."""
    grid = pixels_uv.reshape(-1, cols, 2)
    spacing = np.linalg.norm(np.diff(grid, axis=1), axis=2).min() if cols > 1 else 20.0
    return int(np.clip(0.4 * spacing, 2, 11))


def detect_board(image: np.ndarray, board: BoardSpec) -> BoardDetection | None:
    """Find ``board`` in ``image``; None when it is not found (or too few corners).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array, uint8 (BGR) or float in [0, 1]
    board : the board to look for
    """
    grey = to_grey(image)
    size = (grey.shape[1], grey.shape[0])
    if board.kind is BoardKind.CHESSBOARD:
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        found, corners = cv2.findChessboardCorners(grey, (board.cols, board.rows), flags=flags)
        if not found:
            return None
        corners = corners.reshape(-1, 2).astype(np.float32)
        half = _subpix_window(corners, board.cols)
        corners = cv2.cornerSubPix(grey, corners.reshape(-1, 1, 2), (half, half), (-1, -1), SUBPIX_CRITERIA)
        ids = np.arange(board.corner_count)
        pixels = corners.reshape(-1, 2).astype(float)
    else:
        detector = cv2.aruco.CharucoDetector(board.charuco_board())
        corners, ids, _, _ = detector.detectBoard(grey)
        if ids is None or corners is None or len(ids) < MIN_CORNERS_PER_VIEW:
            return None
        ids = np.asarray(ids).reshape(-1).astype(int)
        pixels = np.asarray(corners, dtype=np.float32).reshape(-1, 2)
        # A small window: a larger one reaches the markers' edges next to each corner
        # (measured on rendered boards: a 0.4-square window tripled the RMS).
        pixels = cv2.cornerSubPix(grey, pixels.reshape(-1, 1, 2), (3, 3), (-1, -1), SUBPIX_CRITERIA)
        pixels = pixels.reshape(-1, 2).astype(float)
    return BoardDetection(ids, pixels, board.object_points()[ids], size)


def _ring_response(grey: np.ndarray, points_uv: np.ndarray, radius_px: float, samples: int = 32) -> np.ndarray:
    """(N, 2) per point: the share of the 2nd harmonic in the grey values sampled on a ring
    of ``radius_px`` around it (near 1 at an X-corner, low at an edge or a T), and their
    range in DN; (0, 0) for a ring that leaves the image."""
    angles = np.arange(samples) * 2.0 * np.pi / samples
    xs = points_uv[:, :1] + radius_px * np.cos(angles)[None]
    ys = points_uv[:, 1:2] + radius_px * np.sin(angles)[None]
    height, width = grey.shape
    inside = (xs.min(axis=1) >= 0) & (ys.min(axis=1) >= 0) & (xs.max(axis=1) <= width - 1) & (ys.max(axis=1) <= height - 1)
    values = cv2.remap(grey.astype(np.float32), xs.astype(np.float32), ys.astype(np.float32), cv2.INTER_LINEAR)
    spectrum = np.abs(np.fft.rfft(values - values.mean(axis=1, keepdims=True), axis=1))
    ratio = spectrum[:, 2] / (spectrum[:, 1] + spectrum[:, 2] + spectrum[:, 3] + 1e-9)
    contrast = values.max(axis=1) - values.min(axis=1)
    return np.where(inside[:, None], np.column_stack([ratio, contrast]), 0.0)


def larger_board_side(image: np.ndarray, detection: BoardDetection, board: BoardSpec) -> str | None:
    """The side ("top", "bottom", "left", "right" of the corner grid) beyond which the
    image shows more chessboard corners, or None.

    `cv2.findChessboardCorners` finds an 8x6 grid inside a 9x6 board; the calibration
    that follows is then wrong (the grid is placed at the wrong squares in some views)
    with nothing to show it. The row one step beyond each edge of the grid (linear
    extrapolation) lies on the board's outer edge for the true board, on real X-corners
    for a sub-grid.
    """
    if board.kind is not BoardKind.CHESSBOARD or len(detection) != board.corner_count:
        return None
    grey = to_grey(image)
    grid = detection.pixels_uv.reshape(board.rows, board.cols, 2)
    spacing = float(np.median(np.linalg.norm(np.diff(grid, axis=1), axis=2)))
    radius = 0.35 * spacing
    inner = grid[1:-1, 1:-1].reshape(-1, 2) if board.rows > 2 and board.cols > 2 else grid.reshape(-1, 2)
    reference_contrast = float(np.median(_ring_response(grey, inner, radius)[:, 1]))
    beyond = {"top": 2 * grid[0] - grid[1], "bottom": 2 * grid[-1] - grid[-2],
              "left": 2 * grid[:, 0] - grid[:, 1], "right": 2 * grid[:, -1] - grid[:, -2]}
    for side, points in beyond.items():
        response = _ring_response(grey, points, radius)
        corner = (response[:, 0] > X_CORNER_HARMONIC_RATIO) & (response[:, 1] > 0.5 * reference_contrast)
        if corner.mean() >= LARGER_BOARD_FRACTION:
            return side
    return None


# --- printable board ------------------------------------------------------------------
def board_image(board: BoardSpec, pixels_per_m: float, margin_m: float = 0.0) -> np.ndarray:
    """(H, W) uint8 image of the printed board: squares plus a white margin.

    The image covers the squares exactly (plus ``margin_m`` on each side), at
    ``pixels_per_m`` pixels per metre.
    """
    cols, rows = board.squares
    square_px = int(round(board.square_m * pixels_per_m))
    if square_px < 8:
        raise ConfigError(f"{pixels_per_m:g} px/m gives squares of {square_px} px; need >= 8")
    margin_px = int(round(margin_m * pixels_per_m))
    if board.kind is BoardKind.CHARUCO:
        squares = board.charuco_board().generateImage((cols * square_px, rows * square_px), marginSize=0)
    else:
        c, r = np.meshgrid(np.arange(cols * square_px) // square_px, np.arange(rows * square_px) // square_px)
        squares = np.where(board.is_white_square(c, r), 255, 0).astype(np.uint8)
    return cv2.copyMakeBorder(squares, margin_px, margin_px, margin_px, margin_px, cv2.BORDER_CONSTANT, value=255)


PAGE_SIZES_M = {"a4": (0.210, 0.297), "a3": (0.297, 0.420), "letter": (0.2159, 0.2794)}


@dataclass(frozen=True)
class PrintedBoard:
    """What `write_printable_board` wrote: files and the physical sizes to check."""

    paths: tuple[str, ...]
    page_size_m: tuple[float, float]
    board_size_m: tuple[float, float]
    dpi: float


def write_printable_board(
    board: BoardSpec, path_stem: str, *, page: str = "a4", dpi: float = 300.0, margin_m: float = 0.010
) -> PrintedBoard:
    """Write ``<stem>.png`` and ``<stem>.pdf``: the board at its true size on a page.

    The page is ``page`` (a4, a3, letter, or ``fit`` for the board plus ``margin_m``),
    landscape when that fits better; the board is centred, and a caption states the
    square size to check with a ruler after printing at 100 % scale. The PNG carries
    its DPI, so it prints at the same size.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols, rows = board.squares
    board_w, board_h = cols * board.square_m, rows * board.square_m
    if page == "fit":
        page_w, page_h = board_w + 2 * margin_m, board_h + 2 * margin_m + 0.012
    else:
        try:
            page_w, page_h = PAGE_SIZES_M[page.lower()]
        except KeyError:
            raise ConfigError(f"page must be one of {sorted(PAGE_SIZES_M)} or fit, got {page!r}") from None
        if (board_w > board_h) != (page_w > page_h):
            page_w, page_h = page_h, page_w
        if board_w + 2 * margin_m > page_w or board_h + 2 * margin_m + 0.012 > page_h:
            raise ConfigError(
                f"board {board_w * 1e3:.0f}x{board_h * 1e3:.0f} mm does not fit on {page} "
                f"({page_w * 1e3:.0f}x{page_h * 1e3:.0f} mm) with {margin_m * 1e3:.0f} mm margins; "
                "use a bigger page, --page fit, or a smaller square"
            )
    if not MIN_DPI <= dpi <= MAX_DPI:
        raise ConfigError(f"dpi must be in {MIN_DPI:g}..{MAX_DPI:g}, got {dpi:g}")
    page_pixels = (page_w / 0.0254 * dpi) * (page_h / 0.0254 * dpi)
    if page_pixels > MAX_PAGE_PIXELS:
        raise ConfigError(f"a {page_w * 1e3:.0f}x{page_h * 1e3:.0f} mm page at {dpi:g} dpi is "
                          f"{page_pixels / 1e6:.0f} Mpx; the limit is {MAX_PAGE_PIXELS / 1e6:.0f} Mpx (lower --dpi)")
    pixels_per_m = max(dpi / 0.0254, 8.0 / board.square_m)
    board_pixels = board_w * board_h * pixels_per_m**2
    if board_pixels > MAX_PAGE_PIXELS:
        raise ConfigError(f"the board's squares need {board_pixels / 1e6:.0f} Mpx to print at >= 8 px each; "
                          f"the limit is {MAX_PAGE_PIXELS / 1e6:.0f} Mpx")
    image = board_image(board, pixels_per_m)
    inch = 0.0254
    fig = plt.figure(figsize=(page_w / inch, page_h / inch))
    left, bottom = (page_w - board_w) / 2.0, (page_h - board_h) / 2.0 + 0.006
    ax = fig.add_axes((left / page_w, bottom / page_h, board_w / page_w, board_h / page_h))
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, interpolation="nearest", aspect="auto")
    ax.set_axis_off()
    caption = (
        f"{board}  —  square {board.square_m * 1e3:.2f} mm"
        + (f", marker {board.marker_m * 1e3:.2f} mm" if board.marker_m else "")
        + f"; board {board_w * 1e3:.1f} x {board_h * 1e3:.1f} mm. Print at 100 % and measure a square."
    )
    fig.text(0.5, (bottom - 0.004) / page_h, caption, ha="center", va="top", fontsize=7)
    paths = (f"{path_stem}.png", f"{path_stem}.pdf")
    try:
        for out in paths:
            fig.savefig(out, dpi=dpi)
    except OSError as exc:
        raise ConfigError(f"cannot write board file {out!r}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return PrintedBoard(paths, (page_w, page_h), (board_w, board_h), dpi)
