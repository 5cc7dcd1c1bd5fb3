"""The connected components of a detection window, all colours, measured: shape,
peaks, centroids, σ.

Every component's numbers come from one pixel list (the pixels sorted by component,
segment sums with `numpy.ufunc.reduceat`), so a window's blobs cost a few array
operations, not a few per blob. Only a component with several local maxima goes
through the per-component peak test and split (`significant_peaks`,
`nearest_peak`). `camchain.vision.detect` finds the components.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: The 0.8 px smoothing of the peak search: OpenCV's float kernel, 2·⌈3.2⌉ + 1 = 7 taps.
SMOOTH_SIGMA_PX, SMOOTH_RADIUS_PX = 0.8, 3


@dataclass
class WindowPixels:
    """The pixels of a window's components, every colour, sorted by component (each
    component's pixels in raster order).

    vv, uu : (N,) window pixel coordinates; colour : (N,) chroma channel index;
    weights : (N,) chroma top-hat, DN (float64); starts, area : (S,) where each
    component starts in the list and its pixel count; label : (S,) its label in its
    colour's `connectedComponentsWithStats`; first_v, first_u : (S,) its raster-first
    pixel; components : per colour, that call's (labels, (v, u) of the labels'
    corner, pixels) or None.
    """

    vv: np.ndarray
    uu: np.ndarray
    colour: np.ndarray
    weights: np.ndarray
    starts: np.ndarray
    area: np.ndarray
    label: np.ndarray
    first_v: np.ndarray
    first_u: np.ndarray
    components: list

    @classmethod
    def gather(cls, components: list, tophats: list[np.ndarray]) -> WindowPixels:
        vv, uu, colour, label = [], [], [], []
        offset = 0
        for c, comp in enumerate(components):
            if comp is None:
                continue
            labels, (lv, lu), (pv, pu) = comp
            vv.append(pv)
            uu.append(pu)
            colour.append(np.full(len(pv), c))
            label.append(labels[pv - lv, pu - lu].astype(np.int64) + offset)  # unique over colours
            offset += 1 << 32
        all_label = np.concatenate(label)
        order, starts = segments(all_label)
        pv, pu, pc = np.concatenate(vv)[order], np.concatenate(uu)[order], np.concatenate(colour)[order]
        weights = np.empty(len(pv))
        for c in np.unique(pc):
            mine = pc == c
            weights[mine] = tophats[c][pv[mine], pu[mine]]
        area = np.diff(np.append(starts, len(pv)))
        return cls(pv, pu, pc, weights, starts, area, all_label[order][starts] & 0xFFFFFFFF, pv[starts], pu[starts],
                   components)

    def first_pixels_kept(self, origin, owner, min_area_px: int, cell_px: int) -> np.ndarray:  # type: ignore[no-untyped-def]
        """(S,) bool: components of at least ``min_area_px`` whose raster-first pixel
        (frame coordinates: the window's ``origin`` added) lies in a cell the window
        owns (``owner``: (coarse label map, label), or None for every cell)."""
        keep = self.area >= min_area_px
        if owner is not None:
            keep &= owner[0][(self.first_v + origin[0]) // cell_px, (self.first_u + origin[1]) // cell_px] == owner[1]
        return keep

    def elongation(self) -> np.ndarray:
        return elongation(self.vv, self.uu, self.weights, self.starts)


def measure_window(pixels: WindowPixels, keep, tophats, sigma, raw, clipped, level, origin, cfg, rejected):  # type: ignore[no-untyped-def]
    """((colour, first v, first u, part), (uv, σ, flux, peak, area, saturated)) of each
    kept component, or of each part of one split at real dips; counts the splits.

    sigma, raw, clipped : per pixel of ``pixels`` (`measure`); level : ((local level,
    (v, u) of its corner), level -> chroma noise σ), for the split test; cfg : the
    `DetectorConfig`.
    """
    vv, uu, starts, area = pixels.vv, pixels.uu, pixels.starts, pixels.area
    kept = np.repeat(keep, area)
    at_peak = np.zeros(len(vv), int)
    smoothed_of = {}
    for c in np.unique(pixels.colour[kept]):
        mine = kept & (pixels.colour == c)
        box = (slice(int(vv[mine].min()), int(vv[mine].max()) + 1), slice(int(uu[mine].min()), int(uu[mine].max()) + 1))
        smooth, local_max = smoothed(tophats[c], box, cfg.peak_separation_px)
        at_peak[mine] = local_max[vv[mine] - box[0].start, uu[mine] - box[1].start]
        smoothed_of[c] = (smooth, local_max, box)
    whole = keep & (np.add.reduceat(at_peak, starts) <= 1)  # one peak (or none inside): one LED
    colour = pixels.colour[starts]
    found = []
    if whole.any():
        mine = np.repeat(whole, area)
        measured = measure(vv[mine] + origin[0], uu[mine] + origin[1], pixels.weights[mine], sigma[mine], raw[mine],
                           clipped[mine], np.append(0, np.cumsum(area[whole])[:-1]), cfg.model_sigma_px,
                           cfg.size_sigma_px)
        for k, (c, v, u) in enumerate(zip(colour[whole], pixels.first_v[whole], pixels.first_u[whole])):
            found.append(((int(c), int(v) + origin[0], int(u) + origin[1], 0), _blob(measured, k)))
    (level_image, (lv0, lu0)), noise_sigma = level
    for k in np.flatnonzero(keep & ~whole):  # several local maxima: split at real dips
        c = int(colour[k])
        labels, (lv, lu), _ = pixels.components[c]
        segment = np.arange(starts[k], starts[k] + area[k])
        v0, u0 = int(vv[segment].min()), int(uu[segment].min())  # the component's box in the window
        h, w = int(vv[segment].max()) - v0 + 1, int(uu[segment].max()) - u0 + 1
        in_blob = labels[v0 - lv : v0 - lv + h, u0 - lu : u0 - lu + w] == pixels.label[k]
        smooth, local_max, box = smoothed_of[c]
        inner = (slice(v0 - box[0].start, v0 - box[0].start + h), slice(u0 - box[1].start, u0 - box[1].start + w))
        sigma_box = noise_sigma(level_image[v0 - lv0 : v0 - lv0 + h, u0 - lu0 : u0 - lu0 + w])
        peaks = significant_peaks(local_max[inner] & in_blob, smooth[inner], sigma_box, cfg.min_dip_sigma)
        if len(peaks) > 1:
            rejected["split"] += 1
        part_of = nearest_peak(vv[segment] - v0, uu[segment] - u0, peaks)
        order = np.argsort(part_of, kind="stable")  # each part's pixels stay in raster order
        mine, part_of = segment[order], part_of[order]
        part_starts = np.flatnonzero(np.concatenate([[True], part_of[1:] != part_of[:-1]]))
        sizes = np.diff(np.append(part_starts, len(mine)))
        measured = measure(vv[mine] + origin[0], uu[mine] + origin[1], pixels.weights[mine], sigma[mine], raw[mine],
                           clipped[mine], part_starts, cfg.model_sigma_px, cfg.size_sigma_px)
        for j, part in enumerate(part_of[part_starts]):
            if sizes[j] >= cfg.min_area_px:
                first = (int(pixels.first_v[k]) + origin[0], int(pixels.first_u[k]) + origin[1])
                found.append(((c, *first, int(part)), _blob(measured, j)))
    return found


def _blob(measured, k: int):  # type: ignore[no-untyped-def]
    uv, sigma_px, flux, peak, area, saturated = measured
    return uv[k].copy(), float(sigma_px[k]), flux[k].copy(), float(peak[k]), int(area[k]), bool(saturated[k])


def smoothed(tophat: np.ndarray, box: tuple[slice, slice], peak_separation_px: int) -> tuple[np.ndarray, np.ndarray]:
    """(smoothed top-hat, its local maxima) over ``box`` of the window: a Gaussian of
    σ 0.8 px, and the pixels no lower than any within ``peak_separation_px``. Computed
    on the box grown by the filters' reach, so inside the box they are what they are
    on the whole window."""
    pad = SMOOTH_RADIUS_PX + peak_separation_px
    v0, u0 = max(box[0].start - pad, 0), max(box[1].start - pad, 0)
    grown = tophat[v0 : box[0].stop + pad, u0 : box[1].stop + pad].astype(np.float32)
    smooth = cv2.GaussianBlur(grown, (0, 0), SMOOTH_SIGMA_PX)
    k = 2 * peak_separation_px + 1
    local_max = smooth >= cv2.dilate(smooth, np.ones((k, k), np.uint8))
    inner = (slice(box[0].start - v0, box[0].stop - v0), slice(box[1].start - u0, box[1].stop - u0))
    return smooth[inner], local_max[inner]


def segments(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, starts): the permutation that sorts pixels by component label (stable,
    so each component's pixels stay in raster order) and where each component starts."""
    order = np.argsort(labels, kind="stable")
    ordered = labels[order]
    return order, np.flatnonzero(np.concatenate([[True], ordered[1:] != ordered[:-1]]))


def elongation(vv: np.ndarray, uu: np.ndarray, values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per segment, sqrt of the ratio of its second-moment eigenvalues (1 = round).

    The moments are np.cov's with the values as analytic weights (its unbiased
    normalisation Σw − Σw²/Σw), plus 1e-3 px² on the diagonal; the 2×2 eigenvalues in
    closed form, (a + c)/2 ± sqrt(((a − c)/2)² + b²). A one-pixel segment gives nan.
    """
    sizes = np.diff(np.append(starts, len(vv)))
    w = np.maximum(values, 1e-6)
    total = np.add.reduceat(w, starts)
    du = uu - np.repeat(np.add.reduceat(w * uu, starts) / total, sizes)
    dv = vv - np.repeat(np.add.reduceat(w * vv, starts) / total, sizes)
    du -= np.repeat(np.add.reduceat(w * du, starts) / total, sizes)  # np.cov centres once more
    dv -= np.repeat(np.add.reduceat(w * dv, starts) / total, sizes)
    with np.errstate(divide="ignore", invalid="ignore"):
        norm = total - np.add.reduceat(w * w, starts) / total
        a = np.add.reduceat(w * du * du, starts) / norm + 1e-3
        c = np.add.reduceat(w * dv * dv, starts) / norm + 1e-3
        b = np.add.reduceat(w * du * dv, starts) / norm
        half_gap = np.hypot(0.5 * (a - c), b)
        return np.sqrt((0.5 * (a + c) + half_gap) / (0.5 * (a + c) - half_gap))


def measure(vv, uu, weights, sigma, raw, clipped, starts, model_sigma_px, size_sigma_px):  # type: ignore[no-untyped-def]
    """Centroid, noise and flux of every segment of a pixel list.

    vv, uu : (N,) frame coordinates; weights : (N,) chroma top-hat (float64, > 0);
    sigma : (N,) chroma noise σ of each pixel from the frame's noise model, DN;
    raw : (N, 3) raw top-hat (uint8); clipped : (N,) bool; starts : (S,) segment starts.
    Returns (S, 2) centroids (u, v) px, (S,) σ px, (S, 3) flux DN·px, (S,) peak DN,
    (S,) area px, (S,) saturated.
    """
    sizes = np.diff(np.append(starts, len(vv)))
    total = np.add.reduceat(weights, starts)
    cu = np.add.reduceat(weights * uu, starts) / total
    cv = np.add.reduceat(weights * vv, starts) / total
    du, dv = uu - np.repeat(cu, sizes), vv - np.repeat(cv, sizes)
    # var(ū) = Σ (u_i − ū)² σ_i² / (Σ w)²: weighted-centroid error propagation, with the
    # chroma noise σ_i of each pixel from the frame's noise model plus its own shot noise.
    pixel_var = sigma.astype(float) ** 2 + weights
    var_u = np.add.reduceat(du * du * pixel_var, starts) / total**2
    var_v = np.add.reduceat(dv * dv * pixel_var, starts) / total**2
    floor2 = model_sigma_px**2 + (size_sigma_px * sizes) ** 2
    sigma_px = np.sqrt(0.5 * (var_u + var_v) + floor2)
    # Integer DN sums: float32 is exact here (< 2^24), as the whole-frame sum was.
    flux = np.add.reduceat(raw.astype(np.float32), starts, axis=0).astype(float)
    peak = np.maximum.reduceat(weights, starts)
    saturated = np.logical_or.reduceat(clipped, starts)
    return np.column_stack([cu, cv]), sigma_px, flux, peak, sizes, saturated


def significant_peaks(
    local_max: np.ndarray, smooth: np.ndarray, sigma: np.ndarray, min_dip_sigma: float
) -> list[tuple[float, float]]:
    """Peaks (u, v) of one component that are separated by a real dip.

    Plateaus count once (connected regions of local maxima). Peaks are taken brightest
    first; a weaker peak joins the set only if, on the straight line to every peak
    already kept, the smoothed brightness falls ``min_dip_sigma``·σ below it.
    """
    if np.count_nonzero(local_max) == 1:  # one peak pixel: nothing to compare it with
        v, u = np.argwhere(local_max)[0]
        return [(float(u), float(v))]
    n, _, _, centres = cv2.connectedComponentsWithStats(local_max.astype(np.uint8), connectivity=8)
    u, v = centres[1:n, 0], centres[1:n, 1]
    at_v, at_u = np.round(v).astype(int), np.round(u).astype(int)  # half to even, as Python's round
    value = smooth[at_v, at_u].astype(float)
    # brightest first; ties by u, then v, larger first (the order of sorting (value, u, v) tuples, reversed)
    order = np.lexsort((-v, -u, -value))
    value, u, v, at_v, at_u = value[order], u[order], v[order], at_v[order], at_u[order]
    # 12 samples along the straight line from every peak i towards every peak j
    su = np.round(u[:, None, None] + _LINE * (u[None, :, None] - u[:, None, None])).astype(int)
    sv = np.round(v[:, None, None] + _LINE * (v[None, :, None] - v[:, None, None])).astype(int)
    dip = value[:, None] - smooth[sv, su].min(axis=2)
    needed = min_dip_sigma * sigma[at_v, at_u].astype(float)
    separated = (dip >= needed[:, None]).tolist()
    kept: list[int] = []
    for i, row in enumerate(separated):
        if all(row[k] for k in kept):
            kept.append(i)
    return [(float(u[i]), float(v[i])) for i in kept]


_LINE = np.linspace(0.0, 1.0, 12)


def nearest_peak(vv: np.ndarray, uu: np.ndarray, peaks: list[tuple[float, float]]) -> np.ndarray:
    """(N,) index of the peak (u, v) nearest each pixel (vv, uu): how a component is
    split among its peaks (ties to the first); all 0 for one peak or none."""
    if len(peaks) <= 1:
        return np.zeros(len(vv), int)
    pu = np.array([p[0] for p in peaks])
    pv = np.array([p[1] for p in peaks])
    return np.argmin((uu[:, None] - pu[None, :]) ** 2 + (vv[:, None] - pv[None, :]) ** 2, axis=1)
