"""The connected components of one chroma image, measured: shape, peaks, centroids, σ.

Every component's numbers come from its pixel list at once (segment sums over the
pixels sorted by component, `numpy.ufunc.reduceat`), so a frame's blobs cost a few
array operations, not a few per blob. Only a component with several local maxima
goes through the per-component peak test and split (`significant_peaks`,
`split_by_peaks`). `camchain.vision.detect` finds the components.
"""

from __future__ import annotations

import cv2
import numpy as np


def segments(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, starts): the permutation that sorts pixels by component label (stable,
    so each component's pixels stay in raster order) and where each component starts."""
    order = np.argsort(labels, kind="stable")
    ordered = labels[order]
    return order, np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]])


def elongation(vv: np.ndarray, uu: np.ndarray, values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per segment, sqrt of the ratio of its second-moment eigenvalues (1 = round).

    The moments are np.cov's with the values as analytic weights (its unbiased
    normalisation Σw − Σw²/Σw), plus 1e-3 px² on the diagonal; the 2×2 eigenvalues in
    closed form, (a + c)/2 ± sqrt(((a − c)/2)² + b²). A one-pixel segment gives nan.
    """
    sizes = np.diff(np.r_[starts, len(vv)])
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
    sizes = np.diff(np.r_[starts, len(vv)])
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


def split_by_peaks(in_blob: np.ndarray, peaks: list[tuple[float, float]]) -> list[np.ndarray]:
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
