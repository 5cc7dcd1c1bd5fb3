"""Relative pose of a node from its LED triplet: every P3P solution, a prior to pick
one, and a 6×6 covariance.

With exactly three points every P3P solution reprojects perfectly, so the choice needs
a prior that does not use ground truth. We use two physical facts:

1. The LEDs face the base, so the triplet's normal must point at the camera and all
   three LEDs must be in front of it; the range must respect the tether length between
   the two nodes (a chord is never longer than its arc).
2. A tether with bending stiffness bends smoothly: between two nodes the tangent turns
   about evenly on both sides of the chord. So node j's axis is predicted as node i's
   axis reflected about the chord from i to j, and the solution whose axis is closest
   to that prediction wins.

OpenCV 5 refuses 3 points in ``solvePnPGeneric(..., SOLVEPNP_P3P)`` (it asserts ≥ 4),
so we call ``cv2.solveP3P``, which returns the same set of up to four solutions.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from camchain.camera import CameraModel
from camchain.errors import ConfigError
from camchain.geometry import transform_points
from camchain.vision.pnp_covariance import pose_covariance

MAX_FACING_ANGLE_RAD = np.deg2rad(80.0)
# A tether bending smoothly never turns this far from the symmetric-bend prediction
# between two nodes a few metres apart (κ ≤ 0.3 /m over 4 m is 1.2 rad in all, shared
# between both ends); beyond it the triplet's correspondence is wrong.
MAX_PRIOR_COST_RAD = np.deg2rad(45.0)
# Where the view fixes the node's tilt (LEDs off the face-on plane: σ_tilt ≈ 0.2–0.4°),
# a solution's axis misses the smooth-bend prediction only by the bend's own asymmetry
# (measured ≤ 0.055 rad per span on random shapes 7 and 100; twice that allowed) plus 3 σ_tilt; a
# triplet whose blobs came from several nodes missed it by 0.5–0.8 rad. A face-on view
# (σ_tilt of degrees) keeps the 45° gate.
MAX_BEND_ASYMMETRY_PER_SPAN_RAD = 0.11
# Centroid noise outside this range is not a measurement (the detector's floor is 0.05
# px): 1/σ² would overflow to an infinitely confident link, or underflow to none.
SIGMA_PX_RANGE = (1e-6, 1e6)
MIN_PIXEL_SEPARATION_PX = 1e-6  # closer LED images are one point: no triangle to solve
# Every true P3P solution reprojects its three points exactly: measured ≤ 0.006 px over
# the 2650 solutions of rendered s-curve, corner and helix frames, ≤ 0.05 px over 50000
# random triangles inside the image. Outside it the solver's undistortion diverges and
# its roots miss by up to 500 px: those solved another problem. (1 px, not less, so a
# strongly distorted calibrated camera keeps its corners.)
MAX_P3P_RESIDUAL_PX = 1.0


@dataclass(frozen=True)
class PnpSolution:
    """The chosen relative pose of node j seen by node i's camera.

    cam_from_node : (4, 4) pose of node j in the camera's optical frame
    node_i_from_node_j : (4, 4) the same relative to camera node i's frame
    covariance : (6, 6) of node_i_from_node_j, gtsam tangent order (rotation, then
        translation), right perturbation (node_i_from_node_j · Exp(ξ))
    candidates : number of P3P solutions; plausible: how many passed the physical prior
    prior_cost_rad : angle between the chosen axis and the smooth-bend prediction
    runner_up_cost_rad : the same for the next plausible solution (inf if none)
    reprojection_px : RMS reprojection error of the chosen solution
    alternatives : every plausible solution as (node_i_from_node_j, covariance), best
        prior first (the chosen one is alternatives[0]); the chain solve may switch to
        another when the rest of the chain disagrees with the prior's choice
    """

    cam_from_node: np.ndarray
    node_i_from_node_j: np.ndarray
    covariance: np.ndarray
    candidates: int
    plausible: int
    prior_cost_rad: float
    runner_up_cost_rad: float
    reprojection_px: float
    alternatives: tuple[tuple[np.ndarray, np.ndarray], ...] = ()


def p3p_solutions(
    leds_in_node: np.ndarray, pixels_uv: np.ndarray, camera: CameraModel
) -> list[np.ndarray]:
    """Every P3P solution ``cam_from_node`` (4×4) for three LEDs and their pixels.

    leds_in_node : (3, 3) metres, node frame; pixels_uv : (3, 2) pixels. Wrong shapes
    or non-finite LED positions raise `ConfigError`; pixels P3P cannot use (see
    `p3p_degeneracy`) give no solution; so do the solver's roots that are not finite or
    do not reproject the pixels (``MAX_P3P_RESIDUAL_PX``).
    """
    leds, pixels = _check_p3p_input(leds_in_node, pixels_uv)
    if p3p_degeneracy(leds, pixels, camera):
        return []
    return _p3p_roots(leds, pixels, camera)


def _p3p_roots(leds: np.ndarray, pixels: np.ndarray, camera: CameraModel) -> list[np.ndarray]:
    """`p3p_solutions` of checked, non-degenerate input."""
    poses = _solve_p3p(leds, pixels, camera)
    return [pose for pose, ok in zip(poses, _reprojects(poses, leds, pixels, camera)) if ok]


def _solve_p3p(leds: np.ndarray, pixels: np.ndarray, camera: CameraModel) -> np.ndarray:
    """(n, 4, 4) every root ``cam_from_node`` cv2.solveP3P returns (n ≤ 4)."""
    n, rvecs, tvecs = cv2.solveP3P(np.ascontiguousarray(leds), np.ascontiguousarray(pixels).reshape(-1, 1, 2),
                                   camera.K, camera.dist, flags=cv2.SOLVEPNP_P3P)
    if not n:
        return np.zeros((0, 4, 4))
    return _poses(np.reshape(rvecs[:n], (n, 3)), np.reshape(tvecs[:n], (n, 3)))


def _poses(rotvecs: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """(n, 4, 4) poses from (n, 3) rotation vectors and (n, 3) translations: Rodrigues'
    formula R = I + sin θ [k]× + (1 − cos θ) [k]×², batched (a non-finite rotation
    vector gives a NaN pose)."""
    theta = np.sqrt(np.sum(rotvecs * rotvecs, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(theta[:, None] > 0, rotvecs / theta[:, None], 0.0)
    cross = np.zeros((len(rotvecs), 3, 3))
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    cross -= cross.transpose(0, 2, 1)
    poses = np.tile(np.eye(4), (len(rotvecs), 1, 1))
    poses[:, :3, :3] += np.sin(theta)[:, None, None] * cross + (1.0 - np.cos(theta))[:, None, None] * (cross @ cross)
    poses[:, :3, 3] = translations
    return poses


def _reprojects(cam_from_node: np.ndarray, leds: np.ndarray, pixels: np.ndarray, camera: CameraModel) -> np.ndarray:
    """(n,) True for each finite pose of (n, 4, 4) ``cam_from_node`` that puts the LEDs
    in front of the camera on their pixels, or behind it (not a reprojection question:
    solve_triplet rejects it)."""
    if not len(cam_from_node):
        return np.zeros(0, bool)
    finite = np.all(np.isfinite(cam_from_node.reshape(len(cam_from_node), 16)), axis=1)
    points_in_cam = np.einsum("nij,kj->nki", cam_from_node[:, :3, :3], leds) + cam_from_node[:, None, :3, 3]
    behind = np.any(points_in_cam[:, :, 2] <= 0, axis=1)
    with np.errstate(all="ignore"):
        residual = np.abs(camera.project(np.nan_to_num(points_in_cam.reshape(-1, 3))).reshape(
            len(cam_from_node), -1, 2) - pixels).max(axis=(1, 2))
        return finite & (behind | (residual <= MAX_P3P_RESIDUAL_PX))


#: Pixel jitter (in units of the centroid σ) that brings back a pair of P3P roots the
#: noise made complex, and the polish that fits them to the measured pixels.
ROOT_RECOVERY_JITTER_SIGMAS = 2.0
POLISH_ITERATIONS = 8
#: Near a double root the reprojection error has a flat valley along the tilt; roots
#: this close are one hypothesis (the tilt σ of such a view is several degrees).
SAME_SOLUTION_RAD, SAME_SOLUTION_M = np.deg2rad(2.0), 0.01


def near_double_roots(
    leds_in_node: np.ndarray, pixels_uv: np.ndarray, camera: CameraModel, sigma_px: np.ndarray,
    found: list[np.ndarray],
) -> list[np.ndarray]:
    """Poses P3P loses to noise near a double root, fitted to the pixels.

    Seen nearly face-on, two of P3P's roots lie close together (the tilt ambiguity,
    DOMAIN.md); centroid noise of a fraction of a pixel can make that pair complex and
    the solver returns neither, the true pose among them. Moving each pixel by
    ±`ROOT_RECOVERY_JITTER_SIGMAS`·σ brings the pair back; each such root is then
    polished by Gauss–Newton on the measured pixels and kept when it reprojects them
    within 3σ (RMS) and within ``MAX_P3P_RESIDUAL_PX`` (as a real root does) and is not
    one of ``found``. P3P has at most four roots, so at most
    4 − len(found) are returned, the best-fitting first.
    """
    leds = np.ascontiguousarray(leds_in_node, dtype=float)
    pixels = np.ascontiguousarray(pixels_uv, dtype=float)
    extra: list[np.ndarray] = []
    fits: list[float] = []
    if len(found) >= 4:
        return extra  # every root is real: none was lost
    rvecs, tvecs = [], []
    for k in range(3):
        for axis in range(2):
            for sign in (-1.0, 1.0):
                jittered = pixels.copy()
                jittered[k, axis] += sign * ROOT_RECOVERY_JITTER_SIGMAS * sigma_px[k]
                n, r, t = cv2.solveP3P(leds, jittered.reshape(-1, 1, 2), camera.K, camera.dist, flags=cv2.SOLVEPNP_P3P)
                rvecs += r[:n]
                tvecs += t[:n]
    roots = _poses(np.reshape(rvecs, (-1, 3)), np.reshape(tvecs, (-1, 3)))
    # One seed per cluster of the jittered problems' roots, none a root the measured
    # pixels have too: a root joins unless it is the same solution as one found or kept.
    roots = roots[np.all(np.isfinite(roots.reshape(len(roots), 16)), axis=1)]
    same = _same_solutions(roots, roots)
    new = ~_same_solutions(roots, np.asarray(found)).any(axis=1) if found else np.ones(len(roots), bool)
    kept: list[int] = []
    for i in np.flatnonzero(new):
        if not same[i, kept].any():
            kept.append(i)
    for pose in _polish_all(list(roots[kept]), leds, pixels, camera):
        if pose is None or _contains(found + extra, pose):
            continue
        residual = camera.project(transform_points(pose, leds)) - pixels
        fit = float(np.sqrt(np.mean(np.sum(residual**2, axis=1) / sigma_px**2)))
        if fit <= 3.0 and _reprojects(pose[None], leds, pixels, camera)[0]:  # a root's own contract too
            extra.append(pose)
            fits.append(fit)
    return [extra[i] for i in np.argsort(fits)[: 4 - len(found)]]


def _polish_all(
    seeds: list[np.ndarray], leds: np.ndarray, pixels: np.ndarray, camera: CameraModel
) -> list[np.ndarray | None]:
    """Damped Gauss–Newton on the reprojection error of every seed at once, right
    perturbation pose·Exp(ξ) (first order), ξ = (ω, v); None for a seed that leaves the
    space in front of the camera. (Batched: one projection and one 6×6 solve per step
    for all seeds, not one per seed.)"""
    if not seeds:
        return []
    poses = np.array(seeds, dtype=float)
    alive = np.ones(len(poses), dtype=bool)
    count = len(leds)
    # d(point in node)/dξ = [−[p]×, I] per LED: the same for every seed.
    d_pn = np.zeros((count, 3, 6))
    x, y, z = leds[:, 0], leds[:, 1], leds[:, 2]
    d_pn[:, 0, 1], d_pn[:, 0, 2] = z, -y
    d_pn[:, 1, 0], d_pn[:, 1, 2] = -z, x
    d_pn[:, 2, 0], d_pn[:, 2, 1] = y, -x
    d_pn[:, :, 3:] = np.eye(3)
    for _ in range(POLISH_ITERATIONS):
        alive &= np.all(np.isfinite(poses.reshape(len(poses), -1)), axis=1)
        points = np.einsum("sij,kj->ski", poses[:, :3, :3], leds) + poses[:, None, :3, 3]
        alive &= np.all(points[:, :, 2] > 1e-3, axis=1)
        live = np.flatnonzero(alive)
        if live.size == 0:
            break
        flat = points[live].reshape(-1, 3)
        residual = (camera.project(flat) - np.tile(pixels, (live.size, 1))).reshape(live.size, 2 * count)
        d_uv = camera.project_jacobian(flat).reshape(live.size, count, 2, 3)
        jac = np.einsum("skab,sbc,kcd->skad", d_uv, poses[live, :3, :3], d_pn).reshape(live.size, 2 * count, 6)
        normal = np.einsum("sai,saj->sij", jac, jac) + 1e-9 * np.eye(6)
        step, solvable = gauss_newton_steps(normal, -np.einsum("sai,sa->si", jac, residual))
        alive[live[~solvable]] = False
        poses[live] = poses[live] @ _poses(step[:, :3], step[:, 3:])
        if np.all(np.linalg.norm(step, axis=1) < 1e-8):
            break
    return [poses[k] if alive[k] else None for k in range(len(poses))]


def gauss_newton_steps(normal: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve each (6, 6) normal system of the stack for its step; (S, 6) steps and (S,)
    solvable. A seed whose system is singular in floating point (its LEDs a hair in
    front of the lens, where the distortion polynomial's Jacobian reaches 1e17) gets a
    zero step and solvable False: it is dropped, not the frame. One batched solve when
    every system is regular, so the steps are the same bits as before."""
    try:
        return np.linalg.solve(normal, rhs[:, :, None])[:, :, 0], np.ones(len(normal), bool)
    except np.linalg.LinAlgError:
        steps, solvable = np.zeros_like(rhs), np.ones(len(normal), bool)
        for k in range(len(normal)):
            try:
                steps[k] = np.linalg.solve(normal[k], rhs[k])
            except np.linalg.LinAlgError:
                solvable[k] = False
        return steps, solvable


def _same_solutions(a: np.ndarray, b: np.ndarray, within: tuple[float, float] | None = None) -> np.ndarray:
    """(len(a), len(b)) True where poses a[i] and b[j] (4×4 each) are one solution: within
    (rotation angle, distance), ``SAME_SOLUTION_RAD`` and ``SAME_SOLUTION_M`` by default."""
    max_rad, max_m = within or (SAME_SOLUTION_RAD, SAME_SOLUTION_M)
    if not len(a) or not len(b):
        return np.zeros((len(a), len(b)), bool)
    # angle of aᵀ·b: cos θ = (tr − 1)/2, tr(AᵀB) = Σ A_ij B_ij
    cos_angle = (np.einsum("nij,mij->nm", a[:, :3, :3], b[:, :3, :3]) - 1.0) / 2.0
    distance = np.linalg.norm(a[:, None, :3, 3] - b[None, :, :3, 3], axis=2)
    return (np.arccos(np.clip(cos_angle, -1.0, 1.0)) < max_rad) & (distance < max_m)


def _contains(poses: list[np.ndarray], pose: np.ndarray, within: tuple[float, float] | None = None) -> bool:
    """True when one of ``poses`` is the same solution as ``pose`` (`_same_solutions`)."""
    return bool(poses) and bool(_same_solutions(np.asarray(poses), pose[None], within).any())


def p3p_degeneracy(leds_in_node: np.ndarray, pixels_uv: np.ndarray, camera: CameraModel) -> str:
    """Why P3P has no solution for these (3, 2) pixels, or "" when it may have one:
    non-finite pixels, pixels far outside the image (where the distortion model has no
    meaning), or two LED images on one point."""
    pixels = np.asarray(pixels_uv, dtype=float)
    if not np.all(np.isfinite(pixels)):
        return "LED pixels are not finite"
    size = np.array([camera.width, camera.height], dtype=float)
    if np.any(pixels < -size) or np.any(pixels > 2.0 * size):
        return "LED pixels lie far outside the image"
    edges = pixels - pixels[_NEXT]
    if np.sqrt(np.min(np.sum(edges * edges, axis=1))) < MIN_PIXEL_SEPARATION_PX:
        return "two LED pixels coincide"
    return ""


_NEXT = [1, 2, 0]  # each corner's successor round the triangle


def _check_p3p_input(leds_in_node: np.ndarray, pixels_uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) LED positions and (3, 2) pixels as float arrays, or `ConfigError`."""
    leds = _float_array(leds_in_node, (3, 3), "leds_in_node")
    pixels = _float_array(pixels_uv, (3, 2), "pixels_uv")
    if not np.all(np.isfinite(leds)):
        raise ConfigError("leds_in_node must be finite")
    edges = leds - leds[_NEXT]
    a, b = leds[1] - leds[0], leds[2] - leds[0]
    normal = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    area = 0.5 * np.sqrt(normal @ normal)
    if not area > 1e-3 * np.max(np.sum(edges * edges, axis=1)):
        raise ConfigError("leds_in_node must form a triangle (they are coincident or collinear)")
    return leds, pixels


def _float_array(value: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a {shape} array of numbers ({exc})") from None
    if array.shape != shape:
        raise ConfigError(f"{name} must have shape {shape}, got {array.shape}")
    return array


def _check_sigma(sigma_px: np.ndarray) -> np.ndarray:
    """(3,) centroid noise, pixels, within SIGMA_PX_RANGE, or `ConfigError`."""
    sigma = _float_array(sigma_px, (3,), "sigma_px")
    lo, hi = SIGMA_PX_RANGE
    if not np.all((sigma >= lo) & (sigma <= hi)):
        raise ConfigError(f"sigma_px must be finite and in [{lo:g}, {hi:g}] px, got {sigma}")
    return sigma


#: A sight line must pass this far inside the node's body to count as blocked by it,
#: so centroid noise on a grazing view does not reject the true solution.
SELF_OCCLUSION_MARGIN_M = 0.003


def hidden_by_own_body(
    cam_from_node: np.ndarray, leds_in_node: np.ndarray, body_radius_m: float, body_length_m: float
) -> bool:
    """True when the node's own body (a cylinder about its x axis) stands between the
    camera and one of its LEDs in this pose: a P3P solution that hides an LED the
    camera saw is not physical (an LED on a standoff forward of the body is seen only
    from where the body leaves it in view).

    The segment p + t·(c − p), t in (0, 1], from LED p to the camera c (node frame)
    meets the infinite cylinder y² + z² < r² for t in [t1, t2] (a quadratic) and the
    slab |x| < L/2 for t in [tx1, tx2]; it is blocked when the three intervals overlap.
    """
    rotation, t = cam_from_node[:3, :3], cam_from_node[:3, 3]
    cam_in_node = -rotation.T @ t
    radius = body_radius_m - SELF_OCCLUSION_MARGIN_M
    half = body_length_m / 2.0 - SELF_OCCLUSION_MARGIN_M
    for p in np.asarray(leds_in_node, dtype=float):
        d = cam_in_node - p
        a = d[1] ** 2 + d[2] ** 2
        b = 2.0 * (p[1] * d[1] + p[2] * d[2])
        c = p[1] ** 2 + p[2] ** 2 - radius**2
        disc = b * b - 4.0 * a * c
        if a <= 0.0 or disc <= 0.0:
            continue  # the sight line runs along the axis or misses the cylinder
        t1, t2 = (-b - np.sqrt(disc)) / (2 * a), (-b + np.sqrt(disc)) / (2 * a)
        if abs(d[0]) > 1e-12:
            tx = sorted(((-half - p[0]) / d[0], (half - p[0]) / d[0]))
        elif abs(p[0]) < half:
            tx = [-np.inf, np.inf]
        else:
            continue
        if max(t1, tx[0], 1e-9) < min(t2, tx[1], 1.0):
            return True
    return False


def smooth_bend_axis(node_i_from_node_j_translation: np.ndarray) -> np.ndarray:
    """Predicted x axis of node j in node i's frame: x_i reflected about the chord."""
    chord = node_i_from_node_j_translation / np.linalg.norm(node_i_from_node_j_translation)
    x_i = np.array([1.0, 0.0, 0.0])
    return 2.0 * np.dot(chord, x_i) * chord - x_i


def _bend_gate_rad(cam_from_node: np.ndarray, leds: np.ndarray, camera: CameraModel, sigma_px: np.ndarray,
                   spans: int | None) -> float:
    """The largest smooth-bend prior cost a plausible solution may have."""
    if spans is None:
        return float(MAX_PRIOR_COST_RAD)
    return float(min(MAX_PRIOR_COST_RAD, MAX_BEND_ASYMMETRY_PER_SPAN_RAD * spans + 3.0 * _tilt_sigma_rad(
        cam_from_node, leds, camera, sigma_px)))


def _tilt_sigma_rad(cam_from_node: np.ndarray, leds: np.ndarray, camera: CameraModel, sigma_px: np.ndarray) -> float:
    cov = pose_covariance(cam_from_node, leds, camera, sigma_px)
    return float(np.sqrt(max(cov[1, 1], cov[2, 2])))  # about node j's y and z


def solve_triplet(
    leds_in_node: np.ndarray,
    pixels_uv: np.ndarray,
    sigma_px: np.ndarray,
    camera: CameraModel,
    node_from_cam: np.ndarray,
    max_range_m: float,
    min_range_m: float = 0.0,
    body_m: tuple[float, float] | None = None,
    spans: int | None = None,
    recover_roots: bool = True,
    led_sigma_m: float = 0.0,
    roots: list[np.ndarray] | None = None,
) -> tuple[PnpSolution | None, str]:
    """Choose and return the pose of a triplet, or (None, reason).

    ``min_range_m``/``max_range_m`` bound the distance between the two node centres.
    ``body_m``: (radius, length) of the seen node's body, to reject solutions in which
    it would hide one of its own LEDs (`hidden_by_own_body`); None skips the test.
    ``spans``: how many node spacings apart the two nodes are, to tighten the bend gate
    where the view fixes the tilt (`MAX_BEND_ASYMMETRY_PER_SPAN_RAD`); None keeps 45°.
    ``recover_roots``: also try the roots noise made complex (`near_double_roots`).
    ``roots``: these pixels' `p3p_solutions` when the caller has them already.
    ``led_sigma_m``: the LEDs' stated calibration σ (per axis), in the covariance, which
    is `pose_covariance` widened where the view is face-on (first order fails there).
    Invalid arguments (shapes, σ, LED positions, range bounds) raise `ConfigError`;
    pixels P3P cannot use give (None, "rejected: no P3P solution (why)").
    """
    leds_in_node, pixels_uv = _check_p3p_input(leds_in_node, pixels_uv)
    _check_sigma(sigma_px)
    if np.isnan(min_range_m) or np.isnan(max_range_m):
        raise ConfigError(f"range bounds must be numbers, got {min_range_m}..{max_range_m} m")
    degenerate = p3p_degeneracy(leds_in_node, pixels_uv, camera)
    if degenerate:
        return None, f"rejected: no P3P solution ({degenerate})"
    solutions = list(roots) if roots is not None else _p3p_roots(leds_in_node, pixels_uv, camera)
    if recover_roots:
        solutions += near_double_roots(leds_in_node, pixels_uv, camera, np.asarray(sigma_px, float), solutions)
    if not solutions:
        return None, "rejected: no P3P solution"
    scored, beyond = [], []
    for cam_from_node in solutions:
        node_i_from_node_j = _physical(cam_from_node, leds_in_node, node_from_cam, (min_range_m, max_range_m), body_m)
        if node_i_from_node_j is None:
            continue
        predicted = smooth_bend_axis(node_i_from_node_j[:3, 3])
        cost = float(np.arccos(np.clip(node_i_from_node_j[:3, 0] @ predicted, -1, 1)))
        if cost > MAX_PRIOR_COST_RAD:
            continue
        loose = spans is not None and cost > MAX_BEND_ASYMMETRY_PER_SPAN_RAD * spans and cost > _bend_gate_rad(
            cam_from_node, leds_in_node, camera, sigma_px, spans)
        (beyond if loose else scored).append((cost, cam_from_node, node_i_from_node_j))
    # The tight gate chooses among solutions; it never rejects the last one the 45° gate
    # lets through (it did, wrongly, on held-out shapes 104 and 114: the face-on ring's
    # tilt σ from the linearisation is optimistic near the double root).
    scored = scored or beyond
    if not scored:
        return None, "rejected: no P3P solution faces the camera, within reach, with a plausible bend"
    scored.sort(key=lambda s: s[0])
    return _solution(scored, leds_in_node, pixels_uv, sigma_px, camera, led_sigma_m, len(solutions)), ""


def _physical(cam_from_node: np.ndarray, leds_in_node: np.ndarray, node_from_cam: np.ndarray,
              range_m: tuple[float, float], body_m: tuple[float, float] | None) -> np.ndarray | None:
    """node_i_from_node_j of a P3P root that is physical (every LED in front of the
    camera and facing it, the node's body hiding none, the range within ``range_m`` =
    (nearest, farthest)), else None; the bend is not judged here."""
    points_in_cam = transform_points(cam_from_node, leds_in_node)
    if np.any(points_in_cam[:, 2] <= 0):
        return None
    # Every LED faces the node's −x (the base) whatever the layout, and emits
    # nothing behind it: the camera must lie within MAX_FACING_ANGLE_RAD of −x.
    normal_in_cam = -cam_from_node[:3, 0]
    to_camera = -cam_from_node[:3, 3] / np.linalg.norm(cam_from_node[:3, 3])
    if np.arccos(np.clip(normal_in_cam @ to_camera, -1, 1)) > MAX_FACING_ANGLE_RAD:
        return None
    if body_m is not None and hidden_by_own_body(cam_from_node, leds_in_node, *body_m):
        return None
    node_i_from_node_j = node_from_cam @ cam_from_node
    if not range_m[0] <= np.linalg.norm(node_i_from_node_j[:3, 3]) <= range_m[1]:
        return None
    return node_i_from_node_j


def physical_roots(
    leds_in_node: np.ndarray, pixels_uv: np.ndarray, camera: CameraModel, node_from_cam: np.ndarray,
    range_m: tuple[float, float], body_m: tuple[float, float] | None = None,
) -> list[np.ndarray]:
    """node_i_from_node_j (4×4) of every exact P3P root of these pixels that is physical
    (`solve_triplet`'s hard tests), whatever its bend: the hypotheses the pixels of one
    triplet cannot tell apart (a face-on triangle seen obliquely has two, mirror images
    in tilt, DOMAIN.md). ``range_m``: (nearest, farthest) node-to-node distance, m."""
    leds, pixels = _check_p3p_input(leds_in_node, pixels_uv)
    if p3p_degeneracy(leds, pixels, camera):
        return []
    out = (_physical(pose, leds, node_from_cam, range_m, body_m) for pose in _p3p_roots(leds, pixels, camera))
    return [pose for pose in out if pose is not None]


def _solution(
    scored: list[tuple[float, np.ndarray, np.ndarray]], leds_in_node: np.ndarray, pixels_uv: np.ndarray,
    sigma_px: np.ndarray, camera: CameraModel, led_sigma_m: float, candidates: int,
) -> PnpSolution:
    """The best of the plausible solutions (cost, cam_from_node, node_i_from_node_j),
    sorted, with the others as its alternatives."""
    cost, cam_from_node, node_i_from_node_j = scored[0]
    residual = camera.project(transform_points(cam_from_node, leds_in_node)) - pixels_uv
    covariance = pose_covariance(cam_from_node, leds_in_node, camera, sigma_px, led_sigma_m, widen=True)
    alternatives = [(node_i_from_node_j, covariance)] + [
        (alt, pose_covariance(cam_alt, leds_in_node, camera, sigma_px, led_sigma_m, widen=True))
        for _, cam_alt, alt in scored[1:]
    ]
    return PnpSolution(
        cam_from_node=cam_from_node,
        node_i_from_node_j=node_i_from_node_j,
        covariance=covariance,
        candidates=candidates,
        plausible=len(scored),
        prior_cost_rad=cost,
        runner_up_cost_rad=scored[1][0] if len(scored) > 1 else float("inf"),
        reprojection_px=float(np.sqrt(np.mean(residual**2))),
        alternatives=tuple(alternatives),
    )
