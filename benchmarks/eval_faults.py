"""Faults survived? Each `camchain run --fault` case over several seeds: the robot's
error, its stated σ, NEES, and the verdict (ok = within 3σ, lost or flagged — the localiser says its chain contradicts itself —,
CONFIDENT WRONG).

    python3 benchmarks/eval_faults.py [--seeds 1-10] [--jobs 2] [--length 30]
        [--faults dead-camera:7,knock:9:3] [--markdown]

The seed changes the sensor noise and the faults' own randomness (where reflections
fall, which bytes of a frame are lost). 30 m s-curve at c = 0.3 /m unless a case
names another scenario. Prints one row per fault (medians and worst cases) and, with
--markdown, the table for the README.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from render import run_closed_loop

#: (label, scenario, fault specs)
CASES = [
    ("none", "s-curve", []),
    ("dead camera (node 7)", "s-curve", ["dead-camera:7"]),
    ("dead LEDs (node 12)", "s-curve", ["dead-leds:12"]),
    ("one LED dead (node 12, LED 1)", "s-curve", ["dead-led:12:1"]),
    ("reflections and lamps", "s-curve", ["reflections"]),
    ("murky plume, nodes 8-14 (4x)", "s-curve", ["murky:8-14"]),
    ("corrupt frame (node 5)", "s-curve", ["corrupt-frame:5"]),
    ("black frame (node 5)", "s-curve", ["black-frame:5"]),
    ("saturated frame (node 5)", "s-curve", ["saturated-frame:5"]),
    ("missing frame (node 5)", "s-curve", ["missing-frame:5"]),
    ("frames swapped (nodes 9, 10)", "s-curve", ["swapped-frames:9:10"]),
    ("knocked 3° (node 9)", "s-curve", ["knock:9:3"]),
    ("knocked 8° (node 20)", "s-curve", ["knock:20:8"]),
    ("corner", "corner", []),
    ("corner, sheath half hidden (node 12)", "corner", ["sheath-hidden:12"]),
]


#: run_closed_loop's node_design keyword, set from --node-design before the workers fork
NODE_DESIGN: dict = {}


def seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def one(args: tuple[str, str, list[str], int, float]) -> dict:
    label, scenario, faults, seed, length = args
    out = run_closed_loop(scenario=scenario, length_m=length, seed=seed, faults=faults, progress=False,
                          **NODE_DESIGN)
    r = out.result["robot"]
    return {"label": label, "seed": seed, "error_m": r["error_m"], "sigma_m": r["sigma_m"], "nees": r["nees"],
            "verdict": r["verdict"], "links_used": sum(ln["used"] for ln in out.result["links"]),
            "failed": len([v for v in out.result["failed_frames"].values() if v != "no frame"])}


def summarise(rows: list[dict]) -> dict:
    found = [r for r in rows if r["error_m"] is not None]
    err = np.array([r["error_m"] for r in found]) if found else np.array([np.nan])
    sig = np.array([r["sigma_m"] for r in found]) if found else np.array([np.nan])
    nees = np.array([r["nees"] for r in found]) if found else np.array([np.nan])
    verdicts = [r["verdict"] for r in rows]
    return {
        "n": len(rows), "median_error_m": float(np.median(err)), "max_error_m": float(np.max(err)),
        "median_sigma_m": float(np.median(sig)), "median_nees": float(np.median(nees)), "max_nees": float(np.max(nees)),
        "ok": verdicts.count("ok"), "lost": verdicts.count("lost") + verdicts.count("flagged"),
        "wrong": verdicts.count("CONFIDENT WRONG"),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", default="1-10")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--length", type=float, default=30.0)
    p.add_argument("--node-design", default=None, help="the nodes' LED layout (default: camchain's)")
    p.add_argument("--faults", default=None, help="comma-separated fault specs: run only those cases")
    p.add_argument("--markdown", action="store_true")
    args = p.parse_args()
    if args.node_design is not None:
        NODE_DESIGN["node_design"] = args.node_design
    cases = CASES
    if args.faults:
        wanted = args.faults.split(",")
        cases = [c for c in CASES if any(w in c[2] for w in wanted)] or [(w, "s-curve", [w]) for w in wanted]
    jobs = [(label, scenario, faults, seed, args.length) for label, scenario, faults in cases for seed in seeds(args.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(one, jobs))
    print(f"{len(jobs)} runs in {time.perf_counter() - t0:.0f} s ({args.jobs} jobs), seeds {args.seeds}, "
          f"{args.length:g} m, c = 0.3 /m")
    head = "| fault | robot error, median (max) | stated σ, median | NEES, median (max) | ok / lost or flagged / confident wrong |"
    print(head if args.markdown else head.replace("|", " ").strip())
    if args.markdown:
        print("|---|---|---|---|---|")
    for label, scenario, faults in cases:
        s = summarise([r for r in rows if r["label"] == label])
        print(f"| {label} | {s['median_error_m']:.2f} m ({s['max_error_m']:.2f}) | {s['median_sigma_m']:.2f} m | "
              f"{s['median_nees']:.1f} ({s['max_nees']:.1f}) | {s['ok']} / {s['lost']} / {s['wrong']} |")
    wrong = [r for r in rows if r["verdict"] == "CONFIDENT WRONG"]
    for r in wrong:
        print(f"confident wrong: {r['label']} seed {r['seed']}: error {r['error_m']:.2f} m, "
              f"σ {r['sigma_m']:.2f} m, NEES {r['nees']:.1f}")


if __name__ == "__main__":
    main()
