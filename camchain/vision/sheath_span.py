"""The sheath on every span: camera i's image of the yellow tether between node i and
node i+1 measures that span's bend.

The tether leaves node i along node i's axis and reaches node i+1 after the known arc
length L. We model its curvature vector as varying linearly along the span,
k(s) = a + b·(s/L − ½) (a, b ∈ R², components towards node i's y and z), the first
terms of the smooth curvature process the smooth-bend prior assumes
(`camchain.graph.tether_prior`). The tangent turns by θ(s) = a·s + b·(s²/L − s)/2 and
is carried by the rotation Exp((0, −θ_z, θ_y)): exact for a planar bend, and for a bend
that changes plane wrong only in roll (the holonomy, second order), which the tube
cannot show anyway.

Observed is the middle of the tube's image. A cylinder of radius r whose axis passes
through P (direction T) seen from the camera centre has its outline where the viewing
ray is tangent: n·(P + r·n) = 0 with n ⟂ T, so the edge points are
P + r·(−(r/d)·ê₁ ± √(1 − r²/d²)·ê₂), ê₁ = P⊥/d (P⊥ the part of P across T, d = |P⊥|),
ê₂ = T × ê₁ (Hartley & Zisserman, *Multiple View Geometry*, 2nd ed., §8.3 on the contour
generator of a quadric; here the cylinder's). Each sample along the tube gives one
residual: across the curve of the outline's midpoints, where the image's tube is
centred minus where the model centres it. The width (which would give depth) is not
used: its edge bias changes along the sheath as it dims, and fitted with it the end was
3–9σ off. So a bend within the plane through the camera and the tube (a near-straight
span seen end-on, bending up or down) is seen only where the tube leaves that plane,
and the Gauss–Newton information JᵀJ/σ² says so: its σ is large there.

What limits it, measured on the renderer's 3C water: the camera sits 20 mm above the
tether exit and looks along it, so the first ~0.4 m of a 1 m span fills the image and
the rest converges into a few pixels by node i+1, dimmed by range (the node's light
falls off with distance and water): the end tangent is extrapolated, σ 1–20° against
the smooth-bend prior's 0.33°.

Nuisance parameters: where the tube leaves the node as the camera sees it (the mount's
error and the clamp's: two direction and two offset components, with the stated σ as
their prior). The measurement is the end pose in the tube's own start frame, which is
node i's frame up to the clamp's coaxiality: (θ̂, Σ) → T(a, b), Σ_T = G·Σ_ab·Gᵀ plus the
span length's and the clamps' tolerances, roll unobserved (σ 10 rad).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from camchain import constants
from camchain.camera import CameraModel
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec, rotvec_from_rotation

log = logging.getLogger(__name__)

SAMPLES_PER_SPAN = 400  # candidate sample points along the visible span
SAMPLE_SPACING_PX = 3.0  # samples' image spacing: a residual per edge support, not more
EDGE_MARGIN_PX = 2.0  # both edges this far inside the image
MIN_HALF_WIDTH_PX = 1.5  # a thinner tube's two edges blur into one
MIN_SAMPLES = 12  # fewer usable samples: no measurement
PROFILE_STEP_PX = 0.25
MIN_EDGE_CONTRAST = 6.0  # grey levels per pixel: a weaker gradient is not an edge
EDGE_SIGMA_FLOOR_PX = 0.05  # the pixel σ is the fit's residual RMS, never below this
OUTLIER_SIGMAS = 4.0  # a residual beyond this many σ (MAD) is dropped (clutter, an LED)
GN_STEPS = 5  # Gauss–Newton steps per round, at most
CROSSING_WINDOW = 40  # dense samples either side searched for the outline's crossing
SEARCH_ROUNDS_PX = (6.0, 3.0, 2.0)  # edge search margin per round of measure-then-fit
END_MARGIN_M = 0.02  # stop short of node i+1's back face (its body and LEDs)
#: Where the tube leaves node i as its own camera sees it: beyond the mount's stated σ,
#: the clamp holds the tube coaxial to CLAMP_COAXIAL_SIGMA_RAD and centred to this.
EXIT_OFFSET_SIGMA_M = 0.001
ROLL_SIGMA_RAD = 10.0  # a plain tube shows no roll: unobserved


@dataclass(frozen=True)
class SpanFit:
    """The sheath's measurement of one span.

    node_i_from_node_j : (4, 4) node i+1 in node i's frame, as the tube's end
    covariance : (6, 6) gtsam tangent order (rotation, translation) at node j, right
        perturbation: the fit's information, the span's and clamps' tolerances, roll free
    curvature_per_m : (4,) a_y, a_z, b_y, b_z
    sigma_px : the centre residuals' σ used (their RMS after the fit)
    samples : centre residuals used
    """

    node_i_from_node_j: np.ndarray
    covariance: np.ndarray
    curvature_per_m: np.ndarray
    sigma_px: float
    samples: int

    def bend_sigma_rad(self) -> np.ndarray:
        """(2,) σ of node j's axis tilt (about its y and z axes), rad."""
        return np.sqrt(np.diag(self.covariance)[1:3])


def tangent_angles(curvature_per_m: np.ndarray, span_m: float, s_m: np.ndarray) -> np.ndarray:
    """(K, 2) θ_y, θ_z of the tangent at arc lengths ``s_m``: θ(s) = a·s + b·(s²/L − s)/2."""
    a, b = np.asarray(curvature_per_m[:2]), np.asarray(curvature_per_m[2:])
    s = np.asarray(s_m, dtype=float)[:, None]
    return a[None] * s + b[None] * (s * s / span_m - s) / 2.0


def _rotvecs(theta: np.ndarray) -> np.ndarray:
    """(K, 3) rotation vectors (0, −θ_z, θ_y): x turned towards y by θ_y, towards z by θ_z."""
    return np.column_stack([np.zeros(len(theta)), -theta[:, 1], theta[:, 0]])


def span_curve(curvature_per_m: np.ndarray, span_m: float, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, 3) and unit tangents (K, 3) in the start frame at ``s_m`` (increasing,
    from 0): the tangent Exp(rotvec)·e₁ in closed form, points by the trapezoid rule."""
    theta = tangent_angles(curvature_per_m, span_m, s_m)
    angle = np.linalg.norm(theta, axis=1)
    safe = np.where(angle > 1e-12, angle, 1.0)
    # Exp(φ n)e₁ = cos φ e₁ + sin φ (n × e₁), n = rotvec/φ ⟂ e₁; n × e₁ = (0, θ_y, θ_z)/φ.
    tangents = np.column_stack([np.cos(angle), np.sin(angle) * theta[:, 0] / safe, np.sin(angle) * theta[:, 1] / safe])
    steps = np.diff(s_m)[:, None] * 0.5 * (tangents[1:] + tangents[:-1])
    points = np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    return points, tangents


def span_end_pose(curvature_per_m: np.ndarray, span_m: float) -> np.ndarray:
    """(4, 4) the tube's end frame in its start frame (no roll: rotation-minimising)."""
    s = np.linspace(0.0, span_m, SAMPLES_PER_SPAN)
    points, _ = span_curve(curvature_per_m, span_m, s)
    theta = tangent_angles(curvature_per_m, span_m, s[-1:])
    return make_pose(rotation_from_rotvec(_rotvecs(theta)[0]), points[-1])


def silhouette_edges(points_in_cam: np.ndarray, tangents_in_cam: np.ndarray, radius_m: float) -> np.ndarray:
    """(K, 2, 3) the two outline points of a tube of ``radius_m`` at each axis point, in
    the camera frame (module docstring); NaN where the camera is inside the tube."""
    along = np.sum(points_in_cam * tangents_in_cam, axis=1, keepdims=True)
    across = points_in_cam - along * tangents_in_cam
    d = np.linalg.norm(across, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        e1 = across / d
        e2 = np.cross(tangents_in_cam, e1)
        c = radius_m / d
        s = np.sqrt(1.0 - c * c)
    base = points_in_cam - radius_m * c * e1
    return np.stack([base + radius_m * s * e2, base - radius_m * s * e2], axis=1)


def _exit_pose(nuisance: np.ndarray) -> np.ndarray:
    """Start frame of the tube in node i's nominal frame: turned by (0, ν₀, ν₁), moved by
    (0, ν₂, ν₃)."""
    return make_pose(rotation_from_rotvec(np.array([0.0, nuisance[0], nuisance[1]])),
                     np.array([0.0, nuisance[2], nuisance[3]]))


@dataclass(frozen=True)
class _View:
    """What stays fixed while the span is fitted."""

    brightness: np.ndarray  # (H, W) float32, smoothed min(R, G): yellow and white are bright
    camera: CameraModel
    cam_from_node: np.ndarray
    span_m: float
    radius_m: float
    s_m: np.ndarray


def _edges_uv(view: _View, params: np.ndarray, with_points: bool = False,  # type: ignore[no-untyped-def]
              idx: np.ndarray | None = None):
    """(K, 2, 2) pixels of both outline points at every candidate sample (or at ``idx``
    only); params = 4 nuisance then 4 curvature. ``with_points``: also the outline
    points (K, 2, 3) and the axis points (K, 3) in the camera frame."""
    points, tangents = span_curve(params[4:8], view.span_m, view.s_m)
    if idx is not None:
        points, tangents = points[idx], tangents[idx]
    cam_from_start = view.cam_from_node @ _exit_pose(params[:4])
    rot, trans = cam_from_start[:3, :3], cam_from_start[:3, 3]
    axis = points @ rot.T + trans
    edges = silhouette_edges(axis, tangents @ rot.T, view.radius_m)
    flat = edges.reshape(-1, 3)
    uv = np.full((len(flat), 2), np.nan)
    ahead = flat[:, 2] > 1e-3
    uv[ahead] = view.camera.project(flat[ahead])
    if with_points:
        return uv.reshape(-1, 2, 2), edges, axis
    return uv.reshape(-1, 2, 2)


def _hidden(edges_in_cam: np.ndarray, axis_in_cam: np.ndarray, radius_m: float) -> np.ndarray:
    """(M, 2) True where an outline point's viewing ray passes through a nearer part of
    the tube, taken as the union of spheres of its radius round the dense axis points:
    the tube hides itself where its image folds back (a span rising, then falling to
    the next node)."""
    rng = np.linalg.norm(edges_in_cam, axis=-1)
    ray = edges_in_cam / rng[..., None]
    along = np.einsum("mej,aj->mea", ray, axis_in_cam)
    dist2 = np.sum(axis_in_cam**2, axis=1)[None, None, :] - along**2
    in_front = along < rng[..., None] - 2.0 * radius_m
    return np.any(in_front & (dist2 < (0.95 * radius_m) ** 2), axis=-1)


def _choose_samples(view: _View, uv: np.ndarray) -> np.ndarray:
    """Indices of samples whose both edges are in the image, wide enough apart, and at
    least SAMPLE_SPACING_PX along the image from the previous one."""
    h, w = view.brightness.shape
    ok = np.all(np.isfinite(uv), axis=(1, 2))
    inside = np.all((uv[..., 0] > EDGE_MARGIN_PX) & (uv[..., 0] < w - 1 - EDGE_MARGIN_PX)
                    & (uv[..., 1] > EDGE_MARGIN_PX) & (uv[..., 1] < h - 1 - EDGE_MARGIN_PX), axis=1)
    half = 0.5 * np.linalg.norm(uv[:, 0] - uv[:, 1], axis=1)
    ok &= inside & (np.nan_to_num(half) > MIN_HALF_WIDTH_PX)
    centre = uv.mean(axis=1)
    chosen: list[int] = []
    for k in np.flatnonzero(ok):
        if not chosen or np.linalg.norm(centre[k] - centre[chosen[-1]]) >= SAMPLE_SPACING_PX:
            chosen.append(int(k))
    return np.array(chosen, dtype=int)


def _centre_normals(uv: np.ndarray) -> np.ndarray:
    """(K, 2) unit image normals of the outline's centre curve (the midpoints of the two
    edges, dense samples in order): residuals are taken across it, so a sample sliding
    along the tube (a change of depth along it) costs nothing."""
    mid = uv.mean(axis=1)
    along = np.gradient(mid, axis=0)
    normal = np.column_stack([-along[:, 1], along[:, 0]])
    return normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)


def _measure_centres(view: _View, uv: np.ndarray, normals: np.ndarray, search_px: float) -> np.ndarray:
    """(K,) measured centres of the tube's image, as offsets (pixels) along each
    sample's normal from the model's centre: along that normal through
    the model's centre, the strongest rising and falling edges out to 1.5 half-widths
    plus ``search_px`` (never nearer the centre than half a half-width: the tube's
    highlight), each to a fraction of a pixel (the gradient's centroid near its peak),
    and their midpoint; NaN where either edge is too weak. Whatever the tube's width
    (depth, the edge's bias), only where its middle lies is used."""
    mid = uv.mean(axis=1)
    half = 0.5 * np.linalg.norm(uv[:, 0] - uv[:, 1], axis=1)
    reach = 1.5 * half.max() + search_px
    offsets = np.arange(-reach, reach + 1e-9, PROFILE_STEP_PX)
    pts = mid[:, None, :] + offsets[None, :, None] * normals[:, None, :]
    prof = cv2.remap(view.brightness, pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32),
                     cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    grad = np.gradient(prof, PROFILE_STEP_PX, axis=1)
    edge_t = np.full((len(mid), 2), np.nan)
    for side, sign in ((0, 1.0), (1, -1.0)):
        outward = sign * offsets[None, :]
        window = (outward >= 0.5 * half[:, None]) & (outward <= 1.5 * half[:, None] + search_px)
        falling = np.where(window, -sign * grad, -np.inf)  # inside → outside is positive
        best = np.argmax(falling, axis=1)
        strong = falling[np.arange(len(best)), best] > MIN_EDGE_CONTRAST
        near = np.abs(offsets[None, :] - offsets[best][:, None]) <= 1.0
        weight = np.where(near & window, np.maximum(-sign * grad, 0.0), 0.0)
        t = (weight @ offsets) / np.maximum(weight.sum(axis=1), 1e-9)
        edge_t[strong, side] = t[strong]
    return 0.5 * edge_t.sum(axis=1)


def _model_centres(uv_all: np.ndarray, idx: np.ndarray, base: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(M,) where the model's outline (both edges' curves, (N, 2, 2) over the dense
    samples) crosses each line base + t·normal: the midpoint of the nearest crossing on
    either side, as t (pixels). What `_measure_centres` measures in the image, so that
    a tube seen obliquely (its edges come from different cross-sections) is modelled
    as it is measured. Only the outline within CROSSING_WINDOW samples of each line's
    own sample is searched. NaN where the line misses an edge."""
    tangent = np.column_stack([normals[:, 1], -normals[:, 0]])
    near = np.clip(idx[:, None] + np.arange(-CROSSING_WINDOW, CROSSING_WINDOW + 1)[None, :], 0, len(uv_all) - 1)
    rel = uv_all[near] - base[:, None, None, :]  # (M, window, 2 edges, 2)
    along = np.einsum("mnej,mj->mne", rel, tangent)
    across = np.einsum("mnej,mj->mne", rel, normals)
    a0, a1, t0, t1 = along[:, :-1], along[:, 1:], across[:, :-1], across[:, 1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        crosses = (a0 * a1 <= 0.0) & (a0 != a1)
        t = np.where(crosses, t0 + (t1 - t0) * a0 / (a0 - a1), np.nan)
    t = t.reshape(len(base), -1)
    plus = np.nanmin(np.where(t > 0, t, np.nan), axis=1, initial=np.inf)
    minus = np.nanmax(np.where(t < 0, t, np.nan), axis=1, initial=-np.inf)
    with np.errstate(invalid="ignore"):
        centre = 0.5 * (plus + minus)
    return np.where(np.isfinite(centre), centre, np.nan)


def _residuals(view: _View, params: np.ndarray, found) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(M,) across the centre curve, the measured centre minus the model's (pixels).
    Any bias the edge detector shares between the tube's two sides (blur, the limb's
    shading, a sheath that dims along its length) cancels; the tube's width, which would
    carry depth, is left out for that reason: fitted with it (and a bias), the end was
    measured 3–9σ off."""
    idx, base, normals, measured = found
    return measured - _model_centres(_edges_uv(view, params), idx, base, normals)


#: Finite-difference steps of the nuisance (rad, rad, m, m) and curvature (1/m) parameters.
_STEP = np.array([1e-5, 1e-5, 1e-6, 1e-6, 1e-5, 1e-5, 1e-5, 1e-5])


def _jacobian(view: _View, params: np.ndarray, found) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(M, 8) ∂residual/∂params, central differences."""
    cols = []
    for k, h in enumerate(_STEP):
        step = np.zeros(8)
        step[k] = h
        cols.append((_residuals(view, params + step, found) - _residuals(view, params - step, found)) / (2.0 * h))
    return np.column_stack(cols)


def _initial_params(guess_node_i_from_node_j: np.ndarray, span_m: float) -> np.ndarray:
    """No exit error, the constant-curvature arc through the guessed end (its chord
    turns by half the end tangent: a = 2·atan(chord)/L)."""
    p = guess_node_i_from_node_j[:3, 3]
    chord = np.array([np.arctan2(p[1], p[0]), np.arctan2(p[2], p[0])])
    return np.concatenate([np.zeros(4), 2.0 * chord / span_m, np.zeros(2)])


def _measure_at(view: _View, params: np.ndarray, search_px: float):  # type: ignore[no-untyped-def]
    """(indices, model centres (M, 2), normals (M, 2), measured centre offsets (M,),
    hidden ones NaN) of the samples in view at ``params``; None when too few are."""
    uv, edges, axis = _edges_uv(view, params, with_points=True)
    idx = _choose_samples(view, uv)
    if len(idx) < MIN_SAMPLES:
        log.debug("sheath span: %d samples in view", len(idx))
        return None
    normals = _centre_normals(uv)[idx]
    measured = _measure_centres(view, uv[idx], normals, search_px)
    measured[np.any(_hidden(edges[idx], axis, view.radius_m), axis=1)] = np.nan
    return idx, uv[idx].mean(axis=1), normals, measured


def _gauss_newton(view: _View, prior_mean: np.ndarray, prior_sigma: np.ndarray):  # type: ignore[no-untyped-def]
    """Measure the tube's centres where the model puts it, fit the model to those
    measured points (Gauss–Newton, with the Gaussian prior (``prior_mean``,
    ``prior_sigma``)), and again from there with a narrower search (SEARCH_ROUNDS_PX);
    outliers beyond OUTLIER_SIGMAS (MAD) dropped. Returns (params, information (8, 8),
    σ_px, residuals used) or None."""
    params = prior_mean.copy()
    for search in SEARCH_ROUNDS_PX:
        found = _measure_at(view, params, search)
        if found is None:
            return None
        rows, sigma = _inliers(_residuals(view, params, found), max(search / 2.0, 0.5))
        if rows is None:
            return None

        params = _solve_fixed(view, params, found, rows, sigma, (prior_mean, prior_sigma))
        log.debug("sheath span round ±%.0f px: %d residuals -> %s", search, len(rows), np.round(params, 4))
    rows, sigma = _inliers(_residuals(view, params, found), SEARCH_ROUNDS_PX[-1] / 2.0, rms=True)
    if rows is None:
        return None
    jac = _jacobian(view, params, found)[rows]
    rows = rows[np.all(np.isfinite(jac), axis=1)]
    jac = jac[np.all(np.isfinite(jac), axis=1)] / sigma
    info = jac.T @ jac + np.diag(1.0 / prior_sigma**2)
    return params, info, sigma, len(rows)


def _solve_fixed(view: _View, params: np.ndarray, found, rows: np.ndarray, sigma: float,  # type: ignore[no-untyped-def]
                 prior) -> np.ndarray:
    """Gauss–Newton on fixed measured centres (the problem is nearly linear: a few steps
    converge), minimising |r/σ|² + |(θ − μ)/σ_prior|²."""
    mean, prior_sigma = prior
    prior_info = np.diag(1.0 / prior_sigma**2)
    for _ in range(GN_STEPS):
        r = _residuals(view, params, found)[rows]
        jac = _jacobian(view, params, found)[rows]
        usable = np.isfinite(r) & np.all(np.isfinite(jac), axis=1)  # a line that now misses an edge
        r, jac = r[usable], jac[usable]
        delta = np.linalg.solve(jac.T @ jac / sigma**2 + prior_info,
                                -(jac.T @ r / sigma**2 + prior_info @ (params - mean)))
        params = params + delta
        if np.max(np.abs(delta) / prior_sigma) < 1e-3:
            break
    return params


def _inliers(r: np.ndarray, min_gate_px: float, rms: bool = False):  # type: ignore[no-untyped-def]
    """Residuals to use, within OUTLIER_SIGMAS of their median (MAD, never a gate below
    ``min_gate_px``: clutter, an LED's halo), and their σ (MAD, or with ``rms`` the
    inliers' RMS about zero); (None, None) when fewer than MIN_SAMPLES are left."""
    valid = np.isfinite(r)
    if valid.sum() < MIN_SAMPLES:
        log.debug("sheath span: %d centres found", valid.sum())
        return None, None
    centre = float(np.median(r[valid]))
    mad = max(1.4826 * float(np.median(np.abs(r[valid] - centre))), EDGE_SIGMA_FLOOR_PX)
    keep = valid & (np.abs(r - centre) < max(OUTLIER_SIGMAS * mad, min_gate_px))
    if keep.sum() < MIN_SAMPLES:
        log.debug("sheath span: %d of %d centres agree", keep.sum(), valid.sum())
        return None, None
    sigma = max(float(np.sqrt(np.mean(r[keep] ** 2))), EDGE_SIGMA_FLOOR_PX) if rms else mad
    return np.flatnonzero(keep), sigma


def _pose_step(pose: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """(6,) first-order tangent (rotation, translation) from ``pose`` to ``moved``:
    moved = (R·Exp(ω), t + R·v), gtsam's right perturbation."""
    rot = pose[:3, :3]
    return np.concatenate([rotvec_from_rotation(rot.T @ moved[:3, :3]), rot.T @ (moved[:3, 3] - pose[:3, 3])])


def end_pose_covariance(curvature_per_m: np.ndarray, cov_curvature: np.ndarray, span_m: float) -> np.ndarray:
    """(6, 6) covariance of `span_end_pose` at node j: the curvature's G·Σ·Gᵀ, plus the
    span length (the clamps' positions), both clamps' coaxiality, and roll unobserved."""
    end = span_end_pose(curvature_per_m, span_m)
    g = np.empty((6, 4))
    for k in range(4):
        step = np.zeros(4)
        step[k] = 1e-6
        g[:, k] = (_pose_step(end, span_end_pose(curvature_per_m + step, span_m))
                   - _pose_step(end, span_end_pose(curvature_per_m - step, span_m))) / 2e-6
    cov = g @ cov_curvature @ g.T
    rot_t, p = end[:3, :3].T, end[:3, 3]
    # The start tilted by δ (about the start's y, z): the end turns by Rᵀδ, moves by Rᵀ(δ × p).
    tilt = np.column_stack([np.concatenate([rot_t @ e, rot_t @ np.cross(e, p)]) for e in np.eye(3)[1:]])
    cov += constants.CLAMP_COAXIAL_SIGMA_RAD**2 * tilt @ tilt.T
    cov[1, 1] += constants.CLAMP_COAXIAL_SIGMA_RAD**2
    cov[2, 2] += constants.CLAMP_COAXIAL_SIGMA_RAD**2
    cov[3, 3] += 2.0 * constants.CLAMP_POSITION_SIGMA_M**2  # the end slides along its tangent
    cov[0, 0] += ROLL_SIGMA_RAD**2
    return cov


def fit_span(
    image_rgb: np.ndarray,
    camera: CameraModel,
    node_from_cam: np.ndarray,
    span_m: float,
    guess_node_i_from_node_j: np.ndarray,
    *,
    mount_sigma_rad: float = 0.0,
    mount_sigma_m: float = 0.0,
    max_curvature_per_m: float = 0.6,
    tether_radius_m: float = constants.TETHER_RADIUS_M,
) -> SpanFit | None:
    """Measure the span from node i (this camera's node) to node i+1, ``span_m`` of
    tether, from the sheath's outline; None when too little of it is seen.

    ``guess_node_i_from_node_j`` (4, 4), node i+1 as placed so far, starts the fit: its
    end position sets the first arc. The priors: the exit as the camera sees it to the
    stated mount σ ⊕ the clamp's; each curvature component within ``max_curvature_per_m``
    (the tightest bend the tether takes) of that first arc — weak, but it keeps a bend
    the image cannot see (up or down, end-on) where the chain has it.
    """
    if image_rgb.ndim != 3 or image_rgb.shape[2] != 3:
        raise ValueError(f"image_rgb must be (H, W, 3), got {image_rgb.shape}")
    last = span_m - constants.NODE_BODY_LENGTH_M / 2.0 - END_MARGIN_M
    if last <= 0.05:
        return None
    low = np.minimum(image_rgb[:, :, 0], image_rgb[:, :, 1]).astype(np.float32)
    view = _View(cv2.GaussianBlur(low, (0, 0), 0.8), camera, invert_pose(node_from_cam), float(span_m),
                 float(tether_radius_m), np.linspace(0.0, last, SAMPLES_PER_SPAN))
    direction = np.hypot(mount_sigma_rad, constants.CLAMP_COAXIAL_SIGMA_RAD)
    offset = np.hypot(mount_sigma_m, EXIT_OFFSET_SIGMA_M)
    prior_sigma = np.array([direction] * 2 + [offset] * 2 + [max_curvature_per_m] * 4)
    solved = _gauss_newton(view, _initial_params(guess_node_i_from_node_j, span_m), prior_sigma)
    if solved is None:
        return None
    params, info, sigma, used = solved
    cov_params = np.linalg.inv(info)
    curvature = params[4:]
    cov = end_pose_covariance(curvature, cov_params[4:, 4:], span_m)
    return SpanFit(span_end_pose(curvature, span_m), cov, curvature, sigma, used)
