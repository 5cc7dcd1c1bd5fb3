"""The accuracy issue's four targets in one go: `camchain eval --target NAME` for each
(cameras only; node accelerometers; accelerometers at 1640×1232; accelerometers at
c = 1 /m), on the same shapes and noise seeds, and the targets table the README shows,
printed from the evaluations' own verdicts (eval.json's "target" record), never typed.

    python3 benchmarks/accuracy_targets.py [--first-shape-seed 400] [--trials 20] [--jobs 2]
        [--targets cameras,accel,accel-1640,accel-c1] [--node-design NAME] [--out DIR]

Each target's sweep goes to DIR/NAME (eval.json, eval.png, report.html); a target whose
DIR/NAME/eval.json already holds the same command is not run again (--rerun to force),
so an interrupted run resumes. 20 trials of 30 m take 5–10 min per target on 2 cores
(1640×1232: about twice that). Only the public command line is used.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from camchain import ACCURACY_TARGETS

TARGET_OPTIONS = {name: t.options.split() for name, t in ACCURACY_TARGETS.items()}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--first-shape-seed", type=int, default=400, help="shape and noise seed of trial 0 (default 400)")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--targets", default=",".join(TARGET_OPTIONS), help="comma-separated (default: all four)")
    p.add_argument("--node-design", default=None, help="the nodes' LED layout (default: camchain's)")
    p.add_argument("--out", type=Path, default=Path("accuracy_targets"), help="folder (default ./accuracy_targets)")
    p.add_argument("--rerun", action="store_true", help="run every target again even if its eval.json exists")
    args = p.parse_args()
    names = [n.strip() for n in args.targets.split(",") if n.strip()]
    unknown = [n for n in names if n not in TARGET_OPTIONS]
    if unknown:
        p.error(f"unknown targets {unknown}; choose from {', '.join(TARGET_OPTIONS)}")
    rows, commands, header = [], [], ""
    for name in names:
        out = args.out / name
        command = ["camchain", "eval", "--trials", str(args.trials), "--first-shape-seed", str(args.first_shape_seed),
                   "--seed", str(args.first_shape_seed), *TARGET_OPTIONS[name], "--target", name]
        if args.node_design:
            command += ["--node-design", args.node_design]
        commands.append(" ".join(command))
        document = _load(out / "eval.json")
        if args.rerun or document is None or document.get("command") != command:
            print(f"\n== {name}: {' '.join(command)}", flush=True)
            t0 = time.perf_counter()
            run = [sys.executable, "-m", "camchain", *command[1:], "--jobs", str(args.jobs), "--out", str(out),
                   "--force"]
            if subprocess.run(run).returncode != 0:
                print(f"{name}: camchain eval failed; the other targets go on", flush=True)
                continue
            document = _load(out / "eval.json")
            if document is None:
                continue
            document["command"] = command
            tmp = out / "eval.json.tmp"
            tmp.write_text(json.dumps(document, indent=1))
            tmp.replace(out / "eval.json")
            print(f"{name}: {time.perf_counter() - t0:.0f} s", flush=True)
        rows.append(document["target"]["row"])
        header = document["target"]["header"]
    print(f"\nTargets against this code, shapes {args.first_shape_seed}–{args.first_shape_seed + args.trials - 1}:")
    print(header)
    print("\n".join(rows))
    print("\nCommands:\n" + "\n".join(commands))
    return 0


def _load(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


if __name__ == "__main__":
    sys.exit(main())
