"""The batch chain solve's cost (`localise(...).timings_s["solve"]`), old against new in
one run: the s-curve and random shapes, 31 and 121 nodes, with and without hardware error.

Each case is rendered once (`render.run_closed_loop`, whose localiser chain and frames are
kept); then a worker process times the solve on every case with the current code, and
another with the baseline's code (``--baseline REV``, default: where this branch left
main, unpacked by ``git archive``), alternating for ``--reps`` rounds and keeping each
case's fastest (the machine is shared). "solve" is everything after detection and PnP:
outlier rounds, sheath fallback, the joint per-LED refinement with its bend-prior
rescaling, partial views and the marginals; it does not include the Cramér–Rao bound,
which `camchain run` computes for scoring only (result.json's "bound"). Also printed:
the robot's error under both (they should agree to numerical noise) and how many links
the new code used, "same" if the old used exactly those.

    python3 benchmarks/bench_solve.py [--cases s-curve:30,random:30:3,random:30:7:hw,s-curve:120]
        [--baseline REV] [--reps 3] [--node-design NAME] [--cache DIR]

A case is SCENARIO:LENGTH_M[:SHAPE_SEED][:hw] (hw: --hardware-error default); seed =
shape seed (1 for the s-curve). With ``--cache DIR`` a rendered case is kept there
(named by case and node design) and reused by later runs. The workers inherit the environment: on a shared machine
OPENBLAS_NUM_THREADS=1 keeps BLAS from oversubscribing the cores (the old dense
variance-component estimate and the dense marginals fallback suffer most from it).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DEFAULT_CASES = "s-curve:30,random:30:3,random:30:7:hw,random:30:8:hw,random:30:12,s-curve:120,random:120:2"
REPO = Path(__file__).resolve().parents[1]


def render_case(spec: str, folder: Path, design: dict, cache: Path | None = None) -> Path:
    """Render one case; pickle its frames, the localiser's chain and the robot's truth."""
    if cache is not None:
        name = "_".join([spec.replace(":", "-"), design.get("node_design", "default")])
        path = cache / f"{name}.pkl"
        if not path.exists():
            cache.mkdir(parents=True, exist_ok=True)
            render_case(spec, folder, design).replace(path)
        return path
    from render import run_closed_loop

    parts = spec.split(":")
    scenario, length = parts[0], float(parts[1])
    shape_seed = int(parts[2]) if len(parts) > 2 and parts[2] != "hw" else 1
    out = run_closed_loop(scenario=scenario, length_m=length, shape_seed=shape_seed, seed=shape_seed,
                          hardware_error="default" if parts[-1] == "hw" else None, progress=False, **design)
    robot = out.chain.robot_id
    path = folder / f"case{len(list(folder.iterdir()))}.pkl"
    with open(path, "wb") as f:
        pickle.dump({"spec": spec, "frames": out.frames, "chain": out.chain,
                     "robot_truth": out.truth.world_from_node[robot]}, f)
    return path


def worker(paths: list[str]) -> None:
    """Time the solve of every case once with whatever camchain is on the path; JSON out."""
    from camchain import localise

    out = []
    for path in paths:
        with open(path, "rb") as f:
            case = pickle.load(f)
        loc = localise(case["frames"], case["chain"])
        robot = case["chain"].robot_id
        pose = loc.estimate.world_from_node.get(robot)
        err = float(np.linalg.norm(pose[:3, 3] - case["robot_truth"][:3, 3])) if pose is not None else None
        used = sorted((r.from_id, r.to_id) for r in loc.links if r.used)
        out.append({"solve_s": loc.timings_s["solve"], "robot_error_m": err, "links_used": used})
    print(json.dumps(out))


def baseline_tree(rev: str, folder: Path) -> Path:
    """The baseline's source unpacked into ``folder`` (default rev: the merge base with main)."""
    if rev == "merge-base":
        rev = subprocess.run(["git", "-C", str(REPO), "merge-base", "HEAD", "main"], check=True,
                             capture_output=True, text=True).stdout.strip()
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def run_worker(source: Path, paths: list[Path]) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": str(source)}
    done = subprocess.run([sys.executable, __file__, "--worker", *map(str, paths)], env=env, check=True,
                          capture_output=True, text=True, cwd=source)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", default=DEFAULT_CASES)
    p.add_argument("--baseline", default="merge-base", help="git revision of the old code (default: the merge "
                                                             "base of HEAD and main)")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--node-design", default=None, help="the chain's node design (default: camchain's default)")
    p.add_argument("--cache", type=Path, default=None, help="keep rendered cases in DIR and reuse them")
    p.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        worker(args.worker)
        return
    with tempfile.TemporaryDirectory() as tmp:
        cases_dir, old_dir = Path(tmp, "cases"), Path(tmp, "baseline")
        cases_dir.mkdir()
        old_dir.mkdir()
        baseline_tree(args.baseline, old_dir)
        specs = args.cases.split(",")
        t0 = time.perf_counter()
        design = {} if args.node_design is None else {"node_design": args.node_design}
        paths = [render_case(spec, cases_dir, design, args.cache) for spec in specs]
        print(f"rendered {len(specs)} cases in {time.perf_counter() - t0:.0f} s", flush=True)
        best: dict[str, list[dict]] = {}
        for _ in range(args.reps):  # alternate, so both see the same load
            for label, source in (("old", old_dir), ("new", REPO)):
                runs = run_worker(source, paths)
                best[label] = runs if label not in best else [
                    min(a, b, key=lambda r: r["solve_s"]) for a, b in zip(best[label], runs)]
        for spec, old, new in zip(specs, best["old"], best["new"]):
            nodes = int(round(float(spec.split(":")[1]))) + 1

            def err(r: dict) -> str:
                return "-" if r["robot_error_m"] is None else f"{r['robot_error_m']:.4f} m"

            same = "same" if old.get("links_used") == new.get("links_used") else "DIFFER"
            print(f"{spec:22s} {nodes:4d} nodes: solve old {old['solve_s']:6.2f} s, new {new['solve_s']:6.2f} s "
                  f"({old['solve_s'] / new['solve_s']:4.1f}x) | robot error old {err(old)}, new {err(new)} "
                  f"| links used {len(new.get('links_used', []))} ({same})")


if __name__ == "__main__":
    main()
