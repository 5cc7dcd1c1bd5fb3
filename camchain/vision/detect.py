"""LED detection on a node camera's pixels: blobs, sub-pixel centroids, colours.

The LEDs are pure primaries (camchain.spec), so we detect them in *chroma* images,
one per primary: chroma_c = I_c − max(other channels). A grey node body, the yellow
tether (R ≈ G) and white glare have no chroma in any channel, so the lamp-lit scene
that dwarfs a far LED in brightness vanishes here; what remains of the veiling light is
smooth and a white top-hat removes it. Then, per colour: a threshold relative to the
local noise (shot noise grows with the background level, so the noise model σ²(level)
is fitted on the frame itself), connected components, a split of components that hold
several significant peaks (LEDs of one colour merge at range in turbid water),
intensity-weighted centroids and their noise. Grouping into triplets and identities is
in `camchain.vision.triplets`.

All of that runs only in windows round the pixels that could pass the threshold
(`camchain.vision.roi`), with the noise model read off histograms: the same blobs as
the whole-frame computation (``DetectorConfig(roi=False)``, kept as the reference the
tests and benchmarks compare against) at a fraction of its cost.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import cv2
import numpy as np

from camchain.errors import ConfigError, DetectionError
from camchain.spec import LedColour
from camchain.vision.roi import CELL_PX, candidate_windows, fit_noise_model_histogram, photon_transfer_fit

log = logging.getLogger(__name__)

SATURATION_DN = 250  # a pixel at or above this is treated as clipped
SATURATION_FILL_PX = 9  # clipped LED cores up to ~4 px in radius are filled (see detect_leds)
COLOURS = (LedColour.RED, LedColour.GREEN, LedColour.BLUE)  # chroma channel order


@dataclass(frozen=True)
class DetectorConfig:
    """Detection parameters.

    tophat_px : side of the square structuring element of the chroma top-hat; must
        exceed the LED blob diameter at the closest range
    threshold_sigma : threshold in units of the local chroma noise σ
    min_threshold_dn : absolute floor of the threshold, DN of chroma
    max_area_px : larger components are not LEDs
    max_elongation : ratio of second-moment axes above which a blob is a line
    min_dip_sigma : two peaks of one component are two LEDs only if the brightness
        between them dips by this many σ below the lower peak
    model_sigma_px : centroid error floor (pixel sampling), in quadrature
    size_sigma_px : a further floor per pixel of blob area: large (near, clipped,
        haloed) blobs are biased by asymmetric surroundings — measured on rendered
        frames: ≈ 0.2 px rms per axis for 50–70 px blobs, 0.04 px for 5–15 px ones
    roi : work only in windows round candidate pixels (same blobs); False runs every
        step on the whole frame, the reference
    """

    tophat_px: int = 31
    threshold_sigma: float = 7.0
    min_threshold_dn: float = 10.0
    max_area_px: int = 1500
    min_area_px: int = 3
    max_elongation: float = 3.5
    min_dip_sigma: float = 4.0
    model_sigma_px: float = 0.05
    size_sigma_px: float = 0.0035
    peak_separation_px: int = 2
    roi: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.roi, bool):
            raise ConfigError(f"DetectorConfig.roi must be True or False, got {self.roi!r}")
        for name in ("tophat_px", "max_area_px", "min_area_px", "peak_separation_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ConfigError(f"DetectorConfig.{name} must be a whole number >= 0, got {value!r}")
        if self.tophat_px < 1 or self.min_area_px > self.max_area_px:
            raise ConfigError(f"DetectorConfig: need tophat_px >= 1 and min_area_px <= max_area_px, got "
                              f"{self.tophat_px}, {self.min_area_px}..{self.max_area_px}")
        for name in ("threshold_sigma", "min_threshold_dn", "max_elongation", "min_dip_sigma",
                     "model_sigma_px", "size_sigma_px"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.number)) or not np.isfinite(value) or value < 0:
                raise ConfigError(f"DetectorConfig.{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class LedBlob:
    """One detected LED image.

    uv_px : (2,) intensity-weighted centroid, pixels (u right, v down)
    sigma_px : estimated 1-σ centroid noise per axis, pixels
    colour : the chroma channel it was found in
    flux_rgb : (3,) background-subtracted raw flux per channel over the blob, DN·px
    peak_dn : highest chroma value above the background, DN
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
    """All LED blobs found in one frame, with the frame's noise model."""

    node_id: int
    blobs: tuple[LedBlob, ...]
    noise_dn: float  # read-noise σ (the fitted noise model at zero signal)
    threshold_dn: float  # threshold at zero signal
    rejected: dict[str, int] = field(default_factory=dict)
    shot_gain_dn: float = 0.0  # fitted σ² = noise_dn² + shot_gain_dn · level


def fit_noise_model(image_rgb: np.ndarray, bins: int = 12) -> tuple[float, float]:
    """Fit σ²(level) = σ_read² + g·level on the frame's own pixels (photon transfer).

    Horizontal neighbour differences cancel smooth structure; per level bin the
    median absolute difference gives σ robustly (sparse LEDs and edges are outliers).
    Returns (σ_read in DN, g in DN). The reference computation: the detector reads the
    same statistics off histograms (`camchain.vision.roi.fit_noise_model_histogram`).
    """
    img = image_rgb[::4, : image_rgb.shape[1] // 2 * 2].astype(np.float32)
    level = 0.5 * (img[:, 1::2] + img[:, 0::2]).reshape(-1)
    diff = (img[:, 1::2] - img[:, 0::2]).reshape(-1)
    if level.size == 0:  # an image one pixel wide has no neighbour pairs: the floor
        return 0.5, 0.0
    edges = np.quantile(level, np.linspace(0.0, 1.0, bins + 1))
    xs, ys, ws = [], [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (level >= lo) & (level <= hi)
        if sel.sum() < 100:
            continue
        d = diff[sel]
        sigma = 1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0)
        xs.append(float(np.median(level[sel])))
        ys.append(sigma**2)
        ws.append(float(sel.sum()))
    return photon_transfer_fit(xs, ys, ws)


def detect_leds(image_rgb: np.ndarray, node_id: int = -1, config: DetectorConfig | None = None) -> FrameDetections:
    """Find LED blobs in an (H, W, 3) uint8 RGB image (any strides; H, W >= 1).

    An image of another type, shape or dtype, or an empty one, raises `DetectionError`.
    Blobs come in chroma-channel order (R, G, B), then in raster order of their
    connected component's first pixel, then in split order.
    """
    cfg = config or DetectorConfig()
    if not isinstance(image_rgb, np.ndarray):
        raise DetectionError(f"expected an (H, W, 3) uint8 image array, got {type(image_rgb).__name__}")
    if image_rgb.ndim != 3 or image_rgb.shape[2] != 3 or image_rgb.dtype != np.uint8:
        raise DetectionError(f"expected an (H, W, 3) uint8 image, got {image_rgb.shape} {image_rgb.dtype}")
    if image_rgb.size == 0:
        raise DetectionError(f"empty image {image_rgb.shape}")
    noise = (fit_noise_model_histogram(image_rgb) if cfg.roi else None) or fit_noise_model(image_rgb)
    read_sigma, gain = noise
    height, width = image_rgb.shape[:2]
    rejected = {"area": 0, "shape": 0, "split": 0}
    found: list[tuple[tuple[int, int, int, int], LedBlob]] = []
    if cfg.roi:
        # The threshold map is never below its value at zero level (float32 rounding
        # aside: 0.1 % below it is still a superset of the detector's pixels).
        floor_dn = 0.999 * max(cfg.min_threshold_dn, cfg.threshold_sigma * np.sqrt(2.0) * read_sigma)
        windows, owners = candidate_windows(image_rgb, floor_dn, _context_px(cfg), SATURATION_FILL_PX, SATURATION_DN)
    else:
        windows, owners = [(0, height, 0, width)], None
    for index, (y0, y1, x0, x1) in enumerate(windows):
        owner = None if owners is None else (owners, index + 1)
        found += _detect_window(image_rgb[y0:y1, x0:x1], (y0, x0), owner, noise, cfg, rejected)
    found.sort(key=lambda item: item[0])
    return FrameDetections(
        node_id, tuple(blob for _, blob in found), read_sigma,
        float(cfg.threshold_sigma * np.sqrt(2.0) * read_sigma), rejected, gain,
    )


def _context_px(cfg: DetectorConfig) -> int:
    """How far from a pixel the detector looks to decide it: the top-hat's opening (an
    erosion then a dilation), the clipped-core fill, the 0.8 px smoothing (OpenCV's
    7-tap kernel) and the local-maximum square."""
    return 2 * (cfg.tophat_px // 2) + SATURATION_FILL_PX // 2 + 3 + cfg.peak_separation_px + 1


def _filled_chromas(channels: tuple[np.ndarray, ...], saturated: np.ndarray) -> list[np.ndarray]:
    """The three chroma images, chroma_c = I_c − max(other channels) (≥ 0), clipped cores filled.

    A clipped LED core is white (every channel at full scale), so its chroma is a ring
    round a hole. Fill each clipped pixel from the strongest chroma ring around it, in
    that ring's colour only.
    """
    chromas = [
        cv2.subtract(channels[c], cv2.max(channels[(c + 1) % 3], channels[(c + 2) % 3]))
        for c in range(3)
    ]
    if saturated.any():
        ring = np.ones((SATURATION_FILL_PX, SATURATION_FILL_PX), np.uint8)
        dilated = np.stack([cv2.dilate(ch, ring) for ch in chromas])
        winner = np.argmax(dilated, axis=0)
        for c in range(3):
            fill = saturated & (winner == c)
            chromas[c] = np.where(fill, np.maximum(chromas[c], dilated[c]), chromas[c])
            chromas[(c + 1) % 3] = np.where(fill, 0, chromas[(c + 1) % 3]).astype(np.uint8)
            chromas[(c + 2) % 3] = np.where(fill, 0, chromas[(c + 2) % 3]).astype(np.uint8)
    return chromas


def _detect_window(image_rgb, origin, owner, noise, cfg, rejected):  # type: ignore[no-untyped-def]
    """The blobs of one window of the frame, each with its sort key (colour, first
    pixel's v and u, part), as (key, LedBlob); counts rejections into ``rejected``.

    ``origin``: (v, u) of the window's corner in the frame. ``owner``: (coarse label
    map, label) — only components whose first pixel lies in a cell of that label are
    this window's (the rest belong to another window, or lie in its margin); None keeps
    every component.
    """
    read_sigma, gain = noise
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.tophat_px, cfg.tophat_px))
    channels = (cv2.extractChannel(image_rgb, 0), cv2.extractChannel(image_rgb, 1), cv2.extractChannel(image_rgb, 2))
    brightest = cv2.max(cv2.max(channels[0], channels[1]), channels[2])
    # Local level for the shot-noise term: the brightest channel's local opening.
    level = cv2.morphologyEx(brightest, cv2.MORPH_OPEN, kernel).astype(np.float32)
    # Chroma noise: a difference of two channels, each with σ²(level).
    sigma_map = np.sqrt(2.0 * (read_sigma**2 + gain * level))
    threshold_map = np.maximum(cfg.min_threshold_dn, cfg.threshold_sigma * sigma_map)
    raw_tophat = None  # only for the flux of the blobs found: computed on demand
    saturated = brightest >= SATURATION_DN
    chromas = _filled_chromas(channels, saturated)
    k = 2 * cfg.peak_separation_px + 1
    found = []
    for c, colour in enumerate(COLOURS):
        chroma = cv2.morphologyEx(chromas[c], cv2.MORPH_TOPHAT, kernel).astype(np.float32)
        mask = (chroma > threshold_map).astype(np.uint8)
        if not mask.any():
            continue
        count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        smooth = cv2.GaussianBlur(chroma, (0, 0), 0.8)
        local_max = (smooth >= cv2.dilate(smooth, np.ones((k, k), np.uint8))) & (mask > 0)
        for label in range(1, count):
            x0, y0, w, h, area = stats[label]
            first_u = x0 + int(np.argmax(labels[y0, x0 : x0 + w] == label))
            first = (y0 + origin[0], first_u + origin[1])
            if owner is not None and owner[0][first[0] // CELL_PX, first[1] // CELL_PX] != owner[1]:
                continue
            if area < cfg.min_area_px:
                continue
            if area > cfg.max_area_px:
                rejected["area"] += 1
                continue
            sl = (slice(y0, y0 + h), slice(x0, x0 + w))
            in_blob = labels[sl] == label
            if area >= 8 and _elongation(in_blob, chroma[sl]) > cfg.max_elongation:
                rejected["shape"] += 1
                continue
            peaks = _significant_peaks(local_max[sl] & in_blob, smooth[sl], sigma_map[sl], cfg.min_dip_sigma)
            if len(peaks) > 1:
                rejected["split"] += 1
            if raw_tophat is None:
                raw_tophat = cv2.morphologyEx(image_rgb, cv2.MORPH_TOPHAT, kernel).astype(np.float32)
            for part_index, part in enumerate(_split_by_peaks(in_blob, peaks)):
                blob = _measure(part, sl, origin, chroma, raw_tophat, saturated, sigma_map, colour, cfg)
                if blob is not None:
                    found.append(((c, first[0], first[1], part_index), blob))
    return found


def _elongation(mask: np.ndarray, values: np.ndarray) -> float:
    """sqrt of the ratio of a blob's second-moment eigenvalues (1 = round)."""
    vv, uu = np.nonzero(mask)
    w = np.maximum(values[vv, uu].astype(float), 1e-6)
    cu, cv = np.average(uu, weights=w), np.average(vv, weights=w)
    cov = np.cov(np.stack([uu - cu, vv - cv]), aweights=w) + np.eye(2) * 1e-3
    eig = np.linalg.eigvalsh(cov)
    return float(np.sqrt(eig[1] / eig[0]))


def _significant_peaks(
    local_max: np.ndarray, smooth: np.ndarray, sigma: np.ndarray, min_dip_sigma: float
) -> list[tuple[float, float]]:
    """Peaks (u, v) of one component that are separated by a real dip.

    Plateaus count once (connected regions of local maxima). Peaks are taken brightest
    first; a weaker peak joins the set only if, on the straight line to every peak
    already kept, the smoothed brightness falls ``min_dip_sigma``·σ below it.
    """
    n, lab = cv2.connectedComponents(local_max.astype(np.uint8))
    cands = []
    for m in range(1, n):
        pv, pu = np.nonzero(lab == m)
        u, v = float(pu.mean()), float(pv.mean())
        cands.append((float(smooth[int(round(v)), int(round(u))]), u, v))
    cands.sort(reverse=True)
    kept: list[tuple[float, float, float]] = []
    for value, u, v in cands:
        ok = True
        for _, ku, kv in kept:
            t = np.linspace(0.0, 1.0, 12)
            su = np.round(u + t * (ku - u)).astype(int)
            sv = np.round(v + t * (kv - v)).astype(int)
            dip = value - smooth[sv, su].min()
            if dip < min_dip_sigma * float(sigma[int(round(v)), int(round(u))]):
                ok = False
                break
        if ok:
            kept.append((value, u, v))
    return [(u, v) for _, u, v in kept]


def _split_by_peaks(in_blob: np.ndarray, peaks: list[tuple[float, float]]) -> list[np.ndarray]:
    """Split a component's mask among its peaks (nearest peak wins)."""
    if len(peaks) <= 1:
        return [in_blob]
    vv, uu = np.nonzero(in_blob)
    pu = np.array([p[0] for p in peaks])
    pv = np.array([p[1] for p in peaks])
    owner = np.argmin((uu[:, None] - pu[None, :]) ** 2 + (vv[:, None] - pv[None, :]) ** 2, axis=1)
    parts = []
    for k in range(len(peaks)):
        part = np.zeros_like(in_blob)
        part[vv[owner == k], uu[owner == k]] = True
        parts.append(part)
    return parts


def _measure(part, sl, origin, chroma, raw_tophat, saturated, sigma_map, colour, cfg):  # type: ignore[no-untyped-def]
    """Centroid, noise and flux of one blob (``sl``: its box in the window whose corner
    is at ``origin`` (v, u) in the frame), or None if too small."""
    vv, uu = np.nonzero(part)
    if len(uu) < cfg.min_area_px:
        return None
    weights = np.maximum(chroma[sl][vv, uu].astype(float), 0.0)
    total = weights.sum()
    if total <= 0:
        return None
    u = uu + (sl[1].start + origin[1])
    v = vv + (sl[0].start + origin[0])
    cu, cv = float((weights * u).sum() / total), float((weights * v).sum() / total)
    du, dv = u - cu, v - cv
    # var(ū) = Σ (u_i − ū)² σ_i² / (Σ w)²: weighted-centroid error propagation, with the
    # chroma noise σ_i of each pixel from the frame's noise model plus its own shot noise.
    pixel_var = sigma_map[sl][vv, uu].astype(float) ** 2 + weights
    var_u = float(np.sum(du * du * pixel_var) / total**2)
    var_v = float(np.sum(dv * dv * pixel_var) / total**2)
    floor2 = cfg.model_sigma_px**2 + (cfg.size_sigma_px * len(uu)) ** 2
    sigma = float(np.sqrt(0.5 * (var_u + var_v) + floor2))
    flux = raw_tophat[sl][vv, uu].sum(axis=0).astype(float)
    sat = bool(saturated[sl][vv, uu].any())
    return LedBlob(np.array([cu, cv]), sigma, colour, flux, float(weights.max()), int(len(uu)), sat)
