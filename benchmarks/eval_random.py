"""Accuracy on random tether shapes nobody tuned to (`--scenario random`): the robot's
error, stated σ, NEES and verdict per shape, and the summary — median, RMS and 95th
percentile of the error, mean σ, mean NEES with its 95 % χ² bounds.

    python3 benchmarks/eval_random.py [--shapes 100-119] [--seed 1] [--turbidity 0.3]
        [--length 30] [--jobs 2] [--hardware-error default] [--aiding accel,depth]

Shape seeds 100 and up were never looked at while the localiser was built; keep it so.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy.stats import chi2

from render import run_closed_loop


def seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def one(args: tuple[int, int, float, float, str | None, str | None]) -> dict:
    shape_seed, seed, turbidity, length, hardware, aiding = args
    out = run_closed_loop(scenario="random", shape_seed=shape_seed, seed=seed, turbidity_per_m=turbidity,
                          length_m=length, hardware_error=hardware, progress=False, aiding=aiding)
    r = out.result["robot"]
    return {"shape": shape_seed, "error_m": r["error_m"], "sigma_m": r["sigma_m"], "nees": r["nees"],
            "verdict": r["verdict"], "links": sum(ln["used"] for ln in out.result["links"])}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shapes", default="100-119")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--turbidity", type=float, default=0.3)
    p.add_argument("--length", type=float, default=30.0)
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--hardware-error", default=None, help="as camchain run's (e.g. default); default: perfect")
    p.add_argument("--aiding", default=None, help="as camchain run's (e.g. accel,depth or all); default: cameras only")
    args = p.parse_args()
    jobs = [(s, args.seed, args.turbidity, args.length, args.hardware_error, args.aiding) for s in seeds(args.shapes)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(one, jobs))
    print(f"{len(rows)} random shapes in {time.perf_counter() - t0:.0f} s, {args.length:g} m, "
          f"c = {args.turbidity} /m, noise seed {args.seed}, hardware error {args.hardware_error or 'none'}, "
          f"aiding {args.aiding or 'none'}")
    print(f"{'shape':>5} {'error m':>8} {'σ m':>7} {'NEES':>8} {'links':>5}  verdict")
    for r in rows:
        err = f"{r['error_m']:8.3f}" if r["error_m"] is not None else f"{'-':>8}"
        sig = f"{r['sigma_m']:7.3f}" if r["sigma_m"] is not None else f"{'-':>7}"
        nees = f"{r['nees']:8.1f}" if r["nees"] is not None else f"{'-':>8}"
        print(f"{r['shape']:>5} {err} {sig} {nees} {r['links']:>5}  {r['verdict']}")
    found = [r for r in rows if r["error_m"] is not None]
    err = np.array([r["error_m"] for r in found])
    nees = np.array([r["nees"] for r in found])
    n = len(found)
    lo, hi = chi2.ppf(0.025, 3 * n) / n, chi2.ppf(0.975, 3 * n) / n  # mean of n χ²(3)
    print(f"robot error: median {np.median(err):.3f} m, RMS {np.sqrt(np.mean(err**2)):.3f} m, "
          f"95th percentile {np.percentile(err, 95):.3f} m, max {err.max():.3f} m")
    print(f"mean stated σ {np.mean([r['sigma_m'] for r in found]):.3f} m; mean NEES {nees.mean():.1f} "
          f"(95 % bounds for an honest σ: {lo:.2f}–{hi:.2f}); median NEES {np.median(nees):.1f}")
    verdicts = [r["verdict"] for r in rows]
    print(f"ok {verdicts.count('ok')}, lost {verdicts.count('lost')}, flagged {verdicts.count('flagged')}, "
          f"confident wrong {verdicts.count('CONFIDENT WRONG')}")


if __name__ == "__main__":
    main()
