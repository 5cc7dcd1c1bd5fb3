"""Accuracy of the camera chain over seeds: robot and node errors, links used.

    python3 benchmarks/eval_accuracy.py --turbidity 0.3 --seeds 1-10 [--scenario s-curve]
        [--length 30] [--cache DIR]

With --cache, rendered frames are kept per (scenario, length, turbidity, seed) so the
localiser can be re-evaluated without re-rendering. Prints one line per seed and a
summary (median, mean, max of the robot error).
"""

from __future__ import annotations

import argparse
import pickle
import time
from pathlib import Path

import numpy as np

from camchain import ChainSpec, localise, score_nodes
from render import WaterModel, make_shape, simulate_chain


def seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--turbidity", type=float, default=0.3)
    p.add_argument("--water", default="3C")
    p.add_argument("--scenario", default="s-curve")
    p.add_argument("--length", type=float, default=30.0)
    p.add_argument("--spacing", type=float, default=1.0)
    p.add_argument("--seeds", type=seeds, default=seeds("1-10"))
    p.add_argument("--cache", type=Path)
    args = p.parse_args()
    chain = ChainSpec(length_m=args.length, spacing_m=args.spacing)
    shape = make_shape(args.scenario, args.length)
    water = WaterModel(turbidity_per_m=args.turbidity, water_type=args.water)
    robot_errors = []
    for seed in args.seeds:
        sim = None
        key = f"{args.scenario}_{args.length:g}_{args.spacing:g}_{args.water}_{args.turbidity:g}_{seed}.pkl"
        if args.cache and (args.cache / key).exists():
            sim = pickle.loads((args.cache / key).read_bytes())
        t0 = time.perf_counter()
        if sim is None:
            sim = simulate_chain(chain, shape, water, np.random.default_rng(seed), progress=False)
            if args.cache:
                args.cache.mkdir(parents=True, exist_ok=True)
                (args.cache / key).write_bytes(pickle.dumps(sim))
        t_render = time.perf_counter() - t0
        t0 = time.perf_counter()
        loc = localise(sim.frames, chain)
        t_loc = time.perf_counter() - t0
        scores = score_nodes(loc, sim.truth)
        robot = scores[chain.robot_id]
        used = sum(1 for r in loc.links if r.used)
        lost = [s.node_id for s in scores if s.position_error_m is None]
        err = robot.position_error_m
        robot_errors.append(np.inf if err is None else err)
        worst = max((s.position_error_m or 0.0) for s in scores)
        print(
            f"seed {seed:3d}  robot error {'  lost' if err is None else f'{err:6.3f}'} m  "
            f"σ {robot.position_sigma_m or float('nan'):6.3f} m  worst node {worst:6.3f} m  "
            f"links used {used:3d}/{len(loc.links)}  not localised {lost}  "
            f"render {t_render:5.1f} s  localise {t_loc:5.2f} s",
            flush=True,
        )
    e = np.array(robot_errors)
    finite = e[np.isfinite(e)]
    print(
        f"robot error over {len(e)} seeds: median {np.median(e):.3f} m, "
        f"mean {finite.mean() if len(finite) else float('nan'):.3f} m (of {len(finite)} localised), "
        f"max {e.max():.3f} m"
    )


if __name__ == "__main__":
    main()
