"""A frame's triplet candidates solved together: `solve_triplet`'s physical prior and
`near_double_roots`' recovery on stacked arrays.

The per-triplet path (`camchain.vision.pnp`) pays numpy's call overhead once per
candidate and per P3P root: a frame of 25 candidates spent ~20 ms around 0.3 ms of
``cv2.solveP3P``. Here every root of every candidate goes through each test at once
(in front, facing, own-body occlusion, reach, smooth-bend cost), the covariances of
the survivors are one batch (`pose_covariances`), and the jittered-pixel recovery
polishes all retried candidates' seeds in one Gauss–Newton. The roots themselves are
still ``cv2.solveP3P``'s, so the poses are the same (to rounding, ~1e-12); the
reasons and choices are the same as `solve_triplet`'s.
"""

from __future__ import annotations

import cv2
import numpy as np

from camchain.camera import CameraModel
from camchain.vision.pnp import (
    MAX_BEND_ASYMMETRY_PER_SPAN_RAD,
    MAX_FACING_ANGLE_RAD,
    MAX_P3P_RESIDUAL_PX,
    MAX_PRIOR_COST_RAD,
    MIN_PIXEL_SEPARATION_PX,
    POLISH_ITERATIONS,
    ROOT_RECOVERY_JITTER_SIGMAS,
    SELF_OCCLUSION_MARGIN_M,
    PnpSolution,
    _poses,
    _same_solutions,
    gauss_newton_steps,
    smooth_bend_axis,
)
from camchain.vision.pnp_covariance import pose_covariances

_NEXT = [1, 2, 0]


def degeneracies(pixels_uv: np.ndarray, camera: CameraModel) -> list[str]:
    """`p3p_degeneracy` of (C, 3, 2) pixel triples at once: per triple its reason or ""."""
    pixels = np.asarray(pixels_uv, dtype=float).reshape(-1, 3, 2)
    size = np.array([camera.width, camera.height], dtype=float)
    finite = np.all(np.isfinite(pixels), axis=(1, 2))
    with np.errstate(invalid="ignore"):
        far = np.any((pixels < -size) | (pixels > 2.0 * size), axis=(1, 2))
        edges = pixels - pixels[:, _NEXT]
        close = np.sqrt(np.min(np.sum(edges * edges, axis=2), axis=1)) < MIN_PIXEL_SEPARATION_PX
    return ["LED pixels are not finite" if not f else "LED pixels lie far outside the image" if x
            else "two LED pixels coincide" if c else "" for f, x, c in zip(finite, far, close)]


def p3p_roots(leds_in_node: np.ndarray, pixels_uv: np.ndarray, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Every ``cv2.solveP3P`` root of C (3, 3) LED / (3, 2) pixel triples (checked and
    non-degenerate): (R, 4, 4) ``cam_from_node`` and (R,) the triple each belongs to."""
    rvecs, tvecs, owner = [], [], []
    intrinsics, dist = camera.K, camera.dist
    for c, (leds, pixels) in enumerate(zip(leds_in_node, pixels_uv)):
        n, r, t = cv2.solveP3P(np.ascontiguousarray(leds), np.ascontiguousarray(pixels).reshape(-1, 1, 2),
                               intrinsics, dist, flags=cv2.SOLVEPNP_P3P)
        rvecs += r[:n]
        tvecs += t[:n]
        owner += [c] * n
    if not owner:
        return np.zeros((0, 4, 4)), np.zeros(0, int)
    return _poses(np.reshape(rvecs, (-1, 3)), np.reshape(tvecs, (-1, 3))), np.array(owner)


def reprojects(cam_from_node: np.ndarray, leds: np.ndarray, pixels: np.ndarray, camera: CameraModel) -> np.ndarray:
    """`_reprojects` of R poses, each with its own (R, K, 3) LEDs and (R, K, 2) pixels."""
    if not len(cam_from_node):
        return np.zeros(0, bool)
    finite = np.all(np.isfinite(cam_from_node.reshape(len(cam_from_node), 16)), axis=1)
    points_in_cam = np.einsum("nij,nkj->nki", cam_from_node[:, :3, :3], leds) + cam_from_node[:, None, :3, 3]
    behind = np.any(points_in_cam[:, :, 2] <= 0, axis=1)
    with np.errstate(all="ignore"):
        residual = np.abs(camera.project(np.nan_to_num(points_in_cam.reshape(-1, 3))).reshape(
            len(cam_from_node), -1, 2) - pixels).max(axis=(1, 2))
        return finite & (behind | (residual <= MAX_P3P_RESIDUAL_PX))


def hidden_by_own_bodies(cam_from_node: np.ndarray, leds: np.ndarray, body_m: np.ndarray) -> np.ndarray:
    """`hidden_by_own_body` of R poses at once: (R, 4, 4), (R, K, 3) LEDs, (R, 2)
    (radius, length) each, NaN for no test; (R,) True where the body hides an LED.

    Per LED p and camera c (node frame), the segment p + t·(c − p) meets the cylinder
    y² + z² < r² for t in [t1, t2] (a quadratic) and the slab |x| < L/2 for t in
    [tx1, tx2]; blocked where both overlap (0, 1].
    """
    rotation, t = cam_from_node[:, :3, :3], cam_from_node[:, :3, 3]
    cam_in_node = -np.einsum("nji,nj->ni", rotation, t)
    radius = body_m[:, 0, None] - SELF_OCCLUSION_MARGIN_M
    half = body_m[:, 1, None] / 2.0 - SELF_OCCLUSION_MARGIN_M
    d = cam_in_node[:, None, :] - leds  # (R, K, 3)
    p = leds
    a = d[..., 1] ** 2 + d[..., 2] ** 2
    b = 2.0 * (p[..., 1] * d[..., 1] + p[..., 2] * d[..., 2])
    c = p[..., 1] ** 2 + p[..., 2] ** 2 - radius**2
    disc = b * b - 4.0 * a * c
    with np.errstate(all="ignore"):
        root = np.sqrt(disc)
        t1, t2 = (-b - root) / (2 * a), (-b + root) / (2 * a)
        along = np.abs(d[..., 0]) > 1e-12
        x1, x2 = (-half - p[..., 0]) / d[..., 0], (half - p[..., 0]) / d[..., 0]
        lo = np.where(along, np.minimum(x1, x2), -np.inf)
        hi = np.where(along, np.maximum(x1, x2), np.inf)
        slab = along | (np.abs(p[..., 0]) < half)  # a sight line across the axis stays in the slab or out
        blocked = (a > 0.0) & (disc > 0.0) & slab & (
            np.maximum(np.maximum(t1, lo), 1e-9) < np.minimum(np.minimum(t2, hi), 1.0))
    return np.any(blocked, axis=1) & np.all(np.isfinite(body_m), axis=1)


def screen(
    cam_from_node: np.ndarray, leds: np.ndarray, sigma_px: np.ndarray, camera: CameraModel, node_from_cam: np.ndarray,
    bounds_m: np.ndarray, body_m: np.ndarray, spans: np.ndarray, gated: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`solve_triplet`'s tests of R roots at once, each with its triple's (R, 3, 3) LEDs,
    (R, 3) σ, (R, 2) (farthest, nearest) range, (R, 2) body (NaN: none) and (R,) spans.

    Returns (R,) plausible (passes the 45° gate), (R,) loose (beyond the tight bend
    gate; all False when not ``gated``: `beyond_tight_gate` later), (R,) prior cost rad,
    (R, 4, 4) node_i_from_node_j.
    """
    count = len(cam_from_node)
    if count == 0:
        return np.zeros(0, bool), np.zeros(0, bool), np.zeros(0), np.zeros((0, 4, 4))
    points_in_cam = np.einsum("nij,nkj->nki", cam_from_node[:, :3, :3], leds) + cam_from_node[:, None, :3, 3]
    ok = ~np.any(points_in_cam[:, :, 2] <= 0, axis=1)
    # The LEDs face the node's −x: the camera must lie within MAX_FACING_ANGLE_RAD of it.
    with np.errstate(all="ignore"):
        to_camera = -cam_from_node[:, :3, 3] / np.linalg.norm(cam_from_node[:, :3, 3], axis=1)[:, None]
        facing = np.arccos(np.clip(np.einsum("ni,ni->n", -cam_from_node[:, :3, 0], to_camera), -1, 1))
    ok &= ~(facing > MAX_FACING_ANGLE_RAD)
    ok &= ~hidden_by_own_bodies(cam_from_node, leds, body_m)
    node_i_from_node_j = node_from_cam @ cam_from_node
    translation = node_i_from_node_j[:, :3, 3]
    reach = np.linalg.norm(translation, axis=1)
    ok &= (bounds_m[:, 1] <= reach) & (reach <= bounds_m[:, 0])
    # Smooth bend: node j's axis predicted as x_i reflected about the chord.
    with np.errstate(all="ignore"):
        chord = translation / reach[:, None]
        predicted = 2.0 * chord[:, :1] * chord - np.array([1.0, 0.0, 0.0])
        cost = np.arccos(np.clip(np.einsum("ni,ni->n", node_i_from_node_j[:, :3, 0], predicted), -1, 1))
    ok &= ~(cost > MAX_PRIOR_COST_RAD)
    loose = beyond_tight_gate(cam_from_node, leds, sigma_px, camera, cost, spans, ok if gated else np.zeros(count, bool))
    return ok, loose, cost, node_i_from_node_j


def beyond_tight_gate(
    cam_from_node: np.ndarray, leds: np.ndarray, sigma_px: np.ndarray, camera: CameraModel, cost: np.ndarray,
    spans: np.ndarray, which: np.ndarray,
) -> np.ndarray:
    """(R,) True for the roots of (R,) ``which`` whose prior cost is beyond the tight bend
    gate, `MAX_BEND_ASYMMETRY_PER_SPAN_RAD` per span + 3 σ of the tilt (first order)."""
    loose = np.zeros(len(cost), bool)
    tight = MAX_BEND_ASYMMETRY_PER_SPAN_RAD * spans
    check = np.flatnonzero(which & (cost > tight))
    if check.size:
        cov = pose_covariances(cam_from_node[check], leds[check], camera, sigma_px[check])
        tilt = np.sqrt(np.maximum(cov[:, 1, 1], cov[:, 2, 2]))  # about node j's y and z
        gate = np.minimum(MAX_PRIOR_COST_RAD, tight[check] + 3.0 * tilt)
        loose[check] = cost[check] > gate
    return loose


def solve_batch(
    leds: np.ndarray, pixels: np.ndarray, sigma_px: np.ndarray, camera: CameraModel, node_from_cam: np.ndarray,
    bounds_m: np.ndarray, body_m: np.ndarray, spans: np.ndarray, led_sigma_m: np.ndarray,
    roots: np.ndarray, owner: np.ndarray,
) -> list[tuple[PnpSolution | None, str]]:
    """`solve_triplet` (``recover_roots=False``, ``roots=`` given) of C checked,
    non-degenerate triples at once: (C, 3, 3) LEDs, (C, 3, 2) pixels, (C, 3) σ, (C, 2)
    (farthest, nearest) m, (C, 2) body (NaN: no test), (C,) spans, (C,) LED σ; the
    (R, 4, 4) roots and (R,) which triple each is of, in each triple's root order."""
    ok, loose, cost, relative = screen(roots, leds[owner], sigma_px[owner], camera, node_from_cam, bounds_m[owner],
                                       body_m[owner], spans[owner])
    chosen: list[list[int]] = []
    for c in range(len(leds)):
        mine = np.flatnonzero(owner == c)
        tight = [r for r in mine if ok[r] and not loose[r]]
        wide = [r for r in mine if ok[r] and loose[r]]
        for r in tight + wide:  # the cost as solve_triplet has it (np.dot's bits, not einsum's)
            cost[r] = float(np.arccos(np.clip(relative[r][:3, 0] @ smooth_bend_axis(relative[r][:3, 3]), -1, 1)))
        # stable: ties keep the root order; the roots beyond the tight gate stay as
        # alternatives after the others (`solve_triplet`)
        chosen.append(sorted(tight, key=lambda r: cost[r]) + sorted(wide, key=lambda r: cost[r]))
    flat = [r for rows in chosen for r in rows]
    covariance = dict(zip(flat, pose_covariances(roots[flat], leds[owner[flat]], camera, sigma_px[owner[flat]],
                                                 led_sigma_m[owner[flat]], widen=True)))
    out: list[tuple[PnpSolution | None, str]] = []
    for c, rows in enumerate(chosen):
        if not (owner == c).any():
            out.append((None, "rejected: no P3P solution"))
            continue
        if not rows:
            out.append((None, "rejected: no P3P solution faces the camera, within reach, with a plausible bend"))
            continue
        best = rows[0]
        points = leds[c] @ roots[best, :3, :3].T + roots[best, :3, 3]
        residual = camera.project(points) - pixels[c]
        out.append((PnpSolution(
            cam_from_node=roots[best], node_i_from_node_j=relative[best], covariance=covariance[best],
            candidates=int((owner == c).sum()), plausible=len(rows), prior_cost_rad=float(cost[best]),
            runner_up_cost_rad=float(cost[rows[1]]) if len(rows) > 1 else float("inf"),
            reprojection_px=float(np.sqrt(np.mean(residual**2))),
            alternatives=tuple((relative[r], covariance[r]) for r in rows),
        ), ""))
    return out


def recovered_roots(
    leds: np.ndarray, pixels: np.ndarray, sigma_px: np.ndarray, camera: CameraModel, found: list[np.ndarray],
) -> list[list[np.ndarray]]:
    """`near_double_roots` of C triples at once ((C, 3, 3) LEDs, (C, 3, 2) pixels, (C, 3)
    σ, ``found[c]`` the (n, 4, 4) roots triple c has): the jittered solves per triple, one
    Gauss–Newton over every triple's seeds, then each triple's own choice."""
    seeds, seed_owner = [], []
    for c in range(len(leds)):
        if len(found[c]) >= 4:
            continue  # every root is real: none was lost
        jittered = np.repeat(pixels[c][None], 12, axis=0)
        step = ROOT_RECOVERY_JITTER_SIGMAS * sigma_px[c]
        for j, (k, axis, sign) in enumerate((k, a, s) for k in range(3) for a in range(2) for s in (-1.0, 1.0)):
            jittered[j, k, axis] += sign * step[k]
        roots, _ = p3p_roots(np.repeat(leds[c][None], 12, axis=0), jittered, camera)
        roots = roots[np.all(np.isfinite(roots.reshape(len(roots), 16)), axis=1)]
        # One seed per cluster of the jittered roots, none a root the pixels have too.
        same = _same_solutions(roots, roots)
        new = ~_same_solutions(roots, found[c]).any(axis=1) if len(found[c]) else np.ones(len(roots), bool)
        kept: list[int] = []
        for i in np.flatnonzero(new):
            if not same[i, kept].any():
                kept.append(i)
        seeds += list(roots[kept])
        seed_owner += [c] * len(kept)
    return polished_roots(seeds, np.array(seed_owner, dtype=int), leds, pixels, sigma_px, camera, found)


def polished_roots(
    seeds: list[np.ndarray], seed_owner: np.ndarray, leds: np.ndarray, pixels: np.ndarray, sigma_px: np.ndarray,
    camera: CameraModel, found: list[np.ndarray],
) -> list[list[np.ndarray]]:
    """Per triple, its seeds polished on its pixels (`polish`) that fit them within 3σ
    (RMS), reproject as a root does, and are neither a root found nor a twin of a seed
    kept before them: at most 4 − len(found[c]), the best-fitting first."""
    extra: list[list[np.ndarray]] = [[] for _ in range(len(leds))]
    if not len(seeds):
        return extra
    owner = np.asarray(seed_owner, dtype=int)
    poses, alive = polish(np.array(seeds), leds[owner], pixels[owner], camera, owner)
    points = leds[owner] @ poses[:, :3, :3].transpose(0, 2, 1) + poses[:, None, :3, 3]  # transform_points
    with np.errstate(all="ignore"):
        residual = camera.project(np.nan_to_num(points.reshape(-1, 3))).reshape(len(poses), -1, 2) - pixels[owner]
        fit = np.sqrt(np.mean(np.sum(residual**2, axis=2) / sigma_px[owner] ** 2, axis=1))
        valid = alive & reprojects(np.where(alive[:, None, None], poses, np.nan), leds[owner], pixels[owner], camera)
    # near_double_roots skips a polished seed that is a root found or one kept before it:
    # the same-solution tests of every pair at once, the sequence in a loop of booleans.
    known = np.zeros(len(poses), bool)
    for c in set(owner.tolist()):
        if len(found[c]):
            mine = owner == c
            known[mine] = _same_solutions(found[c], poses[mine]).any(axis=0)
    twins = _same_solutions(poses, poses) & (owner[:, None] == owner[None, :])
    fits: list[list[float]] = [[] for _ in range(len(leds))]
    kept_seeds: list[int] = []
    for s in range(len(poses)):
        c = owner[s]
        if not alive[s] or known[s] or twins[s, kept_seeds].any():
            continue
        if fit[s] <= 3.0 and valid[s]:  # within 3σ and a root's own contract too
            extra[c].append(poses[s])
            fits[c].append(float(fit[s]))
            kept_seeds.append(s)
    return [[extra[c][i] for i in np.argsort(fits[c])[: 4 - len(found[c])]] for c in range(len(leds))]


def polish(
    poses: np.ndarray, leds: np.ndarray, pixels: np.ndarray, camera: CameraModel, groups: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """`_polish_all` of S seeds at once, each with its own (S, K, 3) LEDs and (S, K, 2)
    pixels: damped Gauss–Newton on the reprojection error, right perturbation
    pose·Exp(ξ), ξ = (ω, v). Seeds of one of (S,) ``groups`` (one triple's) stop
    together, when `_polish_all` of that group alone would: each seed gets its bits.
    Returns the (S, 4, 4) poses and (S,) alive (in front of the camera)."""
    poses = np.array(poses, dtype=float)
    alive = np.ones(len(poses), dtype=bool)
    active = np.ones(len(poses), dtype=bool)  # its group still iterates
    count = leds.shape[1]
    d_pn = np.zeros((len(poses), count, 3, 6))  # [−[p]×, I] per LED
    x, y, z = leds[..., 0], leds[..., 1], leds[..., 2]
    d_pn[..., 0, 1], d_pn[..., 0, 2] = z, -y
    d_pn[..., 1, 0], d_pn[..., 1, 2] = -z, x
    d_pn[..., 2, 0], d_pn[..., 2, 1] = y, -x
    d_pn[..., :, 3:] = np.eye(3)
    for _ in range(POLISH_ITERATIONS):
        points = np.einsum("sij,skj->ski", poses[:, :3, :3], leds) + poses[:, None, :3, 3]
        alive &= ~active | (np.all(np.isfinite(poses.reshape(len(poses), -1)), axis=1)
                            & np.all(points[:, :, 2] > 1e-3, axis=1))
        active &= _any_of_group(groups, alive & active)  # a group with no seed left stops
        live = np.flatnonzero(alive & active)
        if live.size == 0:
            break
        flat = points[live].reshape(-1, 3)
        residual = (camera.project(flat) - pixels[live].reshape(-1, 2)).reshape(live.size, 2 * count)
        d_uv = camera.project_jacobian(flat).reshape(live.size, count, 2, 3)
        jac = np.einsum("skab,sbc,skcd->skad", d_uv, poses[live, :3, :3], d_pn[live]).reshape(live.size, 2 * count, 6)
        normal = np.einsum("sai,saj->sij", jac, jac) + 1e-9 * np.eye(6)
        step, solvable = gauss_newton_steps(normal, -np.einsum("sai,sa->si", jac, residual))
        alive[live[~solvable]] = False
        poses[live] = poses[live] @ _poses(step[:, :3], step[:, 3:])
        moving = np.zeros(len(poses), bool)
        moving[live] = ~(np.linalg.norm(step, axis=1) < 1e-8)
        active &= _any_of_group(groups, moving)  # a group whose every step is below 1e-8 is done
    return poses, alive


def _any_of_group(groups: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """(S,) True where any member of the seed's group (non-negative ints) is flagged."""
    return np.bincount(groups, weights=flags, minlength=int(groups.max()) + 1)[groups] > 0
