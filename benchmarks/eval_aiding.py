"""What each aiding sensor does (`camchain run --aiding`): the robot's error, stated σ
and NEES per sensor set, on the corner, the default s-curve and random shapes, with
perfect and with imperfect hardware.

    python3 benchmarks/eval_aiding.py [--shapes 100-109] [--configs none/accel/depth/accel,depth/all]
        [--hardware none,default] [--seed 1] [--jobs 1] [--rows rows.jsonl]

Each run is appended to ``--rows`` (JSON lines) as it finishes, and runs already there
are not repeated, so an interrupted sweep resumes. The summary per (scenario set,
hardware, sensors): median and RMS robot error, mean stated σ (√trace), mean NEES with
its 95 % χ²(3n)/n bounds, and the verdicts.
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from render import run_closed_loop


#: run_closed_loop's node_design keyword, set from --node-design before the workers fork
NODE_DESIGN: dict = {}


def one(job: tuple[str, int, str, str, int]) -> dict:
    scenario, shape_seed, hardware, aiding, seed = job
    try:
        return _one(job)
    except Exception as exc:  # a crash is a result too (reported as "crashed"), not the end of the sweep
        return {"scenario": scenario, "shape": shape_seed, "hardware": hardware, "aiding": aiding, "seed": seed,
                "error_m": None, "sigma_m": None, "nees": None, "verdict": f"crashed: {type(exc).__name__}"}


def _one(job: tuple[str, int, str, str, int]) -> dict:
    scenario, shape_seed, hardware, aiding, seed = job
    out = run_closed_loop(scenario=scenario, shape_seed=shape_seed, seed=seed, progress=False,
                          hardware_error=None if hardware == "none" else hardware,
                          aiding=None if aiding == "none" else aiding, **NODE_DESIGN)
    r = out.result["robot"]
    return {"scenario": scenario, "shape": shape_seed, "hardware": hardware, "aiding": aiding, "seed": seed,
            "error_m": r["error_m"], "sigma_m": r["sigma_m"], "nees": r["nees"], "verdict": r["verdict"]}


def key(row: dict) -> tuple:
    return (row["scenario"], row["shape"], row["hardware"], row["aiding"], row["seed"])


def summary(rows: list[dict]) -> str:
    found = [r for r in rows if r["error_m"] is not None and r["nees"] is not None]
    if not found:
        return "| - | - | - | - | " + f"{len(rows)} lost |"
    err = np.array([r["error_m"] for r in found])
    nees = np.array([r["nees"] for r in found])
    n = len(found)
    lo, hi = chi2.ppf(0.025, 3 * n) / n, chi2.ppf(0.975, 3 * n) / n
    verdicts = [r["verdict"] for r in rows]
    return (f"| {np.median(err):.3f} | {np.sqrt(np.mean(err**2)):.3f} | {np.mean([r['sigma_m'] for r in found]):.3f} "
            f"| {nees.mean():.1f} [{lo:.2f}–{hi:.2f}] | {verdicts.count('ok')} ok, "
            f"{len(rows) - verdicts.count('ok')} other |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shapes", default="100-109")
    p.add_argument("--scenarios", default="corner,s-curve,random")
    p.add_argument("--configs", default="none/accel/depth/accel,depth/all")
    p.add_argument("--hardware", default="none,default")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--node-design", default=None, help="the nodes' LED layout (default: camchain's)")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--rows", default="aiding_rows.jsonl")
    args = p.parse_args()
    if args.node_design is not None:
        NODE_DESIGN["node_design"] = args.node_design
    a, b = (int(v) for v in args.shapes.split("-"))
    configs = args.configs.split("/")
    jobs = []
    for hardware in args.hardware.split(","):
        for scenario in args.scenarios.split(","):
            for shape in (range(a, b + 1) if scenario == "random" else [0]):
                jobs += [(scenario, shape, hardware, aiding, args.seed) for aiding in configs]
    path = Path(args.rows)
    done = {key(r): r for r in map(json.loads, path.read_text().splitlines())} if path.exists() else {}
    todo = [j for j in jobs if j not in done]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool, path.open("a") as sink:
        for row in pool.map(one, todo):
            done[key(row)] = row
            sink.write(json.dumps(row) + "\n")
            sink.flush()
    print("| scenario | hardware | aiding | robot error median m | RMS m | mean σ m | mean NEES [95 % bounds] | verdicts |")
    print("|---|---|---|---|---|---|---|---|")
    for hardware in args.hardware.split(","):
        for scenario in args.scenarios.split(","):
            for aiding in configs:
                rows = [r for k, r in done.items() if k[0] == scenario and k[2] == hardware and k[3] == aiding
                        and (scenario != "random" or a <= k[1] <= b)]
                label = f"random {args.shapes}" if scenario == "random" else scenario
                print(f"| {label} | {hardware} | {aiding} {summary(rows)}")


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
