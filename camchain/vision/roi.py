"""The cheap full-frame part of LED detection: the frame's noise model from histograms,
and the windows round the pixels that could be LEDs.

`camchain.vision.detect` runs its per-colour work (top-hats, thresholds, components,
splits, centroids) only inside these windows. Both functions give what the whole-frame
computation gives, not an approximation of it:

- `fit_noise_model_histogram` is `detect.fit_noise_model` with every quantile and median
  read off integer histograms of the same pixel pairs (one pass, no per-bin selections).
- `candidate_windows` finds every pixel whose filled chroma exceeds the lowest threshold
  the detector can apply. The top-hat never exceeds the image it is taken of, so
  every pixel the detector keeps is such a candidate; each window holds whole connected
  groups of candidates with ``margin_px`` of context round them, enough for every
  neighbourhood operation to see what it sees on the whole frame.
"""

from __future__ import annotations

import cv2
import numpy as np
import scipy.sparse

#: Pixel differences are histogrammed within ±this many DN; wider noise falls back to
#: the direct computation (its median absolute deviation would no longer be exact).
DIFF_RANGE_DN = 31
#: Side of the coarse cells candidate pixels are grouped in, px.
CELL_PX = 8


def fit_noise_model_histogram(image_rgb: np.ndarray, bins: int = 12) -> tuple[float, float] | None:
    """σ²(level) = σ_read² + g·level, as `detect.fit_noise_model` fits it, from histograms.

    The pairs are the same (every 4th row, horizontal neighbours (a, b), every channel),
    counted once in a 256×256 histogram of (a, b). Their level (a + b)/2 and difference
    b − a are half-integers and integers, so the level quantiles and the per-bin medians
    are order statistics of the (level, difference) histogram it maps to. Returns
    (σ_read in DN, g in DN), as `photon_transfer_fit` makes them, or None when a median
    absolute difference could reach past ±``DIFF_RANGE_DN`` (the histogram's range,
    beyond which differences are lumped): then fit directly.
    """
    half_width = image_rgb.shape[1] // 2
    if half_width == 0:  # an image one pixel wide has no neighbour pairs: the floor
        return 0.5, 0.0
    pairs = image_rgb[::4, : 2 * half_width].reshape(-1, half_width, 6)
    ab = cv2.calcHist([pairs], [0, 3], None, [256, 256], [0, 256, 0, 256])
    for c in (1, 2):  # summed in place: no fresh 256 KB arrays
        ab += cv2.calcHist([pairs], [c, c + 3], None, [256, 256], [0, 256, 0, 256])
    joint = (_JOINT_MAP @ ab.ravel()).reshape(511, _DIFFS.size)  # = np.bincount(_JOINT_INDEX, weights=ab): counts
    level_hist = joint.sum(axis=1)
    cum_level = np.cumsum(level_hist)
    n = int(cum_level[-1])
    # np.quantile, linear method: x[⌊q(n−1)⌋] + frac·(x[⌊q(n−1)⌋ + 1] − x[⌊q(n−1)⌋]).
    position = np.linspace(0.0, 1.0, bins + 1) * (n - 1)
    below = np.floor(position).astype(int)
    lo_value = np.searchsorted(cum_level, below, side="right") / 2.0
    hi_value = np.searchsorted(cum_level, np.minimum(below + 1, n - 1), side="right") / 2.0
    edges = lo_value + (hi_value - lo_value) * (position - below)
    first = np.ceil(2.0 * edges[:-1]).astype(int)  # twice the level: bin k holds first..last
    last = np.floor(2.0 * edges[1:]).astype(int)
    keep = last >= first
    first, last = first[keep], last[keep]
    # Rows first..last summed as differences of sums from the lowest bound on.
    bounds = np.unique(np.concatenate([first, last + 1]))
    bounds = bounds[bounds < 511]
    partial = np.cumsum(np.add.reduceat(joint, bounds, axis=0), axis=0)
    partial = np.concatenate([np.zeros((1, _DIFFS.size)), partial])
    diff_hist = partial[np.searchsorted(bounds, last + 1)] - partial[np.searchsorted(bounds, first)]
    count = diff_hist.sum(axis=1)
    enough = count >= 100
    first, diff_hist, count = first[enough], diff_hist[enough], count[enough]
    if not len(count):
        return photon_transfer_fit([], [], [])
    med = _hist_medians(np.broadcast_to(_DIFFS, diff_hist.shape), diff_hist)
    deviation = np.abs(_DIFFS[None, :] - med[:, None])
    order = np.argsort(deviation, axis=1, kind="stable")
    mad = _hist_medians(np.take_along_axis(deviation, order, 1), np.take_along_axis(diff_hist, order, 1))
    lumped = (diff_hist[:, 0] > 0) | (diff_hist[:, -1] > 0)
    if np.any(lumped & (DIFF_RANGE_DN - np.abs(med) <= mad)):
        return None
    sigma = 1.4826 * mad.astype(np.float32) / np.sqrt(2.0)  # the direct fit's float32 median
    # Median level per bin: ranks counted from the pairs below the bin.
    below_bin = np.concatenate([[0.0], cum_level])[first]
    size = count.astype(np.int64)
    upper = np.searchsorted(cum_level, below_bin + size // 2, side="right")
    lower = np.searchsorted(cum_level, below_bin + size // 2 - 1, side="right")
    xs = np.where(size % 2 == 1, upper, 0.5 * (lower + upper)) / 2.0
    return photon_transfer_fit(xs.tolist(), (sigma**2).tolist(), count.tolist())


_DIFFS = np.arange(-DIFF_RANGE_DN, DIFF_RANGE_DN + 1, dtype=float)
_A, _B = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
#: Where each (a, b) cell lands in the (a + b, clipped b − a) histogram.
_JOINT_INDEX = ((_A + _B) * _DIFFS.size + np.clip(_B - _A, -DIFF_RANGE_DN, DIFF_RANGE_DN) + DIFF_RANGE_DN).ravel()
#: The same map as a 0/1 matrix: one sparse product sums the (a, b) counts into it in half
#: the time of the weighted bincount (float64 like it; whole counts: exact in any order).
_JOINT_MAP = scipy.sparse.csr_matrix((np.ones(_JOINT_INDEX.size), (_JOINT_INDEX, np.arange(_JOINT_INDEX.size))),
                                     shape=(511 * _DIFFS.size, _JOINT_INDEX.size))


def _hist_medians(sorted_values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Per row, np.median of the sample holding counts[k, i] copies of sorted_values[k, i]."""
    cum = np.cumsum(counts, axis=1)
    n = cum[:, -1].astype(np.int64)
    rows = np.arange(len(n))
    upper = sorted_values[rows, np.argmax(cum > (n // 2)[:, None], axis=1)]
    lower = sorted_values[rows, np.argmax(cum > (n // 2 - 1)[:, None], axis=1)]
    return np.where(n % 2 == 1, upper, 0.5 * (lower + upper))


def photon_transfer_fit(xs: list[float], ys: list[float], ws: list[float]) -> tuple[float, float]:
    """(σ_read, g) of σ² = σ_read² + g·level, weighted least squares over the level bins
    (median level xs, σ² ys, pixel count ws); σ_read ≥ 0.5 DN, g ≥ 0. Fewer than two
    bins, or levels spanning under 5 DN, fix only σ_read (the weighted mean σ²)."""
    if len(xs) < 2 or np.ptp(xs) < 5.0:
        read = float(np.sqrt(max(np.average(ys, weights=ws) if ys else 0.25, 0.25)))
        return read, 0.0
    design = np.column_stack([np.ones(len(xs)), xs]) * np.sqrt(ws)[:, None]
    a, g = np.linalg.lstsq(design, np.array(ys) * np.sqrt(ws), rcond=None)[0]
    return float(np.sqrt(max(a, 0.25))), float(max(g, 0.0))


def _hist_median(sorted_values: np.ndarray, counts: np.ndarray) -> float:
    """np.median of the sample that holds counts[i] copies of sorted_values[i]."""
    cum = np.cumsum(counts)
    n = int(cum[-1])
    upper = sorted_values[np.searchsorted(cum, n // 2, side="right")]
    if n % 2:
        return float(upper)
    return 0.5 * (float(sorted_values[np.searchsorted(cum, n // 2 - 1, side="right")]) + float(upper))


def candidate_windows(
    chromas: list[np.ndarray], floor_dn: float, margin_px: int, work: np.ndarray | None = None
) -> tuple[list[tuple[int, int, int, int]], np.ndarray]:
    """Windows (y0, y1, x0, x1) round every pixel that could be an LED, and the coarse
    label map that says which window owns a pixel (``labels[v // CELL_PX, u // CELL_PX]``
    is the window's index + 1).

    A candidate's filled chroma (``chromas``: the three (H, W) uint8 chroma images,
    clipped cores filled) exceeds ``floor_dn`` in some channel. Cells of ``CELL_PX``
    holding candidates, grown by ``margin_px``, are grouped into 8-connected regions;
    a window is a region's bounding box. ``work``: an (H, W) uint8 scratch plane, or None.
    """
    height, width = chromas[0].shape
    work = cv2.max(cv2.max(chromas[0], chromas[1], dst=work), chromas[2], dst=work)
    # uint8 > floor(t) is uint8 > t: OpenCV floors the threshold of an 8-bit image.
    _, candidates = cv2.threshold(work, floor_dn, 255, cv2.THRESH_BINARY, dst=work)
    rows, cols = -(-height // CELL_PX), -(-width // CELL_PX)
    padded = candidates if (rows * CELL_PX, cols * CELL_PX) == (height, width) else cv2.copyMakeBorder(
        candidates, 0, rows * CELL_PX - height, 0, cols * CELL_PX - width, cv2.BORDER_CONSTANT, value=0)
    # Block mean of 0/255 pixels: > 0 iff the cell holds a candidate (one is 255/64 ≈ 4).
    cells = cv2.resize(padded, (cols, rows), interpolation=cv2.INTER_AREA)
    grow = -(-margin_px // CELL_PX)
    grown = cv2.dilate((cells > 0).astype(np.uint8), np.ones((2 * grow + 1, 2 * grow + 1), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(grown, connectivity=8)
    windows = []
    for label in range(1, count):
        x0, y0, w, h, _ = stats[label]
        windows.append((y0 * CELL_PX, min(height, (y0 + h) * CELL_PX), x0 * CELL_PX, min(width, (x0 + w) * CELL_PX)))
    return windows, labels
