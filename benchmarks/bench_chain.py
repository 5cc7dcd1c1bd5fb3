"""Cost of the whole chain for a 31-node and a 121-node tether (640×480, s-curve, c = 0.3).

Prints, per chain: node-views rendered per second, LED detection ms per frame (with a
baseline in the same run: one bare 31×31 top-hat of the frame, the cheapest thing a
detector must do), PnP ms per frame (localise's "pnp": P3P, prior, choice, covariances,
root recovery; and the same alone, batched, against the per-candidate reference
``solve_candidates(batched=False)`` on the same candidates), and solve seconds for the
between-factor graph alone (baseline) and for the full solve (outlier rounds + joint per-LED refinement with
the bend prior). A camera should not pay for nodes it cannot see: render and detection
per view should not grow with the chain; the solve grows with the node count.

    python3 benchmarks/bench_chain.py [--lengths 30,120] [--turbidity 0.3]
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from camchain import ChainSpec, LocaliserConfig, localise
from camchain.vision import detect_leds, solve_candidates, triplet_candidates
from render import WaterModel, make_shape, simulate_chain


def bench(length_m: float, turbidity: float) -> None:
    chain = ChainSpec(length_m=length_m)
    sim = simulate_chain(chain, make_shape("s-curve", length_m), WaterModel(turbidity), np.random.default_rng(1), progress=False)
    views = len(sim.frames)
    render_s = sim.timings_s["render"]
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (31, 31))
    t0 = time.perf_counter()
    for f in sim.frames:
        cv2.morphologyEx(f.image_rgb, cv2.MORPH_TOPHAT, kernel)
    baseline_ms = (time.perf_counter() - t0) / views * 1e3
    t0 = time.perf_counter()
    for f in sim.frames:
        detect_leds(f.image_rgb, f.node_id)
    detect_ms = (time.perf_counter() - t0) / views * 1e3
    cfg = LocaliserConfig()
    candidates = [(f, triplet_candidates(detect_leds(f.image_rgb, f.node_id), f.camera, chain, f.node_id, cfg.triplets))
                  for f in sim.frames]
    p3p_ms = {}
    for batched in (True, False):  # the batched path and the per-candidate reference, same candidates
        t0 = time.perf_counter()
        for f, cands in candidates:
            solve_candidates(cands, chain, f.node_id, f.camera, reach_slack=cfg.reach_slack,
                             max_curvature_per_m=cfg.max_curvature_per_m, batched=batched)
        p3p_ms[batched] = (time.perf_counter() - t0) / views * 1e3
    between = localise(sim.frames, chain, LocaliserConfig(joint_leds=False, bend_sigma_rad=None))
    full = localise(sim.frames, chain)
    robot = chain.robot_id
    err = np.linalg.norm(full.estimate.world_from_node[robot][:3, 3] - sim.truth.world_from_node[robot][:3, 3]) \
        if robot in full.estimate.world_from_node else float("nan")
    print(
        f"{chain.node_count:4d} nodes: render {views / render_s:5.1f} views/s | "
        f"detect {detect_ms:6.1f} ms/frame (bare top-hat baseline {baseline_ms:5.1f} ms) | "
        f"pnp {full.timings_s['pnp'] / views * 1e3:5.1f} ms/frame (P3P alone {p3p_ms[True]:5.1f}, "
        f"per-candidate reference {p3p_ms[False]:5.1f}) | "
        f"solve: between-only {between.timings_s['solve']:6.2f} s, full {full.timings_s['solve']:6.2f} s | "
        f"robot error {err:.3f} m",
        flush=True,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--lengths", default="30,120")
    p.add_argument("--turbidity", type=float, default=0.3)
    args = p.parse_args()
    for length in (float(v) for v in args.lengths.split(",")):
        bench(length, args.turbidity)


if __name__ == "__main__":
    main()
