"""The per-frame P3P path that does only the work the choice needs.

`camchain.vision.pnp_batch` builds a full `PnpSolution` (widened covariances of every
plausible root) for every candidate and recovers lost roots by twelve jittered solves
per retried triple. A frame of 25 candidates keeps about four: here the physical prior
runs once on every root as arrays, the choice reads only the prior costs, lost roots
come from the quartic's own complex pairs (`recovered_roots`), and covariances
are computed once, for the chosen triplets' plausible roots only.
"""

from __future__ import annotations

import numpy as np

from camchain.camera import CameraModel
from camchain.vision.p3p_quartic import bearings, grunert_quartics, poses_from_ratios, quartic_roots
from camchain.vision.pnp import MAX_P3P_RESIDUAL_PX, PnpSolution, _same_solutions
from camchain.vision.pnp_batch import beyond_tight_gate
from camchain.vision.pnp_covariance import pose_covariances


def ranked_roots(
    ok: np.ndarray, cost: np.ndarray, roots: np.ndarray, leds: np.ndarray, sigma_px: np.ndarray, camera: CameraModel,
    spans: np.ndarray, owner: np.ndarray, count: int,
) -> list[list[int]]:
    """Per triple (``count`` of them), the indices of its plausible roots, best prior cost
    first: those within the tight bend gate, then those beyond it the 45° gate lets
    through (as `solve_triplet`). (R,) ok, cost, (R, 4, 4) roots with their (R, 3, 3)
    LEDs, (R, 3) σ, (R,) spans and (R,) owner. The tight gate (a covariance per root) is
    computed only where it can change the ranking: for triples with two plausible roots
    or more."""
    several = np.bincount(owner[ok], minlength=count)[owner] >= 2
    loose = beyond_tight_gate(roots, leds, sigma_px, camera, cost, spans, ok & several)
    tight: list[list[int]] = [[] for _ in range(count)]
    wide: list[list[int]] = [[] for _ in range(count)]
    for r, (passes, beyond, c) in enumerate(zip(ok.tolist(), loose.tolist(), owner.tolist())):
        if passes:
            (wide if beyond else tight)[c].append(r)
    costs = cost.tolist()
    # stable: ties keep root order
    return [sorted(t, key=costs.__getitem__) + sorted(w, key=costs.__getitem__) for t, w in zip(tight, wide)]


def solutions(
    rows: dict[int, list[int]], roots: np.ndarray, relative: np.ndarray, cost: np.ndarray, candidates: dict[int, int],
    leds: np.ndarray, pixels: np.ndarray, sigma_px: np.ndarray, led_sigma_m: np.ndarray, camera: CameraModel,
) -> dict[int, PnpSolution]:
    """A `PnpSolution` per triple c of ``rows`` (its ranked plausible roots, non-empty):
    every root's widened covariance in one batch (`pose_covariances`), the best root's
    RMS reprojection error. ``roots``/``relative``: (R, 4, 4) cam_from_node and
    node_i_from_node_j; ``candidates[c]``: how many P3P roots triple c had; the rest are
    per triple, (C, ...)."""
    if not rows:
        return {}
    order = list(rows)
    flat = [r for c in order for r in rows[c]]
    who = np.array([c for c in order for _ in rows[c]])
    covariance = pose_covariances(roots[flat], leds[who], camera, sigma_px[who], led_sigma_m[who], widen=True,
                                  exact=False)
    best = np.array([rows[c][0] for c in order])
    points = np.einsum("nij,nkj->nki", roots[best, :3, :3], leds[order]) + roots[best, None, :3, 3]
    residual = camera.project(points.reshape(-1, 3)).reshape(len(order), -1, 2) - pixels[order]
    rms = np.sqrt(np.mean(residual.reshape(len(order), -1) ** 2, axis=1)).tolist()
    at = dict(zip(flat, range(len(flat))))
    out: dict[int, PnpSolution] = {}
    for c, reprojection in zip(order, rms):
        mine = rows[c]
        out[c] = PnpSolution(
            cam_from_node=roots[mine[0]], node_i_from_node_j=relative[mine[0]], covariance=covariance[at[mine[0]]],
            candidates=candidates[c], plausible=len(mine), prior_cost_rad=float(cost[mine[0]]),
            runner_up_cost_rad=float(cost[mine[1]]) if len(mine) > 1 else float("inf"),
            reprojection_px=float(reprojection),
            alternatives=tuple((relative[r], covariance[at[r]]) for r in mine),
        )
    return out


def recovered_roots(
    leds: np.ndarray, pixels: np.ndarray, sigma_px: np.ndarray, camera: CameraModel, found: np.ndarray,
    found_owner: np.ndarray, triples: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The poses P3P lost to noise near a double root, for the ``triples`` (indices) of C
    ((C, 3, 3) LEDs, (C, 3, 2) pixels, (C, 3) σ; (F, 4, 4) roots ``found`` so far, each
    of triple ``found_owner``): (E, 4, 4) poses and (E,) the triple each is of.

    Per triple with fewer than four roots, a pose at the real part of each of Grunert's
    quartic roots (`camchain.vision.p3p_quartic`): a complex pair's real part is where
    noise split its double root, and that pose is the hypothesis the pair stood for (a
    Gauss–Newton polish on the pixels only slides it along the flat valley of the tilt
    towards a root found, measured: it then misses the truth more often); a real root
    ``cv2.solveP3P`` did not return is its own. Kept when it is not the same solution as
    a root found or a pose kept before it (`_same_solutions`), fits the pixels within 3σ
    (RMS) and reprojects as a root does; at most four roots per triple, best fit first.
    """
    counts = np.bincount(found_owner, minlength=len(leds))
    need = np.asarray(triples, dtype=int)[counts[triples] < 4]
    none = np.zeros((0, 4, 4)), np.zeros(0, int)
    if not need.size:
        return none
    rays = bearings(pixels[need], camera)
    ratios = quartic_roots(grunert_quartics(rays, leds[need]))
    # one pose per conjugate pair (LAPACK gives a real eigenvalue an imaginary part of 0)
    row, col = np.nonzero(np.isfinite(ratios) & (ratios.imag >= 0) & (ratios.real > 0))
    if not row.size:
        return none
    owner = need[row]
    poses = poses_from_ratios(rays[row], leds[owner], ratios.real[row, col])
    with np.errstate(all="ignore"):
        points = np.einsum("nij,nkj->nki", poses[:, :3, :3], leds[owner]) + poses[:, None, :3, 3]
        residual = camera.project(np.nan_to_num(points.reshape(-1, 3))).reshape(len(poses), -1, 2) - pixels[owner]
        fit = np.sqrt(np.mean(np.sum(residual**2, axis=2) / sigma_px[owner] ** 2, axis=1))
        # within 3σ, and a root's own contract (`reprojects`): in front, on the pixels
        keep = (fit <= 3.0) & (np.abs(residual).max(axis=(1, 2)) <= MAX_P3P_RESIDUAL_PX)
    # the same solution as a root found, or as another pose (of its own triple each)
    same = _same_solutions(poses, np.concatenate([found, poses])) & (
        owner[:, None] == np.concatenate([found_owner, owner])[None, :])
    keep &= ~same[:, :len(found)].any(axis=1)
    twins = same[:, len(found):]
    kept: list[int] = []
    for s in np.flatnonzero(keep).tolist():
        if not twins[s, kept].any():
            kept.append(s)
    chosen: list[int] = []
    room = (4 - counts).tolist()  # P3P has at most four roots
    for s in sorted(kept, key=lambda s: (owner[s], fit[s])):
        if room[owner[s]] > 0:
            chosen.append(s)
            room[owner[s]] -= 1
    return poses[chosen], owner[chosen]
