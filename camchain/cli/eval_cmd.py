"""`camchain eval`: many closed-loop runs on shapes nobody tuned to, and the statistics
that say whether the accuracy and its stated σ hold (render.evaluation, camchain.trials).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

from camchain import constants
from camchain.aiding import parse_aiding
from camchain.cli.common import (
    bounded_int,
    non_negative_float,
    non_negative_int,
    out_path,
    positive_float,
    positive_int,
    prepare_out_dir,
    resolution,
    saving,
)
from camchain.cli.sweeps import add_scheduler_option, sweep_executor, where
from camchain.errors import ConfigError
from camchain.spec import DEFAULT_DESIGN, NODE_DESIGNS
from camchain.io.dataset import check_chain_size
from camchain.io.files import write_json_atomic
from camchain.trials import MARKDOWN_HEADER, SCHEMA, format_trials, markdown_row, summarise_trials
from render.closed_loop import SCENARIOS, WATER_TYPES
from render.evaluation import FIRST_HELD_OUT_SHAPE_SEED, make_trials, run_trials

log = logging.getLogger(__name__)

MAX_TRIALS = 10_000

HELP = f"""\
Run N closed loops (render → detect → P3P → solve → score) and report whether the
accuracy and its stated uncertainty hold: the robot's error (median, RMS, 95th
percentile), its mean stated σ, its mean NEES against the 95 % band an honest σ stays
in, the Cramér–Rao bound (RMS error / RMS bound: 1 = the estimator extracts all the
information the detections hold), and, over all nodes, the error, the NEES and the
share localised.

Trial i uses shape seed FIRST+i (--first-shape-seed, default {FIRST_HELD_OUT_SHAPE_SEED}: shapes
from {FIRST_HELD_OUT_SHAPE_SEED} up were never looked at while the localiser was built) and noise
seed SEED+i, so every trial is reproducible alone with
`camchain run --scenario S --shape-seed FIRST+i --seed SEED+i` and the same options.
Trials run in parallel over --jobs local processes, or on the workers of an existing
Dask cluster with --scheduler tcp://HOST:8786 (pip install 'camchain[dask]'); every
trial carries its own seeds, so the numbers do not depend on where it ran. A trial that
fails is reported and the sweep goes on.

With --out DIR: DIR/eval.json (schema {SCHEMA}: options, every trial's record, the
summary), DIR/eval.png (error against σ and bound; NEES against its band) and
DIR/report.html (the sweep at a glance: `camchain report --help`).
"""


def register(subparsers: argparse._SubParsersAction) -> None:  # noqa: SLF001
    p = subparsers.add_parser(
        "eval", help="many simulated runs on unseen shapes: error, σ, NEES and the Cramér–Rao bound",
        description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--trials", type=bounded_int(1, MAX_TRIALS), default=20, metavar="N",
                   help="number of runs (default 20)")
    p.add_argument("--scenario", choices=[s for s in SCENARIOS if s != "dynamic"], default="random",
                   help="tether shape (default random: a new shape per trial)")
    p.add_argument("--first-shape-seed", type=non_negative_int, default=FIRST_HELD_OUT_SHAPE_SEED, metavar="N",
                   help=f"shape seed of trial 0 (default {FIRST_HELD_OUT_SHAPE_SEED})")
    p.add_argument("--seed", type=non_negative_int, default=1, help="noise seed of trial 0 (default 1)")
    p.add_argument("--turbidity", type=non_negative_float, default=0.3, metavar="C",
                   help="beam attenuation at green, 1/m (default 0.3)")
    p.add_argument("--water", choices=WATER_TYPES, default="3C", help="water type (default 3C)")
    p.add_argument("--length", type=positive_float, default=constants.DEFAULT_TETHER_LENGTH_M, metavar="M",
                   help="tether length in metres (default 30)")
    p.add_argument("--spacing", type=positive_float, default=constants.DEFAULT_SPACING_M, metavar="M",
                   help="arc length between nodes in metres (default 1)")
    p.add_argument("--resolution", type=resolution, default=None, metavar="WxH",
                   help="node camera resolution (default 640x480)")
    p.add_argument("--hardware-error", default=None, metavar="SPEC",
                   help="as `camchain run --hardware-error` ('default' = 0.5,0.2,0.5,5,1,0.3,1; default: perfect nodes)")
    p.add_argument("--node-design", choices=list(NODE_DESIGNS), default=DEFAULT_DESIGN, metavar="NAME",
                   help="the nodes' LED layout (default %(default)s; one of " + ", ".join(NODE_DESIGNS) + ")")
    p.add_argument("--bend-sigma-deg", type=non_negative_float, default=None, metavar="DEG",
                   help="σ of the smooth-bend prior per span, degrees (default: from the tether's physics, "
                        "0.33° at 1 m spacing; 0 = off)")
    p.add_argument("--aiding", default=None, metavar="SENSOR[,SENSOR...]",
                   help="as `camchain run --aiding` (accel, depth, heading, chord, all; default: cameras only)")
    p.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1, metavar="J",
                   help=f"parallel local processes (default: the CPUs, {os.cpu_count() or 1})")
    add_scheduler_option(p)
    p.add_argument("--out", metavar="DIR", type=out_path, help="write DIR/eval.json, DIR/eval.png and DIR/report.html")
    p.add_argument("--force", action="store_true", help="--out may replace an earlier eval in DIR")
    p.add_argument("--json", action="store_true", help="print eval.json to stdout instead of the table")
    p.add_argument("--markdown", metavar="LABEL",
                   help="also print the summary as a row of the README's accuracy table, labelled LABEL")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def run_options(args: argparse.Namespace) -> dict[str, Any]:
    """The `run_closed_loop` options every trial shares."""
    return {
        "scenario": args.scenario, "turbidity_per_m": args.turbidity, "water_type": args.water,
        "length_m": args.length, "spacing_m": args.spacing, "resolution_px": args.resolution,
        "hardware_error": args.hardware_error, "bend_sigma_deg": args.bend_sigma_deg,
        "aiding": [k.value for k in parse_aiding(args.aiding)],
        "node_design": args.node_design,
    }


def _main(args: argparse.Namespace) -> int:
    check_chain_size(args.length, args.spacing)
    if args.hardware_error is not None:
        from render.hardware import HardwareError

        HardwareError.parse(args.hardware_error)  # a bad spec fails now, not in N workers
    out_dir = _prepare(args.out, args.force) if args.out else None
    options = run_options(args)
    trials = make_trials(args.trials, first_shape_seed=args.first_shape_seed, seed=args.seed, **options)
    t0 = time.perf_counter()
    jobs = min(args.jobs, args.trials)
    with sweep_executor(args, jobs) as executor:
        records = run_trials(trials, jobs=jobs, executor=executor, progress=not args.no_progress)
    summary = summarise_trials(records)
    document = {
        "schema": SCHEMA,
        "options": {**{k: (list(v) if isinstance(v, tuple) else v) for k, v in options.items()},
                    "trials": args.trials, "first_shape_seed": args.first_shape_seed, "seed": args.seed},
        "ran": where(args, jobs),
        "summary": summary,
        "trials": records,
        "seconds": time.perf_counter() - t0,
    }
    if args.json:
        print(json.dumps(document, indent=2))
    else:
        print(format_trials(records, summary))
        print(f"{len(records)} trials in {document['seconds']:.0f} s {document['ran']}")
        if args.markdown:
            print(MARKDOWN_HEADER)
            print(markdown_row(summary, args.markdown))
    if out_dir is not None:
        _save(Path(out_dir), document, records, summary)
        if not args.json:
            print(f"wrote {Path(out_dir) / 'eval.json'}, {Path(out_dir) / 'eval.png'} and "
                  f"{Path(out_dir) / 'report.html'}")
    return 0


def _prepare(path: str, force: bool) -> Path:
    """The output folder, created; one that holds an earlier eval is refused without --force."""
    out = prepare_out_dir(path, force=True)
    if (out / "eval.json").exists() and not force:
        raise ConfigError(f"output directory {str(out)!r} already holds an evaluation (eval.json); "
                          "pass --force to replace it, or choose another folder")
    return out


def _save(out_dir: Path, document: dict[str, Any], records: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    from camchain.io.plot import plot_trials
    from camchain.io.report import write_report

    with saving(f"the evaluation to {str(out_dir)!r}"):
        write_json_atomic(out_dir / "eval.json", document)
        plot_trials(records, summary, out_dir / "eval.png")
        write_report(out_dir)
