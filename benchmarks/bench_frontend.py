"""Cost of the per-frame front end a node could run on board: LED detection, triplet
identification and P3P, per 640×480 frame of a 31-node chain (s-curve).

Prints, per turbidity, ms per frame as process CPU time (best of ``--repeat`` passes
over the frames; OpenCV on ``--threads`` threads, default 1, as on a node's one core:
on a shared machine CPU time is steadier than the wall clock, which is printed too):

- detection: the detector (windows round candidate pixels) against its whole-frame
  reference (``DetectorConfig(roi=False)``, the computation it replaces, run here on
  the same frames), with whether both found the same blobs, and a floor: one bare
  31×31 top-hat of the frame, the cheapest thing a detector must do;
- identification (triplet candidates from the blobs) and P3P (solve, physical prior,
  choice, covariances, root recovery): the fast path (the default; lost near-double
  roots from Grunert's quartic, covariances for the chosen triplets only) against
  today's batched path (``solve_candidates(fast=False)``, the baseline: jittered solves
  and Gauss–Newton for the lost roots) and the per-candidate reference
  (``batched=False``) on the same candidates, with whether the fast path chose the same
  triplets as the baseline (and how far its chosen poses moved, how many solutions hold
  other recovered alternatives), whether the baseline agrees with the reference bit for
  bit, and a floor: one bare cv2.solveP3P per candidate triplet.

    python3 benchmarks/bench_frontend.py [--length 30] [--turbidity 0.3,1.0] [--repeat 3] [--threads 1]
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from camchain import ChainSpec, LocaliserConfig
from camchain.vision import DetectorConfig, detect_leds, solve_candidates, triplet_candidates
from render import WaterModel, make_shape, simulate_chain


def best_ms(run, items, repeat: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Best of ``repeat`` passes of ``run(item)`` over ``items``: (CPU, wall) ms per item."""
    cpu = wall = float("inf")
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        for item in items:
            run(item)
        cpu, wall = min(cpu, time.process_time() - c0), min(wall, time.perf_counter() - w0)
    return cpu / len(items) * 1e3, wall / len(items) * 1e3


def fmt(ms: tuple[float, float]) -> str:
    return f"{ms[0]:6.2f} ms/frame (wall {ms[1]:6.2f})"


def same_blobs(a, b) -> bool:  # type: ignore[no-untyped-def]
    return len(a.blobs) == len(b.blobs) and all(
        x.colour is y.colour and np.allclose(x.uv_px, y.uv_px, atol=1e-9, rtol=0) for x, y in zip(a.blobs, b.blobs))


def same_solutions(a, b) -> bool:  # type: ignore[no-untyped-def]
    """Two `solve_candidates` results agree exactly: choices, reasons, every array."""
    def arrays(s):  # type: ignore[no-untyped-def]
        return [s.cam_from_node, s.covariance] + [x for alt in s.alternatives for x in alt]

    return [(t.node_id, t.blob_index) for t in a[0]] == [(t.node_id, t.blob_index) for t in b[0]] \
        and a[2] == b[2] and a[1].keys() == b[1].keys() and all(
            len(arrays(a[1][j])) == len(arrays(b[1][j])) and all(
                np.array_equal(x, y) for x, y in zip(arrays(a[1][j]), arrays(b[1][j]))) for j in a[1])


def fast_agreement(fast, today) -> tuple[bool, float, int]:  # type: ignore[no-untyped-def]
    """The fast path against today's: the same triplets chosen (as a set), the largest
    difference of a chosen pose (max |Δ| of its 4×4 entries, metres for the translation),
    how many solutions hold a different number of alternatives (recovered roots)."""
    same = {(t.node_id, t.blob_index) for t in fast[0]} == {(t.node_id, t.blob_index) for t in today[0]}
    shared = fast[1].keys() & today[1].keys()
    moved = max((float(np.abs(fast[1][j].node_i_from_node_j - today[1][j].node_i_from_node_j).max()) for j in shared),
                default=0.0)
    return same and fast[1].keys() == today[1].keys(), moved, sum(
        len(fast[1][j].alternatives) != len(today[1][j].alternatives) for j in shared)


def bench(length_m: float, turbidity: float, repeat: int) -> None:
    chain = ChainSpec(length_m=length_m)
    sim = simulate_chain(chain, make_shape("s-curve", length_m), WaterModel(turbidity), np.random.default_rng(1),
                         progress=False)
    frames = sim.frames
    cfg = LocaliserConfig()
    reference = DetectorConfig(roi=False)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (31, 31))
    tophat_ms = best_ms(lambda f: cv2.morphologyEx(f.image_rgb, cv2.MORPH_TOPHAT, kernel), frames, repeat)
    fast_ms = best_ms(lambda f: detect_leds(f.image_rgb, f.node_id, cfg.detector), frames, repeat)
    reference_ms = best_ms(lambda f: detect_leds(f.image_rgb, f.node_id, reference), frames, repeat)
    detections = [detect_leds(f.image_rgb, f.node_id, cfg.detector) for f in frames]
    same = all(same_blobs(d, detect_leds(f.image_rgb, f.node_id, reference)) for d, f in zip(detections, frames))
    pairs = list(zip(frames, detections))
    candidates = [triplet_candidates(det, f.camera, chain, f.node_id, cfg.triplets) for f, det in pairs]
    ident_ms = best_ms(lambda pair: triplet_candidates(pair[1], pair[0].camera, chain, pair[0].node_id, cfg.triplets),
                       pairs, repeat)
    items = list(zip(frames, candidates))

    def p3p(item, batched=True, fast=True):  # type: ignore[no-untyped-def]
        return solve_candidates(item[1], chain, item[0].node_id, item[0].camera, reach_slack=cfg.reach_slack,
                                max_curvature_per_m=cfg.max_curvature_per_m, batched=batched, fast=fast)

    fast_pnp_ms = best_ms(p3p, items, repeat)
    pnp_ms = best_ms(lambda item: p3p(item, fast=False), items, repeat)
    reference_pnp_ms = best_ms(lambda item: p3p(item, batched=False), items, repeat)
    same_pnp = all(same_solutions(p3p(item, fast=False), p3p(item, batched=False)) for item in items)
    agreement = [fast_agreement(p3p(item), p3p(item, fast=False)) for item in items]
    leds = {j: chain.nodes[j].led_positions_in_node for j in range(chain.node_count)}

    def bare_p3p(item):  # type: ignore[no-untyped-def]
        frame, cands = item
        for trip in cands:
            cv2.solveP3P(leds[trip.node_id], trip.uv_px.reshape(-1, 1, 2), frame.camera.K, frame.camera.dist,
                         flags=cv2.SOLVEPNP_P3P)

    bare_ms = best_ms(bare_p3p, list(zip(frames, candidates)), repeat)
    n = len(frames)
    print(
        f"{chain.node_count} nodes, {n} frames {frames[0].camera.width}×{frames[0].camera.height}, "
        f"turbidity {turbidity:g}/m, OpenCV threads {cv2.getNumThreads()}:\n"
        f"  detection       {fmt(fast_ms)} | whole-frame reference {fmt(reference_ms)}, "
        f"{reference_ms[0] / fast_ms[0]:4.1f}× (same blobs: {'yes' if same else 'NO'}, "
        f"{sum(len(d.blobs) for d in detections) / n:.1f} per frame) | bare 31×31 top-hat {fmt(tophat_ms)}\n"
        f"  identification  {fmt(ident_ms)} ({sum(map(len, candidates)) / n:.1f} candidate triplets per frame)\n"
        f"  P3P (fast)      {fmt(fast_pnp_ms)} | today's batched path (fast=False) {fmt(pnp_ms)}, "
        f"{pnp_ms[0] / fast_pnp_ms[0]:4.1f}× (same triplets chosen: "
        f"{'yes' if all(a[0] for a in agreement) else 'NO'}; chosen poses moved ≤ "
        f"{max(a[1] for a in agreement):.3f}; {sum(a[2] for a in agreement)} of "
        f"{sum(len(p3p(item)[1]) for item in items)} solutions with other recovered alternatives)\n"
        f"  P3P (today's)   {fmt(pnp_ms)} | per-candidate reference (batched=False) {fmt(reference_pnp_ms)}, "
        f"{reference_pnp_ms[0] / pnp_ms[0]:4.1f}× (same choices, poses and covariances bit for bit: "
        f"{'yes' if same_pnp else 'NO'}) | bare cv2.solveP3P per candidate {fmt(bare_ms)}\n"
        f"  P3P + identification {fmt((fast_pnp_ms[0] + ident_ms[0], fast_pnp_ms[1] + ident_ms[1]))} "
        f"(today's {fmt((pnp_ms[0] + ident_ms[0], pnp_ms[1] + ident_ms[1]))}; "
        f"reference {fmt((reference_pnp_ms[0] + ident_ms[0], reference_pnp_ms[1] + ident_ms[1]))})",
        flush=True,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--length", type=float, default=30.0)
    p.add_argument("--turbidity", default="0.3,1.0")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--threads", type=int, default=1, help="OpenCV threads (default 1: a node's one core)")
    args = p.parse_args()
    cv2.setNumThreads(args.threads)
    for turbidity in (float(v) for v in args.turbidity.split(",")):
        bench(args.length, turbidity, args.repeat)


if __name__ == "__main__":
    main()
