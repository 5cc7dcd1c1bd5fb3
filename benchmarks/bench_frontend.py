"""Cost of the per-frame front end a node could run on board: LED detection, triplet
identification and P3P, per 640×480 frame of a 31-node chain (s-curve).

Prints, per turbidity, ms per frame (best of ``--repeat`` passes over the frames):

- detection: the detector (windows round candidate pixels) against its whole-frame
  reference (``DetectorConfig(roi=False)``, the computation it replaces, run here on
  the same frames), with whether both found the same blobs, and a floor: one bare
  31×31 top-hat of the frame, the cheapest thing a detector must do;
- identification (triplet candidates from the blobs) and P3P (solve, physical prior,
  choice, covariances), with a floor: one bare cv2.solveP3P per candidate triplet.

    python3 benchmarks/bench_frontend.py [--length 30] [--turbidity 0.3,1.0] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from camchain import ChainSpec, LocaliserConfig
from camchain.vision import DetectorConfig, detect_leds, observe_detections, triplet_candidates
from render import WaterModel, make_shape, simulate_chain


def best_ms(run, frames, repeat: int) -> float:  # type: ignore[no-untyped-def]
    """Best of ``repeat`` passes of ``run(frame)`` over ``frames``, ms per frame."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for frame in frames:
            run(frame)
        best = min(best, time.perf_counter() - t0)
    return best / len(frames) * 1e3


def same_blobs(a, b) -> bool:  # type: ignore[no-untyped-def]
    return len(a.blobs) == len(b.blobs) and all(
        x.colour is y.colour and np.allclose(x.uv_px, y.uv_px, atol=1e-9, rtol=0) for x, y in zip(a.blobs, b.blobs))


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

    def observe(pair):  # type: ignore[no-untyped-def]
        frame, det = pair
        return observe_detections(det, frame.camera, chain, frame.node_id, triplets=cfg.triplets,
                                  reach_slack=cfg.reach_slack, max_curvature_per_m=cfg.max_curvature_per_m)

    ident_s, pnp_s = np.inf, np.inf
    for _ in range(repeat):
        timings = [observe(pair).timings_s for pair in pairs]
        ident_s = min(ident_s, sum(t["detect"] for t in timings))
        pnp_s = min(pnp_s, sum(t["pnp"] for t in timings))
    candidates = [triplet_candidates(det, f.camera, chain, f.node_id, cfg.triplets) for f, det in pairs]
    leds = {j: chain.nodes[j].led_positions_in_node for j in range(chain.node_count)}

    def bare_p3p(pair):  # type: ignore[no-untyped-def]
        frame, cands = pair
        for trip in cands:
            cv2.solveP3P(leds[trip.node_id], trip.uv_px.reshape(-1, 1, 2), frame.camera.K, frame.camera.dist,
                         flags=cv2.SOLVEPNP_P3P)

    bare_ms = best_ms(bare_p3p, list(zip(frames, candidates)), repeat)
    n = len(frames)
    print(
        f"{chain.node_count} nodes, {n} frames {frames[0].camera.width}×{frames[0].camera.height}, "
        f"turbidity {turbidity:g}/m:\n"
        f"  detection       {fast_ms:6.2f} ms/frame | whole-frame reference {reference_ms:6.2f} ms/frame "
        f"({reference_ms / fast_ms:4.1f}×; same blobs: {'yes' if same else 'NO'}, "
        f"{sum(len(d.blobs) for d in detections) / n:.1f} per frame) | bare 31×31 top-hat {tophat_ms:5.2f} ms\n"
        f"  identification  {ident_s / n * 1e3:6.2f} ms/frame ({sum(map(len, candidates)) / n:.1f} candidate "
        f"triplets per frame)\n"
        f"  P3P             {pnp_s / n * 1e3:6.2f} ms/frame | bare cv2.solveP3P per candidate {bare_ms:5.2f} ms",
        flush=True,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--length", type=float, default=30.0)
    p.add_argument("--turbidity", default="0.3,1.0")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    for turbidity in (float(v) for v in args.turbidity.split(",")):
        bench(args.length, turbidity, args.repeat)


if __name__ == "__main__":
    main()
