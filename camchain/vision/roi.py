"""The cheap full-frame part of LED detection: the frame's noise model from histograms,
and the windows round the pixels that could be LEDs.

`camchain.vision.detect` runs its per-colour work (top-hats, thresholds, components,
splits, centroids) only inside these windows. Both functions give what the whole-frame
computation gives, not an approximation of it:

- `fit_noise_model_histogram` is `detect.fit_noise_model` with every quantile and median
  read off integer histograms of the same pixel pairs (one pass, no per-bin selections).
- `candidate_windows` finds every pixel whose filled chroma exceeds the lowest threshold
  the detector can apply there. The top-hat never exceeds the image it is taken of, so
  every pixel the detector keeps is such a candidate; each window holds whole connected
  groups of candidates with ``margin_px`` of context round them, enough for every
  neighbourhood operation to see what it sees on the whole frame.
"""

from __future__ import annotations

import cv2
import numpy as np

#: Pixel differences are histogrammed within ±this many DN; wider noise falls back to
#: the direct computation (its median absolute deviation would no longer be exact).
DIFF_RANGE_DN = 63
#: Side of the coarse cells candidate pixels are grouped in, px.
CELL_PX = 8


def fit_noise_model_histogram(image_rgb: np.ndarray, bins: int = 12) -> tuple[float, float] | None:
    """σ²(level) = σ_read² + g·level, as `detect.fit_noise_model` fits it, from histograms.

    The pairs are the same (every 4th row, horizontal neighbours, every channel): the
    pair level (a + b)/2 and difference b − a are integers and half-integers, so the
    level quantiles and the per-bin medians are order statistics of a (level, difference)
    histogram. Returns the bin statistics' fit, or None when a difference lies outside
    ±``DIFF_RANGE_DN`` where it could move a median (then fit directly). Returns
    (σ_read in DN, g in DN), as `photon_transfer_fit` makes them, or None.
    """
    img = image_rgb[::4, : image_rgb.shape[1] // 2 * 2]
    a = img[:, 0::2].astype(np.int32)
    b = img[:, 1::2].astype(np.int32)
    twice_level = (a + b).ravel()  # 0..510
    diff = (b - a).ravel()
    if twice_level.size == 0:
        return 0.5, 0.0
    width = 2 * DIFF_RANGE_DN + 1
    joint = np.bincount(twice_level * width + np.clip(diff, -DIFF_RANGE_DN, DIFF_RANGE_DN) + DIFF_RANGE_DN,
                        minlength=511 * width).reshape(511, width)
    cum_joint = np.cumsum(joint, axis=0)
    level_hist = joint.sum(axis=1)
    cum_level = np.cumsum(level_hist)
    n = int(cum_level[-1])
    # np.quantile, linear method: x[floor(q(n−1))] + frac·(next − it).
    position = np.linspace(0.0, 1.0, bins + 1) * (n - 1)
    below = np.floor(position).astype(int)
    lo_value = np.searchsorted(cum_level, below, side="right") / 2.0
    hi_value = np.searchsorted(cum_level, np.minimum(below + 1, n - 1), side="right") / 2.0
    edges = lo_value + (hi_value - lo_value) * (position - below)
    values = np.arange(-DIFF_RANGE_DN, DIFF_RANGE_DN + 1, dtype=float)
    xs, ys, ws = [], [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        s_lo, s_hi = int(np.ceil(2.0 * lo)), int(np.floor(2.0 * hi))  # level in [lo, hi]
        if s_hi < s_lo:
            continue
        diff_hist = cum_joint[s_hi] - (cum_joint[s_lo - 1] if s_lo > 0 else 0)
        count = int(diff_hist.sum())
        if count < 100:
            continue
        med = _hist_median(values, diff_hist)
        deviation = np.abs(values - med)
        order = np.argsort(deviation, kind="stable")
        mad = _hist_median(deviation[order], diff_hist[order])
        if (diff_hist[0] or diff_hist[-1]) and DIFF_RANGE_DN - abs(med) <= mad:
            return None
        sigma = 1.4826 * np.float32(mad) / np.sqrt(2.0)  # the direct fit's float32 median
        xs.append(_hist_median(np.arange(s_lo, s_hi + 1) / 2.0, level_hist[s_lo : s_hi + 1]))
        ys.append(sigma**2)
        ws.append(float(count))
    return photon_transfer_fit(xs, ys, ws)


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
    image_rgb: np.ndarray, floor_dn: float, margin_px: int, fill_px: int, saturation_dn: int
) -> tuple[list[tuple[int, int, int, int]], np.ndarray]:
    """Windows (y0, y1, x0, x1) round every pixel that could be an LED, and the coarse
    label map that says which window owns a pixel (``labels[v // CELL_PX, u // CELL_PX]``
    is the window's index + 1).

    A candidate's chroma (its brightest channel less the middle one) exceeds
    ``floor_dn``; a clipped pixel (any channel ≥ ``saturation_dn``) is a candidate when a
    candidate lies within the ``fill_px`` square round it (the detector fills it from
    there). Cells of ``CELL_PX`` holding candidates, grown by the margin, are grouped
    into 8-connected regions; a window is a region's bounding box.
    """
    height, width = image_rgb.shape[:2]
    r, g, b = (cv2.extractChannel(image_rgb, c) for c in range(3))
    low, high = cv2.min(r, g), cv2.max(r, g)
    brightest = cv2.max(high, b)
    chroma = cv2.subtract(brightest, cv2.max(low, cv2.min(high, b)))
    # uint8 > floor(t) is uint8 > t: OpenCV floors the threshold of an 8-bit image.
    _, candidates = cv2.threshold(chroma, floor_dn, 255, cv2.THRESH_BINARY)
    if cv2.minMaxLoc(brightest)[1] >= saturation_dn:
        near = cv2.dilate(candidates, np.ones((fill_px, fill_px), np.uint8))
        _, clipped = cv2.threshold(brightest, saturation_dn - 1, 255, cv2.THRESH_BINARY)
        candidates = cv2.bitwise_or(candidates, cv2.bitwise_and(near, clipped))
    rows, cols = -(-height // CELL_PX), -(-width // CELL_PX)
    padded = cv2.copyMakeBorder(candidates, 0, rows * CELL_PX - height, 0, cols * CELL_PX - width,
                                cv2.BORDER_CONSTANT, value=0)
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
