"""`camchain design`: node designs side by side over a grid of LED layout, node spacing,
camera resolution and turbidity — the robot's simulated error and its Cramér–Rao bound
beside the chain's power and cost (render.design_study, camchain.design)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from camchain import constants
from camchain.cli.common import non_negative_float, positive_float, resolution, saving
from camchain.cli.sweep import add_sweep_options, comma_list, prepare_sweep_dir, shared_run_options, \
    sweep_executor, sweep_options_record, where
from camchain.design import SCHEMA, format_design, markdown_design
from camchain.io.files import write_json_atomic
from camchain.spec import NODE_DESIGNS
from render.design_study import design_grid, run_design_study
from render.evaluation import FIRST_HELD_OUT_SHAPE_SEED

_DESIGNS = "\n".join(f"  {d.name:13s} {d.description}" for d in NODE_DESIGNS.values())
_PER_NODE_W = constants.POWER_PI_W + constants.POWER_CAMERA_W + 3 * constants.POWER_LED_W
HELP = f"""\
Render and localise node designs side by side. Every cell of the grid
--designs × --spacing × --resolution × --turbidity runs --trials closed loops (render →
detect → P3P → solve → score) on the same shapes and noise seeds: trial i on shape seed
FIRST+i (--first-shape-seed, default {FIRST_HELD_OUT_SHAPE_SEED}: held-out shapes, never looked at
while the localiser was built) with noise seed SEED+i, reproducible alone with
`camchain run --scenario S --shape-seed FIRST+i --seed SEED+i --node-design D ...`.

Per cell: the robot's error (median, RMS, 95th percentile), its mean stated σ, its mean
NEES with the 95 % band an honest σ stays in (over the trials the localiser vouches
for), the median Cramér–Rao bound of the robot (from the pixels only, and with the
priors and aiding in use), RMS / RMS bound, the links used of the candidates, the share
of nodes localised and the verdicts; beside them what the thesis weighs against
accuracy:

  power  thesis eq. 5.1: (P_p + P_c + 3·P_L)·N, P_p = {constants.POWER_PI_W} W (Pi Zero),
         P_c = {constants.POWER_CAMERA_W} W (camera), P_L = {constants.POWER_LED_W} W (an LED): {_PER_NODE_W:.3f} W a node,
         N = length / spacing ({30 * _PER_NODE_W:.1f} W for 30 nodes). It does not depend on the
         LED layout, the resolution or the water.
  cost   £{constants.NODE_COST_GBP:g} a node (thesis) + £{constants.STANDOFF_COST_GBP:g} for each LED the design holds off the
         body on a standoff or mast (outside the 30 mm silhouette or forward of
         the back face): our round assumption, not a quote.

Designs (camchain.NODE_DESIGNS):
{_DESIGNS}

Trials run in parallel over --jobs local processes (each 30 m trial takes 10–20 s of a
core); a trial that fails is recorded in its cell and the sweep goes on. With --out
DIR: DIR/design.json (schema {SCHEMA}: every option and seed, each cell's figures and
trials' records) and DIR/design.png (robot error and bound against power and cost).
"""


def _design_name(text: str) -> str:
    if text not in NODE_DESIGNS:
        raise argparse.ArgumentTypeError(f"unknown node design {text!r}; choose from {', '.join(NODE_DESIGNS)}")
    return text


def register(subparsers: argparse._SubParsersAction) -> None:  # noqa: SLF001
    p = subparsers.add_parser(
        "design", help="node designs side by side: robot error and bound beside the chain's power and cost",
        description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--designs", type=comma_list(_design_name, "node designs"), default=list(NODE_DESIGNS),
                   metavar="D[,D...]", help="LED layouts to compare (default: all, " + ",".join(NODE_DESIGNS) + ")")
    p.add_argument("--spacing", type=comma_list(positive_float, "spacings in metres"),
                   default=[constants.DEFAULT_SPACING_M], metavar="M[,M...]", help="node spacings, m (default 1)")
    p.add_argument("--resolution", type=comma_list(resolution, "resolutions WxH"),
                   default=[constants.DEFAULT_RESOLUTION], metavar="WxH[,WxH...]",
                   help="node camera resolutions (default 640x480; the Pi camera v2 also 1640x1232)")
    p.add_argument("--turbidity", type=comma_list(non_negative_float, "turbidities in 1/m"), default=[0.3],
                   metavar="C[,C...]", help="beam attenuation at green, 1/m (default 0.3)")
    add_sweep_options(p, default_trials=5, trials_help="shapes (trials) per cell",
                      out_help="write DIR/design.json and DIR/design.png")
    p.add_argument("--markdown", action="store_true", help="also print the table in markdown (the README's)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    cells = design_grid(args.designs, args.spacing, args.resolution, args.turbidity, length_m=args.length)
    shared = shared_run_options(args)
    out_dir = prepare_sweep_dir(args.out, args.force, "design.json", "a design study") if args.out else None
    t0 = time.perf_counter()
    run = {k: v for k, v in shared.items() if k != "length_m"}
    jobs = min(args.jobs, len(cells) * args.trials)
    with sweep_executor(args, jobs) as executor:
        results = run_design_study(cells, trials_per_cell=args.trials, length_m=args.length,
                                   first_shape_seed=args.first_shape_seed, seed=args.seed, jobs=jobs,
                                   executor=executor, progress=not args.no_progress, **run)
    document = {
        "schema": SCHEMA,
        "options": {**sweep_options_record(shared, args), "designs": args.designs, "spacings_m": args.spacing,
                    "resolutions_px": [list(r) for r in args.resolution], "turbidities_per_m": args.turbidity},
        "cost_model": _cost_model(),
        "ran": where(args, jobs),
        "cells": results,
        "seconds": time.perf_counter() - t0,
    }
    if args.json:
        print(json.dumps(document, indent=2))
    else:
        print(format_design(results))
        print(f"{len(cells)} cells × {args.trials} trials in {document['seconds']:.0f} s {document['ran']}")
        if args.markdown:
            print(markdown_design(results))
    if out_dir is not None:
        _save(out_dir, document)
        if not args.json:
            print(f"wrote {out_dir / 'design.json'} and {out_dir / 'design.png'}")
    return 0


def _cost_model() -> dict[str, Any]:
    return {"power": "thesis eq. 5.1: (P_p + P_c + 3 P_L) N, N = length / spacing",
            "pi_zero_w": constants.POWER_PI_W, "camera_w": constants.POWER_CAMERA_W, "led_w": constants.POWER_LED_W,
            "node_gbp": constants.NODE_COST_GBP, "standoff_gbp": constants.STANDOFF_COST_GBP,
            "cost": "node_gbp N + standoff_gbp (LEDs off the body) N; the standoff price is an assumption"}


def _save(out_dir: Path, document: dict[str, Any]) -> None:
    from camchain.io.plot import plot_design

    with saving(f"the design study to {str(out_dir)!r}"):
        write_json_atomic(out_dir / "design.json", document)
        plot_design(document["cells"], out_dir / "design.png")
