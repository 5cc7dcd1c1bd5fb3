"""LED detection on a node camera's pixels: blobs, sub-pixel centroids, colours.

Pipeline (per frame): white top-hat per channel (removes the smooth veiling light and
lamp-lit surfaces wider than an LED), a noise-relative threshold on the brightest
channel, connected components, a split of components that hold several peaks (LEDs of
one triplet merge at range in turbid water), intensity-weighted centroids, and a colour
class from the blob's per-channel flux. Grouping into triplets and identities is in
`camchain.triplets`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import cv2
import numpy as np

from camchain.errors import DetectionError
from camchain.spec import LedColour

log = logging.getLogger(__name__)

SATURATION_DN = 250.0  # a pixel at or above this is treated as clipped


@dataclass(frozen=True)
class DetectorConfig:
    """Detection parameters.

    tophat_px : side of the square structuring element of the top-hat; must exceed the
        LED blob diameter at the closest range.
    threshold_sigma : threshold in units of the background noise σ (MAD estimate)
    min_threshold_dn : absolute floor of the threshold, in DN of the brightest channel
    min_peak_dn : a blob is kept only if its peak top-hat value reaches this
    max_area_px : larger components are not LEDs (lamp-lit surfaces, glare)
    max_elongation : ratio of second-moment axes above which a blob is a line (tether)
    colour_dominance : an LED's dominant channel flux must exceed the others by this factor
    model_sigma_px : centroid error floor (PSF asymmetry, pixel sampling), added in quadrature
    """

    tophat_px: int = 31
    threshold_sigma: float = 6.0
    min_threshold_dn: float = 12.0
    min_peak_dn: float = 20.0
    max_area_px: int = 1500
    min_area_px: int = 2
    max_elongation: float = 3.5
    colour_dominance: float = 1.25
    model_sigma_px: float = 0.08
    peak_separation_px: int = 3


@dataclass(frozen=True)
class LedBlob:
    """One detected LED image.

    uv_px : (2,) intensity-weighted centroid, pixels (u right, v down)
    sigma_px : estimated 1-σ centroid noise per axis, pixels
    colour : the classified colour, or None when no channel dominates
    flux_rgb : (3,) background-subtracted flux per channel, DN·px
    peak_dn : highest background-subtracted value, DN
    area_px : pixel count of the blob
    saturated : any pixel clipped
    """

    uv_px: np.ndarray
    sigma_px: float
    colour: LedColour | None
    flux_rgb: np.ndarray
    peak_dn: float
    area_px: int
    saturated: bool


@dataclass(frozen=True)
class FrameDetections:
    """All LED blobs found in one frame, with the frame's noise estimate."""

    node_id: int
    blobs: tuple[LedBlob, ...]
    noise_dn: float
    threshold_dn: float
    rejected: dict[str, int] = field(default_factory=dict)


def _noise_sigma(img: np.ndarray) -> float:
    """Robust per-pixel noise σ: MAD of horizontal neighbour differences / √2, worst channel.

    Differences cancel the smooth background; the median ignores the sparse LEDs.
    """
    sample = img[::4, : img.shape[1] // 2 * 2].astype(np.int16)
    diff = (sample[:, 1::2] - sample[:, 0::2]).reshape(-1, 3)
    mad = [np.median(np.abs(d - np.median(d))) for d in diff.T]
    return float(1.4826 * max(mad) / np.sqrt(2.0))


def classify_colour(flux_rgb: np.ndarray, dominance: float) -> LedColour | None:
    """The LED colour whose channel dominates ``flux_rgb`` by ``dominance``, else None."""
    flux = np.maximum(np.asarray(flux_rgb, dtype=float), 0.0)
    order = np.argsort(flux)[::-1]
    if flux[order[0]] <= 0 or flux[order[0]] < dominance * flux[order[1]]:
        return None
    return {0: LedColour.RED, 1: LedColour.GREEN, 2: LedColour.BLUE}[int(order[0])]


def detect_leds(image_rgb: np.ndarray, node_id: int = -1, config: DetectorConfig | None = None) -> FrameDetections:
    """Find LED blobs in an (H, W, 3) uint8 RGB image.

    Returns every blob that passes the threshold, area and shape tests; the colour may
    be None (then the blob cannot be part of a triplet).
    """
    cfg = config or DetectorConfig()
    if image_rgb.ndim != 3 or image_rgb.shape[2] != 3:
        raise DetectionError(f"expected an (H, W, 3) image, got shape {image_rgb.shape}")
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.tophat_px, cfg.tophat_px))
    tophat = cv2.morphologyEx(image_rgb, cv2.MORPH_TOPHAT, kernel)  # per channel, uint8 ≥ 0
    r, g, b = cv2.split(tophat)
    brightest = cv2.max(cv2.max(r, g), b).astype(np.float32)
    tophat = tophat.astype(np.float32)
    # The top-hat of pure noise sits a few σ above zero (pixel minus a local minimum),
    # so the threshold is taken above the top-hat's own median.
    noise = max(_noise_sigma(image_rgb), 0.5)
    baseline = float(np.median(brightest[::4, ::4]))
    threshold = max(cfg.min_threshold_dn, baseline + cfg.threshold_sigma * noise)
    mask = (brightest > threshold).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    # Peaks: local maxima of the smoothed brightness, for splitting merged LEDs.
    smooth = cv2.GaussianBlur(brightest, (0, 0), 1.0)
    k = 2 * cfg.peak_separation_px + 1
    local_max = (smooth >= cv2.dilate(smooth, np.ones((k, k), np.uint8))) & (smooth > threshold)
    saturated_any = cv2.max(cv2.max(image_rgb[:, :, 0], image_rgb[:, :, 1]), image_rgb[:, :, 2]) >= SATURATION_DN
    rejected = {"area": 0, "shape": 0, "peak": 0}
    blobs: list[LedBlob] = []
    for label in range(1, count):
        x0, y0, w, h, area = stats[label]
        if area < cfg.min_area_px:
            continue
        if area > cfg.max_area_px:
            rejected["area"] += 1
            continue
        sl = (slice(y0, y0 + h), slice(x0, x0 + w))
        in_blob = labels[sl] == label
        if area >= 8 and _elongation(in_blob, brightest[sl]) > cfg.max_elongation:
            rejected["shape"] += 1  # a line (the lit tether, an edge), not LEDs
            continue
        # Peaks = connected regions of local maxima (a plateau counts once).
        n_peaks, peak_labels = cv2.connectedComponents((local_max[sl] & in_blob).astype(np.uint8))
        peaks_u, peaks_v = [], []
        for m in range(1, n_peaks):
            pv, pu = np.nonzero(peak_labels == m)
            peaks_u.append(pu.mean())
            peaks_v.append(pv.mean())
        peaks_u, peaks_v = np.array(peaks_u), np.array(peaks_v)
        if len(peaks_u) > 1:
            values = smooth[sl][np.round(peaks_v).astype(int), np.round(peaks_u).astype(int)]
            keep = values >= 0.25 * values.max()
            peaks_u, peaks_v = peaks_u[keep], peaks_v[keep]
        parts = _split_by_peaks(in_blob, peaks_u, peaks_v)
        for part in parts:
            blob = _measure(part, sl, tophat, brightest, saturated_any, noise, threshold, cfg)
            if blob is None:
                rejected["peak"] += 1
                continue
            if blob == "shape":
                rejected["shape"] += 1
                continue
            blobs.append(blob)
    return FrameDetections(node_id, tuple(blobs), noise, threshold, rejected)


def _elongation(mask: np.ndarray, values: np.ndarray) -> float:
    """sqrt of the ratio of a blob's second-moment eigenvalues (1 = round)."""
    vv, uu = np.nonzero(mask)
    w = np.maximum(values[vv, uu].astype(float), 1e-6)
    cu, cv = np.average(uu, weights=w), np.average(vv, weights=w)
    cov = np.cov(np.stack([uu - cu, vv - cv]), aweights=w) + np.eye(2) * 1e-3
    eig = np.linalg.eigvalsh(cov)
    return float(np.sqrt(eig[1] / eig[0]))


def _split_by_peaks(in_blob: np.ndarray, peaks_u: np.ndarray, peaks_v: np.ndarray) -> list[np.ndarray]:
    """Split a component's mask among its peaks (nearest peak wins)."""
    if len(peaks_u) <= 1:
        return [in_blob]
    vv, uu = np.nonzero(in_blob)
    d2 = (uu[:, None] - peaks_u[None, :]) ** 2 + (vv[:, None] - peaks_v[None, :]) ** 2
    owner = np.argmin(d2, axis=1)
    parts = []
    for k in range(len(peaks_u)):
        part = np.zeros_like(in_blob)
        part[vv[owner == k], uu[owner == k]] = True
        parts.append(part)
    return parts


def _measure(part, sl, tophat, brightest, saturated_any, noise, threshold, cfg):  # type: ignore[no-untyped-def]
    """Centroid, noise, colour and shape of one blob; None if too faint, "shape" if a line."""
    vv, uu = np.nonzero(part)
    if len(uu) < cfg.min_area_px:
        return None
    weights = brightest[sl][vv, uu].astype(float) - 0.0
    peak = float(weights.max())
    if peak < max(cfg.min_peak_dn, threshold):
        return None
    weights = np.maximum(weights, 0.0)
    total = weights.sum()
    u = uu + sl[1].start
    v = vv + sl[0].start
    cu, cv = float((weights * u).sum() / total), float((weights * v).sum() / total)
    du, dv = u - cu, v - cv
    cov = np.array([[np.sum(weights * du * du), np.sum(weights * du * dv)],
                    [np.sum(weights * du * dv), np.sum(weights * dv * dv)]]) / total
    eig = np.linalg.eigvalsh(cov)
    if len(uu) >= 8 and eig[0] > 0 and np.sqrt(eig[1] / eig[0]) > cfg.max_elongation:
        return "shape"
    # Centroid variance: var(ū) = Σ (u_i − ū)² σ_i² / (Σ w)², σ_i² = σ_read² + w_i (shot,
    # unit gain in DN) — the standard weighted-centroid error propagation.
    pixel_var = noise**2 + weights
    var_u = float(np.sum(du * du * pixel_var) / total**2)
    var_v = float(np.sum(dv * dv * pixel_var) / total**2)
    sigma = float(np.sqrt(0.5 * (var_u + var_v) + cfg.model_sigma_px**2))
    flux = tophat[sl][vv, uu].sum(axis=0).astype(float)
    sat = bool(saturated_any[sl][vv, uu].any())
    if sat:
        # Clipped cores flatten the dominant channel; measure colour on unclipped pixels.
        ok = ~saturated_any[sl][vv, uu]
        if ok.sum() >= 3:
            flux = tophat[sl][vv[ok], uu[ok]].sum(axis=0).astype(float)
    colour = classify_colour(flux, cfg.colour_dominance)
    return LedBlob(np.array([cu, cv]), sigma, colour, flux, peak, int(len(uu)), sat)
