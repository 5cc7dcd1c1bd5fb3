"""P3P as one quartic per triple, for many triples at once: every root, real or not.

Grunert's formulation (J. A. Grunert 1841, as reviewed by Haralick, Lee, Ottenberg &
Nölle, "Review and analysis of solutions of the three point perspective pose estimation
problem", IJCV 13(3), 1994, §2.1). With unit bearings j₁, j₂, j₃, the angles
cos α = j₂·j₃, cos β = j₁·j₃, cos γ = j₁·j₂, the sides a = |p₂ − p₃|, b = |p₁ − p₃|,
c = |p₁ − p₂| and the distances s₂ = u·s₁, s₃ = v·s₁, the law of cosines gives one
quartic A₄v⁴ + A₃v³ + A₂v² + A₁v + A₀ = 0 (Haralick's eq. 9), u from v (eq. 8) and
s₁² = b²/(1 + v² − 2v cos β) (eq. 5).

Why here: ``cv2.solveP3P`` returns the real roots only. Seen nearly face-on, two roots
lie close together (the tilt ambiguity); centroid noise of a fraction of a pixel makes
that pair complex and the solver returns neither, the true pose among them. The pair is
then v = x ± iy with y small, and the real part x is where the double root was: the
pose there is the hypothesis the pair stood for (`camchain.vision.pnp_fast`). One
batched eigenvalue call gives every triple's roots.
"""

from __future__ import annotations

import numpy as np

from camchain.camera import CameraModel


def bearings(pixels_uv: np.ndarray, camera: CameraModel) -> np.ndarray:
    """(C, 3, 2) pixels → (C, 3, 3) unit rays in the optical frame (undistorted)."""
    rays = camera.unproject(np.asarray(pixels_uv, dtype=float).reshape(-1, 2)).reshape(-1, 3, 3)
    return rays / np.linalg.norm(rays, axis=2, keepdims=True)


def grunert_quartics(rays: np.ndarray, leds_in_node: np.ndarray) -> np.ndarray:
    """(C, 5) coefficients (A₄, A₃, A₂, A₁, A₀) of Haralick et al.'s eq. 9 for (C, 3, 3)
    unit rays and (C, 3, 3) LED positions (metres, node frame)."""
    j1, j2, j3 = rays[:, 0], rays[:, 1], rays[:, 2]
    p1, p2, p3 = leds_in_node[:, 0], leds_in_node[:, 1], leds_in_node[:, 2]
    ca, cb, cg = np.sum(j2 * j3, axis=1), np.sum(j1 * j3, axis=1), np.sum(j1 * j2, axis=1)
    a2, b2, c2 = np.sum((p2 - p3) ** 2, axis=1), np.sum((p1 - p3) ** 2, axis=1), np.sum((p1 - p2) ** 2, axis=1)
    m, p = (a2 - c2) / b2, (a2 + c2) / b2
    a4 = (m - 1.0) ** 2 - 4.0 * c2 / b2 * ca**2
    a3 = 4.0 * (m * (1.0 - m) * cb - (1.0 - p) * ca * cg + 2.0 * c2 / b2 * ca**2 * cb)
    a2_ = 2.0 * (m**2 - 1.0 + 2.0 * m**2 * cb**2 + 2.0 * (b2 - c2) / b2 * ca**2 - 4.0 * p * ca * cb * cg
                 + 2.0 * (b2 - a2) / b2 * cg**2)
    a1 = 4.0 * (-m * (1.0 + m) * cb + 2.0 * a2 / b2 * cg**2 * cb - (1.0 - p) * ca * cg)
    a0 = (1.0 + m) ** 2 - 4.0 * a2 / b2 * cg**2
    return np.stack([a4, a3, a2_, a1, a0], axis=1)


def quartic_roots(coefficients: np.ndarray) -> np.ndarray:
    """(C, 4) complex roots of (C, 5) quartics (highest power first) from their
    companion matrices' eigenvalues, one batched LAPACK call; NaN for a quartic whose
    leading coefficient vanishes (a degenerate view: no seed from it)."""
    lead = coefficients[:, 0]
    usable = np.abs(lead) > 1e-12 * np.max(np.abs(coefficients), axis=1)
    roots = np.full((len(coefficients), 4), np.nan, dtype=complex)
    if usable.any():
        companion = np.zeros((int(usable.sum()), 4, 4))
        companion[:, 0] = -coefficients[usable, 1:] / lead[usable, None]
        companion[:, 1:, :3] = np.eye(3)
        roots[usable] = np.linalg.eigvals(companion)
    return roots


def poses_from_ratios(rays: np.ndarray, leds_in_node: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 4, 4) ``cam_from_node`` for (N,) real ratios v = s₃/s₁, each with its (N, 3, 3)
    rays and LEDs: u from Haralick's eq. 8, s₁ from eq. 5, then the rotation that best
    maps the LED triangle onto the points s·j (Kabsch/Umeyama: the SVD of the centred
    cross-covariance, with the sign fix of Umeyama 1991, eq. 39). A v that is not
    exactly a root gives the nearest rigid pose; NaN where eq. 8 or 5 is singular."""
    if not len(v):
        return np.zeros((0, 4, 4))
    j1, j2, j3 = rays[:, 0], rays[:, 1], rays[:, 2]
    p1, p2, p3 = leds_in_node[:, 0], leds_in_node[:, 1], leds_in_node[:, 2]
    ca, cb, cg = np.sum(j2 * j3, axis=1), np.sum(j1 * j3, axis=1), np.sum(j1 * j2, axis=1)
    a2, b2, c2 = np.sum((p2 - p3) ** 2, axis=1), np.sum((p1 - p3) ** 2, axis=1), np.sum((p1 - p2) ** 2, axis=1)
    m = (a2 - c2) / b2
    with np.errstate(all="ignore"):
        u = ((m - 1.0) * v**2 - 2.0 * m * cb * v + 1.0 + m) / (2.0 * (cg - v * ca))
        s1 = np.sqrt(b2 / (1.0 + v**2 - 2.0 * v * cb))
    points = np.stack([s1, u * s1, v * s1], axis=1)[:, :, None] * rays  # (N, 3, 3) in camera
    bad = ~np.all(np.isfinite(points.reshape(len(v), -1)), axis=1)
    points[bad] = 0.0
    centred_cam = points - points.mean(axis=1, keepdims=True)
    centred_node = leds_in_node - leds_in_node.mean(axis=1, keepdims=True)
    w, _, vt = np.linalg.svd(np.einsum("nki,nkj->nij", centred_cam, centred_node))
    flip = np.ones((len(v), 3))
    flip[:, 2] = np.sign(np.linalg.det(w @ vt))
    rotation = (w * flip[:, None, :]) @ vt
    poses = np.tile(np.eye(4), (len(v), 1, 1))
    poses[:, :3, :3] = rotation
    poses[:, :3, 3] = points.mean(axis=1) - np.einsum("nij,nj->ni", rotation, leds_in_node.mean(axis=1))
    poses[bad] = np.nan
    return poses
