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
import threading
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
#: Why a component is not a blob (`FrameDetections.rejected`): too large, a line, a failed split, impure colour.
REJECTIONS = ("area", "shape", "split", "purity")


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
    min_purity : an unclipped blob's colour purity — its chroma over the brightest
        channel, each the largest in the 3×3 round its centroid — must reach this. An
        LED is narrowband (0.7–0.95 on rendered frames); a bright broadband surface (the
        lit yellow sheath at 1640×1232) leaves chroma noise bumps of purity 0.06–0.3
        that pass the top-hat threshold. 0 turns the test off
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
    min_purity: float = 0.4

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
        if not isinstance(self.min_purity, (int, float, np.number)) or not 0 <= self.min_purity < 1:
            raise ConfigError(f"DetectorConfig.min_purity must be in [0, 1), got {self.min_purity!r}")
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
    if cfg.roi:  # the frame's planes in this thread's buffers: a fresh 640×480 plane costs page faults
        channels = cv2.split(image_rgb, [_SCRATCH.plane(k, (height, width)) for k in range(3)])
        brightest = cv2.max(cv2.max(channels[0], channels[1], dst=_SCRATCH.plane(3, (height, width))), channels[2],
                            dst=_SCRATCH.plane(3, (height, width)))
        chromas = _filled_chromas(channels, brightest, [_SCRATCH.plane(k, (height, width)) for k in (4, 5, 6)],
                                  _SCRATCH.plane(7, (height, width)))
    else:
        channels = tuple(cv2.extractChannel(image_rgb, c) for c in range(3))
        brightest = cv2.max(cv2.max(channels[0], channels[1]), channels[2])
        chromas = _filled_chromas(channels, brightest)
    rejected = dict.fromkeys(REJECTIONS, 0)
    found: list[tuple[tuple[int, int, int, int], LedBlob]] = []
    if cfg.roi:
        windows, owners = candidate_windows(chromas, _floor_dn(cfg, read_sigma), _context_px(cfg),
                                            _SCRATCH.plane(7, (height, width)))
    else:
        windows, owners = [(0, height, 0, width)], None
    for index, (y0, y1, x0, x1) in enumerate(windows):
        crop = (slice(y0, y1), slice(x0, x1))
        owner = None if owners is None else (owners, index + 1)
        found += _detect_window([ch[crop] for ch in chromas], brightest[crop], image_rgb[crop], (y0, x0), owner,
                                noise, cfg, rejected, tight=cfg.roi)
    found.sort(key=lambda item: item[0])
    return FrameDetections(
        node_id, tuple(blob for _, blob in found), read_sigma,
        float(cfg.threshold_sigma * np.sqrt(2.0) * read_sigma), rejected, gain,
    )


class _Planes(threading.local):
    """Reusable uint8 planes, per thread: (H, W) arrays by slot, replaced when the frame
    size changes. Only `detect_leds` writes them, and nothing it returns refers to them."""

    def __init__(self) -> None:
        self.planes: dict[int, np.ndarray] = {}

    def plane(self, slot: int, shape: tuple[int, int]) -> np.ndarray:
        plane = self.planes.get(slot)
        if plane is None or plane.shape != shape:
            plane = self.planes[slot] = np.empty(shape, np.uint8)
        return plane


_SCRATCH = _Planes()


def _floor_dn(cfg: DetectorConfig, read_sigma: float) -> float:
    """A level no threshold of the frame is below: the threshold at zero signal (less
    0.1 %, for the float32 rounding of the threshold map)."""
    return 0.999 * max(cfg.min_threshold_dn, cfg.threshold_sigma * np.sqrt(2.0) * read_sigma)


def _context_px(cfg: DetectorConfig) -> int:
    """How far from a pixel the detector looks (after the clipped-core fill) to decide
    it: the top-hat's opening (an erosion then a dilation), the 0.8 px smoothing
    (OpenCV's 7-tap kernel) and the local-maximum square."""
    return 2 * (cfg.tophat_px // 2) + blobs.SMOOTH_RADIUS_PX + cfg.peak_separation_px + 1


def _noise_sigma(level: np.ndarray, noise: tuple[float, float]) -> np.ndarray:
    """Chroma noise σ, DN, at these local levels (uint8): a difference of two channels,
    each with σ²(level) = σ_read² + g·level."""
    read_sigma, gain = noise
    return np.sqrt(2.0 * (read_sigma**2 + gain * level.astype(np.float32)))


def _filled_chromas(channels: tuple[np.ndarray, ...], brightest: np.ndarray, out: list[np.ndarray] | None = None,
                    work: np.ndarray | None = None) -> list[np.ndarray]:
    """The three chroma images, chroma_c = I_c − max(other channels) (≥ 0, uint8), with
    clipped cores filled; into ``out`` (three planes of the channels' shape, with one
    more, ``work``, as scratch) when given.

    A clipped LED core is white (every channel at full scale), so its chroma is a ring
    round a hole. Fill each clipped pixel (brightest channel ≥ SATURATION_DN) from the
    strongest chroma ring around it, in that ring's colour only.
    """
    if out is None:
        chromas = [cv2.subtract(channels[c], cv2.max(channels[(c + 1) % 3], channels[(c + 2) % 3])) for c in range(3)]
    else:
        chromas = [cv2.subtract(channels[c], cv2.max(channels[(c + 1) % 3], channels[(c + 2) % 3], dst=work),
                                dst=out[c]) for c in range(3)]
    _, clipped = cv2.threshold(brightest, SATURATION_DN - 1, 1, cv2.THRESH_BINARY, dst=work)
    x, y, w, h = cv2.boundingRect(clipped)  # of the clipped pixels
    if w == 0:
        return chromas
    reach = SATURATION_FILL_PX // 2
    box = (slice(max(y - reach, 0), y + h + reach), slice(max(x - reach, 0), x + w + reach))
    ring = np.ones((SATURATION_FILL_PX, SATURATION_FILL_PX), np.uint8)
    dilated = [cv2.dilate(ch[box], ring) for ch in chromas]  # ≥ the pixel's own chroma
    strongest = cv2.max(cv2.max(dilated[0], dilated[1]), dilated[2])
    # The ring's colour: the first channel that reaches the strongest (np.argmax's tie rule).
    wins = [cv2.compare(d, strongest, cv2.CMP_EQ) for d in dilated]
    wins[1] = cv2.bitwise_and(wins[1], cv2.bitwise_not(wins[0]))
    wins[2] = cv2.bitwise_not(cv2.bitwise_or(wins[0], wins[1]))
    # chroma = (chroma outside the clipped pixels) | (the fill inside): bitwise on 0/255 masks,
    # the values of np.copyto(..., where=clipped) without its slow masked copy.
    _, inside = cv2.threshold(brightest[box], SATURATION_DN - 1, 255, cv2.THRESH_BINARY)
    outside = cv2.bitwise_not(inside)
    for c in range(3):
        fill = cv2.bitwise_and(dilated[c], cv2.bitwise_and(wins[c], inside))
        chromas[c][box] = cv2.bitwise_or(cv2.bitwise_and(chromas[c][box], outside), fill)
    return chromas


def _detect_window(chromas, brightest, image_rgb, origin, owner, noise, cfg, rejected, tight=True):  # type: ignore[no-untyped-def]
    """The blobs of one window of the frame (its filled chromas, brightest channel and
    pixels), each with its sort key (colour, first pixel's v and u, part), as
    (key, LedBlob); counts rejections into ``rejected``.

    ``origin``: (v, u) of the window's corner in the frame. ``owner``: (coarse label
    map, label) — only components whose first pixel lies in a cell of that label are
    this window's (the rest belong to another window, or lie in its margin); None keeps
    every component. ``tight``: each colour's top-hat only round that colour's candidate
    pixels (`_tophat_near_candidates`, the same values where they are read); False takes
    it of the whole window (the reference).
    """
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.tophat_px, cfg.tophat_px))
    if tight:
        tophats, points = zip(*(_tophat_near_candidates(chroma, kernel, noise[0], cfg) for chroma in chromas))
    else:
        tophats = [cv2.morphologyEx(chroma, cv2.MORPH_TOPHAT, kernel) for chroma in chromas]
        points = [_floor_points(tophat, cfg, noise[0]) for tophat in tophats]
    present = [p for p in points if p is not None]
    if not present:
        return []
    # Local level for the shot-noise term: the brightest channel's local opening.
    level = _morph_on(brightest, _bounding_box(np.concatenate([p[0] for p in present]),
                                               np.concatenate([p[1] for p in present])), cv2.MORPH_OPEN, cfg)
    components = [None if p is None else _components(tophats[c], p, level, noise, cfg) for c, p in enumerate(points)]
    if all(comp is None for comp in components):
        return []
    pixels = blobs.WindowPixels.gather(components, tophats)
    keep = pixels.first_pixels_kept(origin, owner, cfg.min_area_px, CELL_PX)
    large = keep & (pixels.area > cfg.max_area_px)
    line = keep & ~large & (pixels.area >= 8) & (pixels.elongation() > cfg.max_elongation)
    rejected["area"] += int(large.sum())
    rejected["shape"] += int(line.sum())
    keep &= ~large & ~line
    if not keep.any():
        return []
    vv, uu = pixels.vv, pixels.uu
    sigma = _noise_sigma(level[0][vv - level[1][0], uu - level[1][1]], noise)
    kept = np.repeat(keep, pixels.area)
    raw_tophat, (rv, ru) = _morph_on(image_rgb, _bounding_box(vv[kept], uu[kept]), cv2.MORPH_TOPHAT, cfg)
    raw = np.zeros((len(vv), 3), np.uint8)  # only the kept components' pixels are read
    raw[kept] = raw_tophat[vv[kept] - rv, uu[kept] - ru]
    measured = blobs.measure_window(pixels, keep, tophats, sigma, raw, brightest[vv, uu] >= SATURATION_DN,
                                    (level, lambda lv: _noise_sigma(lv, noise)), origin, cfg, rejected)
    found = [(key, LedBlob(uv, sigma_px, COLOURS[key[0]], flux, peak, area, sat))
             for key, (uv, sigma_px, flux, peak, area, sat) in measured]
    pure = [item for item in found if item[1].saturated or _purity(chromas, brightest, origin, item[1]) >= cfg.min_purity]
    rejected["purity"] += len(found) - len(pure)
    return pure


def _purity(chromas, brightest: np.ndarray, origin: tuple[int, int], blob: LedBlob) -> float:  # type: ignore[no-untyped-def]
    """The blob's colour purity in its window: its chroma over the brightest channel,
    each the largest in the 3×3 round its centroid."""
    u, v = int(round(blob.uv_px[0])) - origin[1], int(round(blob.uv_px[1])) - origin[0]
    box = (slice(max(v - 1, 0), v + 2), slice(max(u - 1, 0), u + 2))
    top = int(brightest[box].max(initial=0))
    return float(chromas[blob.colour.channel][box].max(initial=0)) / top if top else 0.0


def _tophat_near_candidates(chroma: np.ndarray, kernel: np.ndarray, read_sigma: float, cfg: DetectorConfig):  # type: ignore[no-untyped-def]
    """The window's top-hat of ``chroma`` over the bounding box of its candidate pixels
    (chroma above `_floor_dn`) grown by `_context_px`, zero elsewhere, and what
    `_floor_points` finds in it: (tophat, (vv, uu) or None).

    The top-hat never exceeds the chroma, so every pixel above the floor is a
    candidate: the floor points are the candidates (in raster order) whose top-hat
    clears it, and everything read round them (smoothing, peak search: within
    `_context_px` less the opening's reach) is inside the box, where the box's top-hat
    is the window's, the opening's reach (2·(tophat_px // 2)) being inside the margin."""
    floor = _floor_dn(cfg, read_sigma)
    _, above = cv2.threshold(chroma, floor, 1, cv2.THRESH_BINARY)
    found = cv2.findNonZero(above)
    if found is None:
        return np.zeros_like(chroma), None
    found = found.reshape(-1, 2)  # (u, v) rows
    uu, vv = found[:, 0], found[:, 1]
    margin = _context_px(cfg)
    v0, u0 = max(int(vv.min()) - margin, 0), max(int(uu.min()) - margin, 0)
    v1, u1 = int(vv.max()) + 1 + margin, int(uu.max()) + 1 + margin
    if v0 == 0 and u0 == 0 and v1 >= chroma.shape[0] and u1 >= chroma.shape[1]:
        tophat = cv2.morphologyEx(chroma, cv2.MORPH_TOPHAT, kernel)
    else:
        tophat = np.zeros_like(chroma)
        tophat[v0:v1, u0:u1] = cv2.morphologyEx(chroma[v0:v1, u0:u1], cv2.MORPH_TOPHAT, kernel)
    clear = tophat[vv, uu] > floor  # uint8 > t, as cv2.threshold's uint8 > ⌊t⌋
    return tophat, ((vv[clear], uu[clear]) if clear.any() else None)


def _floor_points(tophat: np.ndarray, cfg: DetectorConfig, read_sigma: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(vv, uu), in raster order, of the pixels whose top-hat clears the threshold's
    floor (`_floor_dn`): the only ones the threshold map can pass. None: no pixel."""
    _, above = cv2.threshold(tophat, _floor_dn(cfg, read_sigma), 1, cv2.THRESH_BINARY)
    points = cv2.findNonZero(above)
    if points is None:
        return None
    points = points.reshape(-1, 2)  # (u, v) rows
    return points[:, 1], points[:, 0]


def _components(tophat: np.ndarray, points, level, noise: tuple[float, float], cfg: DetectorConfig):  # type: ignore[no-untyped-def]
    """The ``points`` (`_floor_points`) above the threshold map, max(min_threshold_dn,
    threshold_sigma·σ(level)), as 8-connected components: (labels, (v, u) of the
    labels' corner, (vv, uu) of the pixels in raster order), or None when none passes.
    ``level``: (local level, (v, u) of its corner) over a box holding the points."""
    vv, uu = points
    level_at = level[0][vv - level[1][0], uu - level[1][1]]
    threshold = np.maximum(cfg.min_threshold_dn, cfg.threshold_sigma * _noise_sigma(level_at, noise))
    keep = tophat[vv, uu].astype(np.float32) > threshold
    if not keep.any():
        return None
    uu, vv = uu[keep], vv[keep]
    v0, u0 = int(vv.min()), int(uu.min())
    mask = np.zeros((int(vv.max()) - v0 + 1, int(uu.max()) - u0 + 1), np.uint8)
    mask[vv - v0, uu - u0] = 1
    # No stats: their pass costs several times the labelling; a split reads its box off its pixels.
    _, labels = cv2.connectedComponents(mask, connectivity=8, ltype=cv2.CV_32S)
    return labels, (v0, u0), (vv, uu)


def _morph_on(image: np.ndarray, box: tuple[slice, slice], op: int, cfg: DetectorConfig):  # type: ignore[no-untyped-def]
    """The morphological ``op`` (square of ``tophat_px``) of the window ``image`` as it
    is inside ``box``: computed on the box grown by the operation's reach (clipped to
    the window), so inside the box it equals the operation on the whole window.
    Returns (the grown box's result, (v, u) of its corner)."""
    reach = 2 * (cfg.tophat_px // 2)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.tophat_px, cfg.tophat_px))
    v0, u0 = max(box[0].start - reach, 0), max(box[1].start - reach, 0)
    return cv2.morphologyEx(image[v0 : box[0].stop + reach, u0 : box[1].stop + reach], op, kernel), (v0, u0)


def _bounding_box(vv: np.ndarray, uu: np.ndarray) -> tuple[slice, slice]:
    return slice(int(vv.min()), int(vv.max()) + 1), slice(int(uu.min()), int(uu.max()) + 1)
