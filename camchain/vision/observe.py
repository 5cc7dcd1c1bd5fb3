"""One camera's frame, start to finish: LEDs → triplet candidates → P3P → one triplet
per node ahead, each with its relative pose and covariance.

Per-frame, per-camera work only: nothing here knows the rest of the chain's estimate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from camchain.camera import CameraModel
from camchain.errors import DetectionError
from camchain.frames import Frame
from camchain.spec import ChainSpec
from camchain.vision.detect import DetectorConfig, FrameDetections, detect_leds
from camchain.errors import ConfigError
from camchain.vision.pnp import (
    SAME_SOLUTION_RAD,
    SIGMA_PX_RANGE,
    PnpSolution,
    _check_p3p_input,
    _check_sigma,
    near_double_roots,
    p3p_degeneracy,
    p3p_solutions,
    physical_roots,
    solve_triplet,
)
from camchain.vision.pnp_batch import (
    degeneracies,
    p3p_roots,
    recovered_roots,
    reprojects,
    screen,
    solve_batch,
)
from camchain.vision.pnp_fast import ranked_roots
from camchain.vision.pnp_fast import recovered_roots as fast_recovered_roots
from camchain.vision.pnp_fast import solutions as fast_solutions
from camchain.vision.triplets import Triplet, TripletConfig, select_triplets, triplet_candidates


@dataclass
class CameraObservation:
    """What one camera saw.

    detections : every LED blob in the frame
    triplets : the chosen triplet per node ahead (at most one each)
    solutions : node id -> the P3P solution of its chosen triplet
    notes : node id -> why every candidate triplet of that node failed the physical prior
    timings_s : "detect" (LEDs and triplet candidates) and "pnp" (P3P and the choice), s
    candidates : node id -> how many candidate triplets its code was read from
    """

    detections: FrameDetections
    triplets: list[Triplet]
    solutions: dict[int, PnpSolution] = field(default_factory=dict)
    notes: dict[int, str] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)
    candidates: dict[int, int] = field(default_factory=dict)


def observe_camera(
    frame: Frame,
    chain: ChainSpec,
    cam_id: int,
    *,
    detector: DetectorConfig,
    triplets: TripletConfig,
    reach_slack: float,
    max_curvature_per_m: float,
) -> CameraObservation:
    """Detect, identify and solve every triplet camera ``cam_id`` sees in ``frame``.

    Raises `DetectionError` for a frame that is not a picture of the scene (see
    `check_frame`) and the project's errors for one it cannot read.
    """
    t0 = time.perf_counter()
    check_frame(frame.image_rgb)
    det = detect_leds(frame.image_rgb, cam_id, detector)
    detect_s = time.perf_counter() - t0
    observation = observe_detections(det, frame.camera, chain, cam_id, triplets=triplets, reach_slack=reach_slack,
                                     max_curvature_per_m=max_curvature_per_m)
    observation.timings_s["detect"] += detect_s  # with triplet identification, as before
    return observation


def observe_detections(
    det: FrameDetections,
    camera: CameraModel,
    chain: ChainSpec,
    cam_id: int,
    *,
    triplets: TripletConfig,
    reach_slack: float,
    max_curvature_per_m: float,
) -> CameraObservation:
    """Identify and solve every triplet in camera ``cam_id``'s detections (from its
    frame, or from its bus message: `camchain.vision.bus`)."""
    t0 = time.perf_counter()
    refused: dict[int, tuple[float, float]] = {}
    candidates = triplet_candidates(det, camera, chain, cam_id, triplets, refused=refused)
    t1 = time.perf_counter()
    found, solutions, notes = solve_candidates(
        candidates, chain, cam_id, camera, reach_slack=reach_slack, max_curvature_per_m=max_curvature_per_m
    )
    for j, (guess, limit) in refused.items():
        if j not in solutions:  # the size pre-gate, not P3P, refused its likeliest triplet
            notes[j] = size_refusal_note(guess, limit, notes.get(j))
    timings = {"detect": t1 - t0, "pnp": time.perf_counter() - t1}
    counts: dict[int, int] = {}
    for trip in candidates:
        counts[trip.node_id] = counts.get(trip.node_id, 0) + 1
    return CameraObservation(det, found, solutions, notes, timings, counts)


def size_refusal_note(range_guess_m: float, reach_m: float, other: str | None) -> str:
    """Why a node none of whose triplets was solved is unused when the size pre-gate
    refused one: its triangle looked too small (the range it implies beyond reach);
    ``other``, what the triplets that passed the gate came to."""
    note = (f"rejected: its triplet looks too small to be within reach (range guess {range_guess_m:.1f} m, "
            f"reach {reach_m:.1f} m)")
    return note if not other else f"{note}; {other.removeprefix('rejected: ')}"


#: A frame whose pixels are this uniform, or this saturated, is not a picture of the
#: scene. Every real frame carries read noise (≈ 2 DN), so no real row is constant.
CONSTANT_ROWS_FRACTION = 0.25
SATURATED_FRACTION = 0.5


def check_frame(image_rgb: np.ndarray) -> None:
    """`DetectionError` for a frame that cannot be a picture of the scene: one value
    everywhere (a dead sensor, a black or blank frame), mostly saturated, or with a
    block of constant rows (a transfer cut short decodes grey)."""
    lo, hi = int(image_rgb.min()), int(image_rgb.max())
    if lo == hi:
        kind = "black" if hi == 0 else "saturated" if hi == 255 else "blank"
        raise DetectionError(f"frame is {kind}: every pixel is {hi} DN (a dead sensor or a bad frame)")
    saturated = float(np.mean(np.all(image_rgb == 255, axis=2)))
    if saturated > SATURATED_FRACTION:
        raise DetectionError(f"frame is saturated: {100 * saturated:.0f} % of its pixels are 255 DN")
    flat = image_rgb.reshape(image_rgb.shape[0], -1)
    constant = np.flatnonzero(flat.min(axis=1) == flat.max(axis=1))
    if len(constant) > CONSTANT_ROWS_FRACTION * image_rgb.shape[0]:
        raise DetectionError(
            f"frame looks corrupt: {len(constant)} of {image_rgb.shape[0]} rows are constant "
            f"(rows {constant[0]}–{constant[-1]}; a broken transfer decodes grey)"
        )


def range_bounds_m(chain: ChainSpec, k: int, reach_slack: float, max_curvature_per_m: float) -> tuple[float, float]:
    """(farthest, nearest) plausible range of the node k spans ahead.

    Farthest: k·spacing·(1 + slack) + 0.2 m. Nearest: the chord (2/κ)·sin(κ·k·s/2) of an
    arc of the tightest curvature the tether takes, less 0.1 m.
    """
    reach = k * chain.spacing_m * (1 + reach_slack) + 0.2
    kappa = max_curvature_per_m
    arc = k * chain.spacing_m
    nearest = (2.0 / kappa) * np.sin(min(kappa * arc / 2.0, np.pi / 2)) - 0.1
    return reach, nearest


def solve_candidates(
    candidates: list[Triplet],
    chain: ChainSpec,
    cam_id: int,
    camera: CameraModel | Frame,
    *,
    reach_slack: float,
    max_curvature_per_m: float,
    batched: bool = True,
    fast: bool = True,
) -> tuple[list[Triplet], dict[int, PnpSolution], dict[int, str]]:
    """PnP every candidate; keep the plausible; pick one per node by shape + prior cost.

    Returns the chosen triplets, their solutions, and for nodes whose candidates all
    failed the physical prior, the reason. ``batched``: every candidate's roots through
    the prior at once (`camchain.vision.pnp_batch`); False: one `solve_triplet` per
    candidate, the reference it must agree with (the same poses to rounding). ``fast``
    (with ``batched``): only what the choice needs, the lost near-double roots from the
    P3P quartic (`camchain.vision.pnp_fast`): the same choices and chosen poses except
    where a recovered root differs; False: the batched path, the reference's bits.
    """
    lens = camera.camera if isinstance(camera, Frame) else camera  # a Frame: older callers
    if batched and not candidates:
        return [], {}, {}
    if batched:
        path = _solve_candidates_fast if fast else _solve_candidates_batched
        return path(candidates, chain, cam_id, lens, reach_slack=reach_slack, max_curvature_per_m=max_curvature_per_m)
    node_from_cam = chain.nodes[cam_id].node_from_cam

    roots: dict[tuple[int, tuple[int, int, int]], list[np.ndarray]] = {}

    def solve(trip: Triplet, extra: list[np.ndarray] | None = None) -> tuple[PnpSolution | None, str]:
        reach, nearest = range_bounds_m(chain, trip.node_id - cam_id, reach_slack, max_curvature_per_m)
        seen = chain.nodes[trip.node_id]
        key = (trip.node_id, trip.blob_index)
        if key not in roots:
            roots[key] = p3p_solutions(seen.led_positions_in_node, trip.uv_px, lens)
        return solve_triplet(
            seen.led_positions_in_node, trip.uv_px, trip.sigma_px, lens, node_from_cam, reach, nearest,
            # The robot's body is not the node cylinder its spec describes: no test.
            body_m=(seen.body_radius_m, seen.body_length_m) if seen.has_camera else None,
            spans=trip.node_id - cam_id, recover_roots=False, led_sigma_m=seen.led_sigma_m,
            roots=roots[key] + (extra or []),
        )

    solved: dict[tuple[int, tuple[int, int, int]], PnpSolution] = {}
    failures: dict[int, str] = {}
    for trip in candidates:
        solution, why = solve(trip)
        if solution is None:
            failures.setdefault(trip.node_id, why)
        else:
            solved[(trip.node_id, trip.blob_index)] = solution
    # Recovering the P3P roots noise made complex costs ~10 P3P solves: spend it on the
    # triplet chosen for each node, and on the best-shaped one of a node none passed.
    retry = _retry_keys(candidates, _choose(candidates, solved))
    for trip in candidates:
        key = (trip.node_id, trip.blob_index)
        leds = chain.nodes[trip.node_id].led_positions_in_node
        if key in retry and not p3p_degeneracy(leds, trip.uv_px, lens):
            extra = near_double_roots(leds, trip.uv_px, lens, np.asarray(trip.sigma_px, float), roots[key])
            if extra:  # no root recovered: the first solve stands
                solution, _ = solve(trip, extra)
                if solution is not None:
                    solved[key] = solution
    chosen = _choose(candidates, solved)
    solutions = {t.node_id: solved[(t.node_id, t.blob_index)] for t in chosen}
    notes = {j: why for j, why in failures.items() if j not in solutions}
    return chosen, solutions, notes


def _retry_keys(candidates: list[Triplet], chosen: list[Triplet]) -> set[tuple[int, tuple[int, int, int]]]:
    """The candidates worth a root recovery: the triplet chosen for each node, and the
    best-shaped one of each node none was chosen for."""
    retry = {(t.node_id, t.blob_index) for t in chosen}
    for trip in sorted(candidates, key=lambda t: t.score):
        if trip.node_id not in {t.node_id for t in chosen} and trip.node_id not in {k[0] for k in retry}:
            retry.add((trip.node_id, trip.blob_index))
    return retry


def _choose(candidates: list[Triplet], solved: dict[tuple[int, tuple[int, int, int]], PnpSolution]) -> list[Triplet]:
    """One triplet per node among the solved candidates, by shape + prior cost."""
    plausible = [
        Triplet(t.node_id, t.blob_index, t.uv_px, t.sigma_px, t.range_guess_m,
                t.score + solved[(t.node_id, t.blob_index)].prior_cost_rad)
        for t in candidates if (t.node_id, t.blob_index) in solved
    ]
    return select_triplets(plausible)[0]


def _solve_candidates_batched(
    candidates: list[Triplet], chain: ChainSpec, cam_id: int, lens: CameraModel, *,
    reach_slack: float, max_curvature_per_m: float,
) -> tuple[list[Triplet], dict[int, PnpSolution], dict[int, str]]:
    """`solve_candidates` with the candidates' P3P, prior and recovery batched."""
    node_from_cam = chain.nodes[cam_id].node_from_cam
    keys, table, why, usable, roots, owner = _real_roots(candidates, chain, cam_id, lens, reach_slack,
                                                         max_curvature_per_m)
    leds, pixels, sigma, bounds, body, spans, led_sigma = table
    found = [roots[owner == c] for c in range(len(keys))]

    def solve(index: np.ndarray, extra: list[list[np.ndarray]]) -> list[tuple[PnpSolution | None, str]]:
        own = [np.concatenate([found[c]] + [e[None] for e in more]) if more else found[c] for c, more in zip(index, extra)]
        who = np.concatenate([np.full(len(r), i) for i, r in enumerate(own)]).astype(int)
        stacked = np.concatenate(own) if who.size else np.zeros((0, 4, 4))
        return solve_batch(leds[index], pixels[index], sigma[index], lens, node_from_cam, bounds[index], body[index],
                           spans[index], led_sigma[index], stacked, who)

    ready = np.flatnonzero(usable)
    first = dict(zip(ready, solve(ready, [[] for _ in ready])))
    solved: dict[tuple[int, tuple[int, int, int]], PnpSolution] = {}
    failures: dict[int, str] = {}
    for c, key in enumerate(keys):
        solution, reason = first[c] if usable[c] else (None, f"rejected: no P3P solution ({why[c]})")
        if solution is None:
            failures.setdefault(key[0], reason)
        else:
            solved[key] = solution
    # Root recovery (~10 P3P solves each) for the triplet chosen per node, and for the
    # best-shaped one of a node none passed, as in the per-candidate path.
    retry = _retry_keys(candidates, _choose(candidates, solved))
    again = np.array([c for c, key in enumerate(keys) if key in retry and usable[c]], dtype=int)
    if again.size:
        extra = recovered_roots(leds[again], pixels[again], sigma[again], lens, [found[c] for c in again])
        more = np.array([c for c, e in zip(again, extra) if e], dtype=int)
        if more.size:
            for c, (solution, _) in zip(more, solve(more, [e for e in extra if e])):
                if solution is not None:
                    solved[keys[c]] = solution
    chosen = _choose(candidates, solved)
    solutions = {t.node_id: solved[(t.node_id, t.blob_index)] for t in chosen}
    notes = {j: reason for j, reason in failures.items() if j not in solutions}
    return chosen, solutions, notes


def _solve_candidates_fast(
    candidates: list[Triplet], chain: ChainSpec, cam_id: int, lens: CameraModel, *,
    reach_slack: float, max_curvature_per_m: float,
) -> tuple[list[Triplet], dict[int, PnpSolution], dict[int, str]]:
    """`solve_candidates` doing only what the choice needs (`camchain.vision.pnp_fast`):
    the prior on every root at once, the choice from the prior costs, the lost roots of
    the retried triplets from their quartics, covariances for the chosen ones only."""
    node_from_cam = chain.nodes[cam_id].node_from_cam
    keys, table, why, usable, roots, owner = _real_roots(candidates, chain, cam_id, lens, reach_slack,
                                                         max_curvature_per_m)
    leds, pixels, sigma, bounds, body, spans, led_sigma = table
    screened = screen(roots, leds[owner], sigma[owner], lens, node_from_cam, bounds[owner], body[owner], spans[owner],
                      gated=False)
    rows = ranked_roots(screened[0], screened[2], roots, leds[owner], sigma[owner], lens, spans[owner], owner,
                        len(keys))
    best = {key: float(screened[2][rows[c][0]]) for c, key in enumerate(keys) if rows[c]}
    # Root recovery for the triplet chosen per node, and for the best-shaped one of a
    # node none passed, as in the per-candidate path.
    chosen = _choose_by_cost(candidates, best)
    retry = _retry_keys(candidates, chosen)
    again = np.array([c for c, key in enumerate(keys) if key in retry and usable[c]], dtype=int)
    if again.size:
        mine = np.isin(owner, again)
        new, new_owner = fast_recovered_roots(leds, pixels, sigma, lens, roots[mine], owner[mine], again)
        if len(new):
            extra_screened = screen(new, leds[new_owner], sigma[new_owner], lens, node_from_cam, bounds[new_owner],
                                    body[new_owner], spans[new_owner], gated=False)
            roots, owner = np.concatenate([roots, new]), np.concatenate([owner, new_owner])
            screened = tuple(np.concatenate([a, b]) for a, b in zip(screened, extra_screened))
            rows = ranked_roots(screened[0], screened[2], roots, leds[owner], sigma[owner], lens, spans[owner], owner,
                                len(keys))
            best = {key: float(screened[2][rows[c][0]]) for c, key in enumerate(keys) if rows[c]}
            chosen = _choose_by_cost(candidates, best)
    index = {key: c for c, key in enumerate(keys)}
    counts = np.bincount(owner, minlength=len(keys)).tolist()
    solved = fast_solutions({index[(t.node_id, t.blob_index)]: rows[index[(t.node_id, t.blob_index)]] for t in chosen},
                            roots, screened[3], screened[2], dict(enumerate(counts)), leds, pixels, sigma, led_sigma,
                            lens)
    solutions = {t.node_id: solved[index[(t.node_id, t.blob_index)]] for t in chosen}
    notes: dict[int, str] = {}
    for c, key in enumerate(keys):
        if key[0] not in solutions and key[0] not in notes and not rows[c]:
            notes[key[0]] = (f"rejected: no P3P solution ({why[c]})" if why[c] else "rejected: no P3P solution"
                             if not counts[c] else
                             "rejected: no P3P solution faces the camera, within reach, with a plausible bend")
    return chosen, solutions, notes


def _choose_by_cost(candidates: list[Triplet], best: dict[tuple[int, tuple[int, int, int]], float]) -> list[Triplet]:
    """`_choose` from each solved candidate's prior cost alone."""
    plausible = [Triplet(t.node_id, t.blob_index, t.uv_px, t.sigma_px, t.range_guess_m,
                         t.score + best[(t.node_id, t.blob_index)])
                 for t in candidates if (t.node_id, t.blob_index) in best]
    return select_triplets(plausible)[0]


def _real_roots(candidates: list[Triplet], chain: ChainSpec, cam_id: int, lens: CameraModel, reach_slack: float,
                max_curvature_per_m: float):  # type: ignore[no-untyped-def]
    """The candidates' distinct (node, blobs) keys in first-seen order, their
    `_candidate_table`, degeneracies (and which have none), and every root
    ``cv2.solveP3P`` gives that reprojects (R, 4, 4) with the (R,) key index each is of."""
    keys = list(dict.fromkeys((t.node_id, t.blob_index) for t in candidates))  # each once, first-seen order
    trips = {(t.node_id, t.blob_index): t for t in reversed(candidates)}  # the first with each key
    table = _candidate_table([trips[k] for k in keys], chain, cam_id, reach_slack, max_curvature_per_m)
    leds, pixels = table[:2]
    why = degeneracies(pixels, lens)
    usable = np.array([not w for w in why])
    roots, owner = p3p_roots(leds[usable], pixels[usable], lens)
    owner = np.flatnonzero(usable)[owner]
    keep = reprojects(roots, leds[owner], pixels[owner], lens)
    return keys, table, why, usable, roots[keep], owner[keep]


def _candidate_table(trips: list[Triplet], chain: ChainSpec, cam_id: int, reach_slack: float,
                     max_curvature_per_m: float):  # type: ignore[no-untyped-def]
    """Per candidate, stacked: LEDs (C, 3, 3), pixels (C, 3, 2), σ (C, 3), (farthest,
    nearest) range (C, 2), body (radius, length) (C, 2) or NaN where not tested (the
    robot's body is not the node cylinder its spec describes), spans (C,), LED σ (C,);
    the same input checks as `solve_triplet` (`ConfigError`)."""
    nodes = sorted({t.node_id for t in trips})
    leds_of = {j: _checked_leds(chain, j) for j in nodes}
    bounds_of = {j: range_bounds_m(chain, j - cam_id, reach_slack, max_curvature_per_m) for j in nodes}
    if any(np.isnan(b).any() for b in bounds_of.values()):
        raise ConfigError(f"range bounds must be numbers, got {bounds_of}")
    try:
        pixels = np.array([t.uv_px for t in trips], dtype=float)
        sigma = np.array([t.sigma_px for t in trips], dtype=float)
    except (TypeError, ValueError):
        pixels = sigma = np.zeros(0)
    lo, hi = SIGMA_PX_RANGE
    if pixels.shape != (len(trips), 3, 2) or sigma.shape != (len(trips), 3) or not np.all((sigma >= lo) & (sigma <= hi)):
        for t in trips:  # the per-candidate checks, for their message
            _check_p3p_input(leds_of[t.node_id], t.uv_px)
            _check_sigma(t.sigma_px)
    # per node once, then one row per candidate
    specs = [chain.nodes[j] for j in nodes]
    at = {j: k for k, j in enumerate(nodes)}
    row = np.array([at[t.node_id] for t in trips])
    body = np.array([(n.body_radius_m, n.body_length_m) if n.has_camera else (np.nan, np.nan) for n in specs])
    return (np.array([leds_of[j] for j in nodes])[row], pixels, sigma,
            np.array([bounds_of[j] for j in nodes], dtype=float)[row], body[row],
            (np.array(nodes, dtype=float) - cam_id)[row], np.array([n.led_sigma_m for n in specs], dtype=float)[row])


_LEDS: dict[tuple[int, int], tuple[ChainSpec, np.ndarray]] = {}


def _checked_leds(chain: ChainSpec, node_id: int) -> np.ndarray:
    """Node ``node_id``'s LED positions through `_check_p3p_input` (`ConfigError` if they
    form no triangle), once per chain object and node (a `ChainSpec` is frozen; the
    entry holds the chain, so its id is not reused while cached)."""
    hit = _LEDS.get((id(chain), node_id))
    if hit is None or hit[0] is not chain:
        if len(_LEDS) > 4096:
            _LEDS.clear()
        hit = _LEDS[(id(chain), node_id)] = (chain, _check_p3p_input(chain.nodes[node_id].led_positions_in_node,
                                                                      np.zeros((3, 2)))[0])
    return hit[1]


def other_roots(
    observations: dict[int, CameraObservation], chain: ChainSpec, *, reach_slack: float, max_curvature_per_m: float,
    links: set[tuple[int, int]] | None = None,
) -> dict[tuple[int, int], list[np.ndarray]]:
    """(camera, node) -> node_i_from_node_j of every physical P3P root of its chosen
    triplet other than the chosen solution, whatever its bend (`pnp.physical_roots`):
    the "mirror possible" mark of a link, for the joint refinement to test
    (`camchain.graph.mirror`). Only ``links`` if given."""
    out: dict[tuple[int, int], list[np.ndarray]] = {}
    for cam_id, obs in observations.items():
        node_from_cam = chain.nodes[cam_id].node_from_cam
        for trip in obs.triplets:
            key = (cam_id, trip.node_id)
            if (links is not None and key not in links) or trip.node_id not in obs.solutions:
                continue
            seen = chain.nodes[trip.node_id]
            reach, nearest = range_bounds_m(chain, trip.node_id - cam_id, reach_slack, max_curvature_per_m)
            body = (seen.body_radius_m, seen.body_length_m) if seen.has_camera else None
            chosen = obs.solutions[trip.node_id].node_i_from_node_j
            roots = [pose for pose in physical_roots(seen.led_positions_in_node, trip.uv_px, chain.camera, node_from_cam,
                                                     (nearest, reach), body)
                     if not _same_pose(pose, chosen)]
            if roots:
                out[key] = roots
    return out


def _same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    """Within the P3P stage's one-solution tolerance (`pnp.SAME_SOLUTION_RAD`, 1 cm)."""
    cos_angle = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return bool(np.arccos(np.clip(cos_angle, -1, 1)) < SAME_SOLUTION_RAD and np.linalg.norm(a[:3, 3] - b[:3, 3]) < 0.01)
