"""The covariance of a triplet's P3P pose: first order, with the LEDs' calibration
error, and widened where the view is too nearly face-on for first order to hold.

Three points give six equations for six unknowns, so the linearised covariance
(JᵀWJ)⁻¹ always exists; but for a face-on triplet the tilt moves the pixels only to
second order (a tilt α foreshortens the ring by 1 − cos α ≈ α²/2), and there the
linearisation at the chosen root is badly optimistic. Measured on held-out shape 104
with the default hardware error (LEDs 0.5 mm off their spec): 1-m links were 17° off in
tilt (median) while the linearisation stated 3.3°.

So each rotation axis a gets the extent of its likelihood rather than its curvature:
along a, with the other five coordinates profiled out (projection P⊥ onto the whitened
complement of their Jacobian columns), the pixel change is uα + wα² with
u = P⊥J_a and w = ½P⊥∂²π/∂α²; the 1-σ extent is where |uα + wα²|² = 1 (a quartic), on
the worse side. For a clearly tilted view u dominates and this is the first-order σ;
for a face-on one it is √(2/|2w|), and from a root of the mirrored pair the extent
reaches past the face-on pose to the other root, as the pixels cannot tell them apart.
This is the profile-likelihood interval (e.g. Pawitan, *In All Likelihood*, 2001,
§2.6) with the profile taken to second order along a and first order across it.
"""

from __future__ import annotations

import numpy as np

from camchain.camera import CameraModel
from camchain.geometry import rotation_from_rotvec, transform_points

#: The physical prior's information floor (a triplet faces the camera, so its tilt is
#: within ±80°; the node is within a few metres): a view that is exactly degenerate
#: (LEDs nearly collinear in the image) stays finite and well-posed.
PRIOR_SIGMA_ROT_RAD = 0.7
PRIOR_SIGMA_TRANS_M = 2.0
_SECOND_DIFFERENCE_STEP_RAD = 0.02


def reprojection_jacobian(
    cam_from_node: np.ndarray, leds_in_node: np.ndarray, camera: CameraModel
) -> np.ndarray:
    """d(pixels)/dξ, (2K, 6), for cam_from_node·Exp(ξ), ξ = (ω, v), analytic.

    A point p in the node frame moves by ω×p + v under the right perturbation, i.e.
    d(point_in_node)/dξ = [−[p]×, I]; chained through R and the projection Jacobian.
    """
    rotation = cam_from_node[:3, :3]
    leds = np.asarray(leds_in_node, dtype=float)
    points_in_cam = transform_points(cam_from_node, leds)
    d_uv_d_pc = camera.project_jacobian(points_in_cam)  # (K, 2, 3)
    d_pn = np.zeros((len(leds), 3, 6))  # [−[p]×, I] per LED
    x, y, z = leds[:, 0], leds[:, 1], leds[:, 2]
    d_pn[:, 0, 1], d_pn[:, 0, 2] = z, -y
    d_pn[:, 1, 0], d_pn[:, 1, 2] = -z, x
    d_pn[:, 2, 0], d_pn[:, 2, 1] = y, -x
    d_pn[:, :, 3:] = np.eye(3)
    return np.einsum("kab,bc,kcd->kad", d_uv_d_pc, rotation, d_pn).reshape(-1, 6)


def _whitener(
    cam_from_node: np.ndarray, leds: np.ndarray, camera: CameraModel, sigma_px: np.ndarray, led_sigma_m: float
) -> np.ndarray:
    """(2K, 2K) block-diagonal W^½ with, per LED, covariance σ_px²I + σ_LED²·AAᵀ, A the
    pixel Jacobian of the LED's position (its calibration error seen through the lens)."""
    d_uv_d_pc = camera.project_jacobian(transform_points(cam_from_node, leds))
    d_uv_d_led = d_uv_d_pc @ cam_from_node[:3, :3]  # (K, 2, 3)
    sigma = np.asarray(sigma_px, dtype=float)
    cov = sigma[:, None, None] ** 2 * np.eye(2) + led_sigma_m**2 * d_uv_d_led @ d_uv_d_led.transpose(0, 2, 1)
    # inverse of the 2×2 Cholesky factor [[l11, 0], [l21, l22]], per LED
    l11 = np.sqrt(cov[:, 0, 0])
    l21 = cov[:, 1, 0] / l11
    l22 = np.sqrt(cov[:, 1, 1] - l21**2)
    whitener = np.zeros((2 * len(leds), 2 * len(leds)))
    for k in range(len(leds)):
        whitener[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[1.0 / l11[k], 0.0], [-l21[k] / (l11[k] * l22[k]), 1.0 / l22[k]]]
    return whitener


def _linear(cam_from_node, leds_in_node, camera, sigma_px, led_sigma_m):  # type: ignore[no-untyped-def]
    leds = np.asarray(leds_in_node, dtype=float)
    whitener = _whitener(cam_from_node, leds, camera, sigma_px, led_sigma_m)
    jac = whitener @ reprojection_jacobian(cam_from_node, leds, camera)
    info = jac.T @ jac + np.diag([1.0 / PRIOR_SIGMA_ROT_RAD**2] * 3 + [1.0 / PRIOR_SIGMA_TRANS_M**2] * 3)
    cov = np.linalg.inv(info)
    return 0.5 * (cov + cov.T), jac, whitener


def likelihood_extent_rad(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per row of ``u``, ``w`` ((A, n), or (n,) for one axis): the larger |α| of the two
    nearest roots (one each side) of |uα + wα²|² = 1, capped at `PRIOR_SIGMA_ROT_RAD`
    (also where a side has no root)."""
    u, w = np.atleast_2d(u), np.atleast_2d(w)
    # α⁴|w|² + 2α³u·w + α²|u|² − 1 = 0, scaled monic: its companion matrix's eigenvalues.
    a4, a3, a2 = np.einsum("ij,ij->i", w, w), 2.0 * np.einsum("ij,ij->i", u, w), np.einsum("ij,ij->i", u, u)
    extents = np.full(len(u), PRIOR_SIGMA_ROT_RAD)
    quartic = a4 > 1e-12 * np.maximum(a2, 1.0)
    coefficients = np.stack([a3, a2, np.zeros_like(a2), -np.ones_like(a2)], axis=1)[quartic] / a4[quartic, None]
    quartic_roots = iter(np.linalg.eigvals(np.array([_companion(c) for c in coefficients]))) if quartic.any() \
        else iter(())
    for k in range(len(u)):
        if quartic[k]:
            roots = next(quartic_roots)
        elif a2[k] > 0:
            roots = np.array([1.0, -1.0]) / np.sqrt(a2[k])
        else:
            continue
        real = roots[np.abs(roots.imag) < 1e-9].real
        positive, negative = real[real > 0], -real[real < 0]
        if positive.size and negative.size:
            extents[k] = min(max(positive.min(), negative.min()), PRIOR_SIGMA_ROT_RAD)
    return extents if extents.size > 1 else extents[0]


def _companion(coefficients: np.ndarray) -> np.ndarray:
    """Companion matrix of the monic polynomial x⁴ + c₀x³ + c₁x² + c₂x + c₃."""
    companion = np.zeros((4, 4))
    companion[0] = -coefficients
    companion[1:, :3] = np.eye(3)
    return companion


#: The six turns (±step about each rotation axis) for the second differences.
_TURNS = np.array([rotation_from_rotvec(sign * _SECOND_DIFFERENCE_STEP_RAD * np.eye(3)[axis])
                   for axis in range(3) for sign in (1.0, -1.0)])


def pose_covariance(
    cam_from_node: np.ndarray,
    leds_in_node: np.ndarray,
    camera: CameraModel,
    sigma_px: np.ndarray,
    led_sigma_m: float = 0.0,
    *,
    widen: bool = False,
) -> np.ndarray:
    """6×6 covariance of the pose (gtsam tangent order ω, v): first order, (JᵀWJ)⁻¹ with W
    from the centroid noise ``sigma_px`` and the LEDs' calibration σ ``led_sigma_m`` (per
    axis); with ``widen``, each rotation axis's variance widened to its likelihood extent
    (`likelihood_extent_rad`, see the module docstring) where that is wider."""
    leds = np.asarray(leds_in_node, dtype=float)
    cov, jac, whitener = _linear(cam_from_node, leds, camera, sigma_px, led_sigma_m)
    if not widen:
        return cov
    # The LEDs under no turn and under each of the six, projected at once.
    turned = np.einsum("ij,sjk,lk->sli", cam_from_node[:3, :3], _TURNS, leds) + cam_from_node[:3, 3]
    pixels = camera.project(np.vstack([transform_points(cam_from_node, leds), turned.reshape(-1, 3)]))
    pixels = pixels.reshape(7, -1)
    second = (pixels[1::2] + pixels[2::2] - 2.0 * pixels[0]) / _SECOND_DIFFERENCE_STEP_RAD**2  # (3, 2K)
    u, w = np.empty((3, len(jac))), np.empty((3, len(jac)))
    for axis in range(3):
        others = np.delete(jac, axis, axis=1)
        coefficients = np.linalg.lstsq(others, np.column_stack([jac[:, axis], whitener @ second[axis]]), rcond=None)[0]
        u[axis], w[axis] = (np.column_stack([jac[:, axis], whitener @ second[axis]]) - others @ coefficients).T
    extents = likelihood_extent_rad(u, 0.5 * w)
    for axis in range(3):
        if extents[axis] ** 2 > cov[axis, axis]:
            cov[axis, axis] = extents[axis] ** 2  # adds independent variance along this axis: still PSD
    return cov


# --- many poses at once ----------------------------------------------------------------
def pose_covariances(
    cam_from_node: np.ndarray,
    leds_in_node: np.ndarray,
    camera: CameraModel,
    sigma_px: np.ndarray,
    led_sigma_m: np.ndarray | float = 0.0,
    *,
    widen: bool = False,
    exact: bool = True,
) -> np.ndarray:
    """`pose_covariance` of N poses at once, (N, 6, 6), bit for bit: the same operations
    on stacked arrays (stacked matmul and LAPACK calls give each slice the bits of the
    single call; only the small least-squares fits stay one call per pose and axis).
    ``exact=False``: those fits stacked too (one QR of every pose's and axis's five
    other columns), the same to rounding, not to the bit.

    cam_from_node : (N, 4, 4); leds_in_node : (N, K, 3) metres, node frame; sigma_px :
    (N, K) pixels; led_sigma_m : (N,) or a scalar, metres per axis.
    """
    poses = np.asarray(cam_from_node, dtype=float).reshape(-1, 4, 4)
    if len(poses) == 0:
        return np.zeros((0, 6, 6))
    leds = np.asarray(leds_in_node, dtype=float).reshape(len(poses), -1, 3)
    count, k = len(poses), leds.shape[1]
    rotation = poses[:, :3, :3]
    points_in_cam = leds @ rotation.transpose(0, 2, 1) + poses[:, None, :3, 3]  # transform_points
    d_uv_d_pc = camera.project_jacobian(points_in_cam.reshape(-1, 3)).reshape(count, k, 2, 3)
    whitener = _whiteners(d_uv_d_pc, rotation, sigma_px, led_sigma_m)  # (N, 2K, 2K)
    d_pn = np.zeros((count, k, 3, 6))  # [−[p]×, I] per LED, as in reprojection_jacobian
    x, y, z = leds[..., 0], leds[..., 1], leds[..., 2]
    d_pn[..., 0, 1], d_pn[..., 0, 2], d_pn[..., 1, 0], d_pn[..., 1, 2], d_pn[..., 2, 0], d_pn[..., 2, 1] = \
        z, -y, -z, x, y, -x
    d_pn[..., :, 3:] = np.eye(3)
    # einsum with an outer batch index sums each slice in the single call's order
    jac = whitener @ np.einsum("nkab,nbc,nkcd->nkad", d_uv_d_pc, rotation, d_pn).reshape(count, 2 * k, 6)
    info = jac.transpose(0, 2, 1) @ jac + np.diag([1.0 / PRIOR_SIGMA_ROT_RAD**2] * 3 + [1.0 / PRIOR_SIGMA_TRANS_M**2] * 3)
    cov = np.linalg.inv(info)
    cov = 0.5 * (cov + cov.transpose(0, 2, 1))
    if not widen:
        return cov
    turned = np.einsum("nij,sjk,nlk->nsli", rotation, _TURNS, leds) + poses[:, None, None, :3, 3]
    pixels = camera.project(np.concatenate([points_in_cam[:, None], turned], axis=1).reshape(-1, 3))
    pixels = pixels.reshape(count, 7, 2 * k)
    second = (pixels[:, 1::2] + pixels[:, 2::2] - 2.0 * pixels[:, :1]) / _SECOND_DIFFERENCE_STEP_RAD**2  # (N, 3, 2K)
    if not exact:
        return _widened(cov, jac, whitener, second)
    u, w = np.empty((count, 3, 2 * k)), np.empty((count, 3, 2 * k))
    for axis in range(3):
        others = np.delete(jac, axis, axis=2)
        for n in range(count):  # matrix·vector as in pose_covariance (a stacked one rounds otherwise)
            rhs = np.column_stack([jac[n, :, axis], whitener[n] @ second[n, axis]])
            coefficients = np.linalg.lstsq(others[n], rhs, rcond=None)[0]
            u[n, axis], w[n, axis] = (rhs - others[n] @ coefficients).T
    extents = likelihood_extents_rad(u.reshape(-1, 2 * k), 0.5 * w.reshape(-1, 2 * k)).reshape(count, 3)
    # Squared one by one: a scalar's ** (libm pow) and an array's (x·x) differ in the last bit.
    variance = np.array([e**2 for e in extents.ravel()]).reshape(count, 3)
    axes = np.arange(3)
    cov[:, axes, axes] = np.maximum(cov[:, axes, axes], variance)  # widen only: still PSD
    return cov


def _widened(cov: np.ndarray, jac: np.ndarray, whitener: np.ndarray, second: np.ndarray) -> np.ndarray:
    """`pose_covariances`' widening with every least-squares fit in one batch: per pose
    and rotation axis a, u and w are J_a and W^½·∂²π/∂α² with their projection onto the
    other five columns removed (P⊥ = I − QQᵀ, Q from the QR of those columns)."""
    count, rows = jac.shape[:2]
    others = np.stack([np.delete(jac, axis, axis=2) for axis in range(3)], axis=1)  # (N, 3, 2K, 5)
    rhs = np.stack([jac.transpose(0, 2, 1)[:, :3], np.einsum("nij,naj->nai", whitener, second)], axis=3)  # (N, 3, 2K, 2)
    q = np.linalg.qr(others.reshape(-1, rows, 5))[0].reshape(count, 3, rows, 5)
    residual = rhs - q @ (q.transpose(0, 1, 3, 2) @ rhs)
    extents = likelihood_extents_rad(residual[..., 0].reshape(-1, rows), 0.5 * residual[..., 1].reshape(-1, rows))
    axes = np.arange(3)
    cov[:, axes, axes] = np.maximum(cov[:, axes, axes], extents.reshape(count, 3) ** 2)  # widen only: still PSD
    return cov


def _whiteners(
    d_uv_d_pc: np.ndarray, rotation: np.ndarray, sigma_px: np.ndarray, led_sigma_m: np.ndarray | float
) -> np.ndarray:
    """(N, 2K, 2K) block-diagonal W^½ of `_whitener`, for N poses."""
    count, k = d_uv_d_pc.shape[:2]
    d_uv_d_led = d_uv_d_pc @ rotation[:, None]  # (N, K, 2, 3)
    sigma = np.asarray(sigma_px, dtype=float).reshape(count, k)
    led_sigma = np.broadcast_to(np.asarray(led_sigma_m, dtype=float), (count,))
    cov = sigma[..., None, None] ** 2 * np.eye(2) + led_sigma[:, None, None, None] ** 2 * d_uv_d_led @ \
        d_uv_d_led.transpose(0, 1, 3, 2)
    l11 = np.sqrt(cov[..., 0, 0])
    l21 = cov[..., 1, 0] / l11
    l22 = np.sqrt(cov[..., 1, 1] - l21**2)
    whitener = np.zeros((count, 2 * k, 2 * k))
    rows = 2 * np.arange(k)
    whitener[:, rows, rows] = 1.0 / l11
    whitener[:, rows + 1, rows] = -l21 / (l11 * l22)
    whitener[:, rows + 1, rows + 1] = 1.0 / l22
    return whitener


def likelihood_extents_rad(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(A,) `likelihood_extent_rad` of every row of (A, n) ``u``, ``w``, without a loop
    over the rows."""
    a4, a3, a2 = np.einsum("ij,ij->i", w, w), 2.0 * np.einsum("ij,ij->i", u, w), np.einsum("ij,ij->i", u, u)
    roots = np.full((len(u), 4), np.nan, dtype=complex)
    quartic = a4 > 1e-12 * np.maximum(a2, 1.0)
    if quartic.any():
        companion = np.zeros((int(quartic.sum()), 4, 4))
        companion[:, 0] = -np.stack([a3, a2, np.zeros_like(a2), -np.ones_like(a2)], axis=1)[quartic] / a4[quartic, None]
        companion[:, 1:, :3] = np.eye(3)
        roots[quartic] = np.linalg.eigvals(companion)
    quadratic = ~quartic & (a2 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        roots[quadratic, :2] = np.array([1.0, -1.0]) / np.sqrt(a2[quadratic, None])
        real = np.where(np.abs(roots.imag) < 1e-9, roots.real, np.nan)
    positive = np.min(np.where(real > 0, real, np.inf), axis=1)
    negative = np.min(np.where(real < 0, -real, np.inf), axis=1)
    sided = np.isfinite(positive) & np.isfinite(negative)
    return np.where(sided, np.minimum(np.maximum(positive, negative), PRIOR_SIGMA_ROT_RAD), PRIOR_SIGMA_ROT_RAD)
