"""`camchain eval`: many closed-loop runs on shapes nobody tuned to, and the statistics
that say whether the accuracy and its stated σ hold (render.evaluation, camchain.trials).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path
from typing import Any

from camchain.cli.common import non_negative_float, positive_float, resolution, saving
from camchain.cli.sweep import (
    add_sweep_options,
    prepare_sweep_dir,
    shared_run_options,
    sweep_executor,
    sweep_options_record,
)
from camchain import constants
from camchain.cli.sweep import where
from camchain.spec import DEFAULT_DESIGN, NODE_DESIGNS
from camchain.io.dataset import check_chain_size
from camchain.io.files import write_json_atomic
from camchain.targets import TARGETS, TARGETS_HEADER, judge_target
from camchain.trials import MARKDOWN_HEADER, SCHEMA, format_trials, markdown_row, summarise_trials
from render.evaluation import FIRST_HELD_OUT_SHAPE_SEED, make_trials, run_trials

log = logging.getLogger(__name__)


_TARGET_LINES = "\n".join(f"  {t.name:11s} {t.label}: {t.options}" for t in TARGETS.values())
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

With --target NAME the sweep is also judged against one of the accuracy issue's targets
(robot median and RMS ≤ the limit, mean NEES inside its band, RMS ≤ 1.3 × the bound, on
≥ 20 random 30 m shapes with the default hardware error): it prints the targets-table
row and eval.json gets a "target" record. The run's options must be the target's:
{_TARGET_LINES}
All four in one go: `python3 benchmarks/accuracy_targets.py`.
"""


def register(subparsers: argparse._SubParsersAction) -> None:  # noqa: SLF001
    p = subparsers.add_parser(
        "eval", help="many simulated runs on unseen shapes: error, σ, NEES and the Cramér–Rao bound",
        description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_sweep_options(p, default_trials=20, trials_help="number of runs",
                      out_help="write DIR/eval.json, DIR/eval.png and DIR/report.html")
    p.add_argument("--turbidity", type=non_negative_float, default=0.3, metavar="C",
                   help="beam attenuation at green, 1/m (default 0.3)")
    p.add_argument("--spacing", type=positive_float, default=constants.DEFAULT_SPACING_M, metavar="M",
                   help="arc length between nodes in metres (default 1)")
    p.add_argument("--resolution", type=resolution, default=None, metavar="WxH",
                   help="node camera resolution (default 640x480)")
    p.add_argument("--node-design", choices=list(NODE_DESIGNS), default=DEFAULT_DESIGN, metavar="NAME",
                   help="the nodes' LED layout (default %(default)s; one of " + ", ".join(NODE_DESIGNS) + ")")
    p.add_argument("--markdown", metavar="LABEL",
                   help="also print the summary as a row of the README's accuracy table, labelled LABEL")
    p.add_argument("--target", choices=list(TARGETS), default=None, metavar="NAME",
                   help="judge the sweep against one of the accuracy issue's targets (" + ", ".join(TARGETS)
                        + "; see above) and print its row")
    p.set_defaults(func=_main)


def run_options(args: argparse.Namespace) -> dict[str, Any]:
    """The `run_closed_loop` options every trial shares."""
    return {
        **shared_run_options(args), "turbidity_per_m": args.turbidity, "spacing_m": args.spacing,
        "resolution_px": args.resolution, "node_design": args.node_design,
    }


def _main(args: argparse.Namespace) -> int:
    check_chain_size(args.length, args.spacing)
    options = run_options(args)
    target = TARGETS[args.target] if args.target else None
    if target is not None:
        target.check_options(options)
    out_dir = prepare_sweep_dir(args.out, args.force, "eval.json", "an evaluation") if args.out else None
    trials = make_trials(args.trials, first_shape_seed=args.first_shape_seed, seed=args.seed, **options)
    t0 = time.perf_counter()
    jobs = min(args.jobs, args.trials)
    with sweep_executor(args, jobs) as executor:
        records = run_trials(trials, jobs=jobs, executor=executor, progress=not args.no_progress)
    summary = summarise_trials(records)
    document = {
        "schema": SCHEMA,
        "options": sweep_options_record(options, args),
        "ran": where(args, jobs),
        "summary": summary,
        "trials": records,
        "seconds": time.perf_counter() - t0,
    }
    if target is not None:
        document["target"] = judge_target(target, summary, document["options"],
                                          default_hardware=_default_hardware(args.hardware_error))
    if args.json:
        print(json.dumps(document, indent=2))
    else:
        print(format_trials(records, summary))
        print(f"{len(records)} trials in {document['seconds']:.0f} s {document['ran']}")
        if args.markdown:
            print(MARKDOWN_HEADER)
            print(markdown_row(summary, args.markdown))
        if target is not None:
            print(TARGETS_HEADER)
            print(document["target"]["row"])
    if out_dir is not None:
        _save(Path(out_dir), document, records, summary)
        if not args.json:
            print(f"wrote {Path(out_dir) / 'eval.json'}, {Path(out_dir) / 'eval.png'} and "
                  f"{Path(out_dir) / 'report.html'}")
    return 0


def _save(out_dir: Path, document: dict[str, Any], records: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    from camchain.io.plot import plot_trials
    from camchain.io.report import write_report

    with saving(f"the evaluation to {str(out_dir)!r}"):
        write_json_atomic(out_dir / "eval.json", document)
        plot_trials(records, summary, out_dir / "eval.png")
        write_report(out_dir)


def _default_hardware(spec: str | None) -> bool:
    from render.hardware import HardwareError

    return spec is not None and HardwareError.parse(spec) == HardwareError()
