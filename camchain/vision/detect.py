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
from camchain.vision import blobs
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
        windows, owners = candidate_windows(image_rgb, _floor_dn(cfg, read_sigma), _context_px(cfg),
                                            SATURATION_FILL_PX, SATURATION_DN)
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


def _floor_dn(cfg: DetectorConfig, read_sigma: float) -> float:
    """A level no threshold of the frame is below: the threshold at zero signal (less
    0.1 %, for the float32 rounding of the threshold map)."""
    return 0.999 * max(cfg.min_threshold_dn, cfg.threshold_sigma * np.sqrt(2.0) * read_sigma)


def _context_px(cfg: DetectorConfig) -> int:
    """How far from a pixel the detector looks to decide it: the top-hat's opening (an
    erosion then a dilation), the clipped-core fill, the 0.8 px smoothing (OpenCV's
    7-tap kernel) and the local-maximum square."""
    return 2 * (cfg.tophat_px // 2) + SATURATION_FILL_PX // 2 + _SMOOTH_RADIUS_PX + cfg.peak_separation_px + 1


_SMOOTH_SIGMA_PX, _SMOOTH_RADIUS_PX = 0.8, 3  # OpenCV's float kernel: 2·⌈3.2⌉ + 1 = 7 taps


def _noise_sigma(level: np.ndarray, noise: tuple[float, float]) -> np.ndarray:
    """Chroma noise σ, DN, at these local levels (uint8): a difference of two channels,
    each with σ²(level) = σ_read² + g·level."""
    read_sigma, gain = noise
    return np.sqrt(2.0 * (read_sigma**2 + gain * level.astype(np.float32)))


def _filled_chromas(channels: tuple[np.ndarray, ...], brightest: np.ndarray) -> list[np.ndarray]:
    """The three chroma images, chroma_c = I_c − max(other channels) (≥ 0, uint8), with
    clipped cores filled.

    A clipped LED core is white (every channel at full scale), so its chroma is a ring
    round a hole. Fill each clipped pixel (brightest channel ≥ SATURATION_DN) from the
    strongest chroma ring around it, in that ring's colour only.
    """
    chromas = [
        cv2.subtract(channels[c], cv2.max(channels[(c + 1) % 3], channels[(c + 2) % 3]))
        for c in range(3)
    ]
    if cv2.minMaxLoc(brightest)[1] < SATURATION_DN:
        return chromas
    vv, uu = np.nonzero(brightest >= SATURATION_DN)
    ring = np.ones((SATURATION_FILL_PX, SATURATION_FILL_PX), np.uint8)
    dilated = np.stack([cv2.dilate(ch, ring)[vv, uu] for ch in chromas])
    own = [ch[vv, uu] for ch in chromas]
    winner = np.argmax(dilated, axis=0)
    for c in range(3):
        fill = winner == c
        chromas[c][vv[fill], uu[fill]] = np.maximum(own[c][fill], dilated[c][fill])
        chromas[(c + 1) % 3][vv[fill], uu[fill]] = 0
        chromas[(c + 2) % 3][vv[fill], uu[fill]] = 0
    return chromas


def _components(tophat: np.ndarray, level: np.ndarray, noise: tuple[float, float], cfg: DetectorConfig):  # type: ignore[no-untyped-def]
    """The pixels above the threshold map, max(min_threshold_dn, threshold_sigma·σ(level)),
    as 8-connected components: (labels, stats, (v, u) of the labels' corner, (vv, uu)
    of the pixels in raster order), or None when no pixel passes. The map is evaluated
    only where the top-hat clears its floor (`_floor_dn`)."""
    _, above = cv2.threshold(tophat, _floor_dn(cfg, noise[0]), 1, cv2.THRESH_BINARY)
    points = cv2.findNonZero(above)  # raster order
    if points is None:
        return None
    points = points.reshape(-1, 2)  # (u, v) rows
    uu, vv = points[:, 0], points[:, 1]
    threshold = np.maximum(cfg.min_threshold_dn, cfg.threshold_sigma * _noise_sigma(level[vv, uu], noise))
    keep = tophat[vv, uu].astype(np.float32) > threshold
    if not keep.any():
        return None
    uu, vv = uu[keep], vv[keep]
    v0, u0 = int(vv.min()), int(uu.min())
    mask = np.zeros((int(vv.max()) - v0 + 1, int(uu.max()) - u0 + 1), np.uint8)
    mask[vv - v0, uu - u0] = 1
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return labels, stats, (v0, u0), (vv, uu)


def _smoothed(tophat: np.ndarray, box: tuple[slice, slice], cfg: DetectorConfig) -> tuple[np.ndarray, np.ndarray]:
    """(smoothed top-hat, its local maxima) over ``box`` of the window: a Gaussian of
    σ 0.8 px, and the pixels no lower than any within ``peak_separation_px``. Computed
    on the box grown by the filters' reach, so inside the box they are what they are
    on the whole window."""
    pad = _SMOOTH_RADIUS_PX + cfg.peak_separation_px
    v0, u0 = max(box[0].start - pad, 0), max(box[1].start - pad, 0)
    grown = tophat[v0 : box[0].stop + pad, u0 : box[1].stop + pad].astype(np.float32)
    smooth = cv2.GaussianBlur(grown, (0, 0), _SMOOTH_SIGMA_PX)
    k = 2 * cfg.peak_separation_px + 1
    local_max = smooth >= cv2.dilate(smooth, np.ones((k, k), np.uint8))
    inner = (slice(box[0].start - v0, box[0].stop - v0), slice(box[1].start - u0, box[1].stop - u0))
    return smooth[inner], local_max[inner]


def _detect_window(image_rgb, origin, owner, noise, cfg, rejected):  # type: ignore[no-untyped-def]
    """The blobs of one window of the frame, each with its sort key (colour, first
    pixel's v and u, part), as (key, LedBlob); counts rejections into ``rejected``.

    ``origin``: (v, u) of the window's corner in the frame. ``owner``: (coarse label
    map, label) — only components whose first pixel lies in a cell of that label are
    this window's (the rest belong to another window, or lie in its margin); None keeps
    every component.
    """
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.tophat_px, cfg.tophat_px))
    channels = tuple(cv2.extractChannel(image_rgb, c) for c in range(3))
    brightest = cv2.max(cv2.max(channels[0], channels[1]), channels[2])
    # Local level for the shot-noise term: the brightest channel's local opening.
    level = cv2.morphologyEx(brightest, cv2.MORPH_OPEN, kernel)
    chromas = _filled_chromas(channels, brightest)
    raw: list[np.ndarray] = []  # the raw top-hat, for the flux of the blobs found: on demand

    def raw_tophat() -> np.ndarray:
        if not raw:
            raw.append(cv2.morphologyEx(image_rgb, cv2.MORPH_TOPHAT, kernel))
        return raw[0]

    found = []
    for c, colour in enumerate(COLOURS):
        tophat = cv2.morphologyEx(chromas[c], cv2.MORPH_TOPHAT, kernel)
        parts = _components(tophat, level, noise, cfg)
        if parts is not None:
            images = (tophat, level, brightest, raw_tophat)
            found += _colour_blobs(c, parts, images, origin, owner, noise, cfg, rejected)
    return found


def _colour_blobs(c, parts, images, origin, owner, noise, cfg, rejected):  # type: ignore[no-untyped-def]
    """(key, LedBlob) of the components of chroma channel ``c`` that this window owns
    and that pass the area and shape tests; counts the rejections."""
    labels, stats, (lv, lu), (vv, uu) = parts
    tophat, level, brightest, raw_tophat = images
    label = labels[vv - lv, uu - lu]
    order, starts = blobs.segments(label)
    vv, uu, label = vv[order], uu[order], label[order]
    area = np.diff(np.r_[starts, len(vv)])
    first_v, first_u = vv[starts] + origin[0], uu[starts] + origin[1]  # raster-first pixel
    keep = area >= cfg.min_area_px
    if owner is not None:
        keep &= owner[0][first_v // CELL_PX, first_u // CELL_PX] == owner[1]
    large = keep & (area > cfg.max_area_px)
    weights = tophat[vv, uu].astype(float)
    line = keep & ~large & (area >= 8) & (blobs.elongation(vv, uu, weights, starts) > cfg.max_elongation)
    rejected["area"] += int(large.sum())
    rejected["shape"] += int(line.sum())
    keep &= ~large & ~line
    if not keep.any():
        return []
    pixels = np.repeat(keep, area)
    box = (slice(int(vv[pixels].min()), int(vv[pixels].max()) + 1), slice(int(uu[pixels].min()), int(uu[pixels].max()) + 1))
    smooth, local_max = _smoothed(tophat, box, cfg)
    at_peak = np.zeros(len(vv), int)
    at_peak[pixels] = local_max[vv[pixels] - box[0].start, uu[pixels] - box[1].start]
    peaks_per = np.add.reduceat(at_peak, starts)
    sigma = _noise_sigma(level[vv, uu], noise)
    clipped = brightest[vv, uu] >= SATURATION_DN
    raw = raw_tophat()[vv, uu]
    whole = keep & (peaks_per <= 1)  # one peak (or none inside): the component is one LED
    found = []
    if whole.any():
        selected = np.repeat(whole, area)
        measured = blobs.measure(vv[selected] + origin[0], uu[selected] + origin[1], weights[selected],
                                 sigma[selected], raw[selected], clipped[selected],
                                 np.r_[0, np.cumsum(area[whole])[:-1]], cfg.model_sigma_px, cfg.size_sigma_px)
        keys = [(c, int(v), int(u), 0) for v, u in zip(first_v[whole], first_u[whole])]
        found += zip(keys, _led_blobs(measured, COLOURS[c]))
    for k in np.flatnonzero(keep & ~whole):  # several local maxima: split at real dips
        x0, y0, w, h, _ = stats[label[starts[k]]]
        in_blob = labels[y0 : y0 + h, x0 : x0 + w] == label[starts[k]]
        sl = (slice(y0 + lv, y0 + lv + h), slice(x0 + lu, x0 + lu + w))
        inner = (slice(sl[0].start - box[0].start, sl[0].stop - box[0].start),
                 slice(sl[1].start - box[1].start, sl[1].stop - box[1].start))
        peaks = blobs.significant_peaks(local_max[inner] & in_blob, smooth[inner], _noise_sigma(level[sl], noise),
                                        cfg.min_dip_sigma)
        if len(peaks) > 1:
            rejected["split"] += 1
        segment = slice(starts[k], starts[k] + area[k])
        part_of = _part_of(in_blob, peaks, vv[segment] - sl[0].start, uu[segment] - sl[1].start)
        for part_index in range(max(len(peaks), 1)):
            mine = np.flatnonzero(part_of == part_index) + starts[k]
            if len(mine) < cfg.min_area_px:
                continue
            stats_part = blobs.measure(vv[mine] + origin[0], uu[mine] + origin[1], weights[mine], sigma[mine],
                                       raw[mine], clipped[mine], np.zeros(1, int), cfg.model_sigma_px, cfg.size_sigma_px)
            found.append(((c, int(first_v[k]), int(first_u[k]), part_index), _led_blobs(stats_part, COLOURS[c])[0]))
    return found


def _part_of(in_blob: np.ndarray, peaks: list[tuple[float, float]], vv: np.ndarray, uu: np.ndarray) -> np.ndarray:
    """Which part of `blobs.split_by_peaks` each pixel (vv, uu) of the component's box falls in."""
    index = np.zeros(in_blob.shape, int)
    for k, part in enumerate(blobs.split_by_peaks(in_blob, peaks)):
        index[part] = k
    return index[vv, uu]


def _led_blobs(measured, colour: LedColour) -> list[LedBlob]:  # type: ignore[no-untyped-def]
    """LedBlobs from `blobs.measure`'s arrays."""
    uv, sigma, flux, peak, area, saturated = measured
    return [LedBlob(uv[k].copy(), float(sigma[k]), colour, flux[k].copy(), float(peak[k]), int(area[k]), bool(saturated[k]))
            for k in range(len(sigma))]
