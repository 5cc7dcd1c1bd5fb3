"""`camchain tether simulate`: run the lumped-mass tether model alone and draw it.

    camchain tether simulate --case fall --plot fall.png
    camchain tether simulate --case pull --force 1 --plot pull.png
    camchain tether simulate --case dynamic --length 30 --plot dynamic.png
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Callable

import numpy as np

from camchain.cli.common import (
    bounded_int,
    non_negative_int,
    out_path,
    plot_file,
    positive_float,
    positive_int,
    write_atomic,
    write_json_atomic,
)
from camchain.errors import ConfigError

log = logging.getLogger(__name__)

MAX_SEGMENTS = 10_000
MAX_LENGTH_M = 2000.0


def _json_file(text: str) -> str:
    import os

    text = out_path(text)
    if os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; give a file name, e.g. {os.path.join(text, 'tether.json')}")
    return text


def register(subparsers) -> None:  # type: ignore[no-untyped-def]
    parser = subparsers.add_parser("tether", help="the tether dynamics model on its own")
    sub = parser.add_subparsers(dest="tether_command", metavar="ACTION")
    sim = sub.add_parser(
        "simulate",
        help="simulate a named case and plot snapshots of the chain",
        description=(
            "Run the lumped-mass tether model: 'fall' and 'pull' are the thesis's 2D cases "
            "(ch. 3.2), 'dynamic' the robot driving through the vessel underwater."
        ),
    )
    sim.add_argument("--case", default="fall", choices=("fall", "pull", "dynamic"), help="which run (default fall)")
    sim.add_argument("--length", type=positive_float, default=None, help="tether length in m (1.45 / 30 by case)")
    sim.add_argument("--segments", type=bounded_int(1, MAX_SEGMENTS), default=None,
                     help=f"model segments, at most {MAX_SEGMENTS} (5 cm links / 0.1 m)")
    sim.add_argument("--duration", type=positive_float, default=None, help="simulated time in s (by case)")
    sim.add_argument("--force", type=positive_float, default=1.0, help="pull case: south-west force in N (1)")
    sim.add_argument("--dt", type=positive_float, default=None, help="integration step in s")
    sim.add_argument("--snapshots", type=positive_int, default=8, help="snapshots of the chain drawn (8)")
    sim.add_argument("--seed", type=non_negative_int, default=None,
                     help="dynamic case: jitter the robot's waypoints (an integer >= 0)")
    sim.add_argument("--plot", metavar="FILE.png", type=plot_file, default=None, help="write the snapshots figure")
    sim.add_argument("--json", metavar="FILE.json", type=_json_file, default=None,
                     help="write the recorded node positions")
    sim.set_defaults(func=_simulate)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def _simulate(args: argparse.Namespace) -> int:
    from render.dynamics.cases import run_case

    if args.length is not None and args.length > MAX_LENGTH_M:
        raise ConfigError(f"--length {args.length:g} m is over the limit of {MAX_LENGTH_M:g} m")
    rng = np.random.default_rng(args.seed) if args.seed is not None else None
    run = run_case(
        args.case,
        length_m=args.length,
        segments=args.segments,
        duration_s=args.duration,
        force_n=args.force,
        dt_s=args.dt,
        snapshots=max(2, args.snapshots),
        rng=rng,
    )
    res = run.result
    end = res.positions_m[-1, -1]
    print(f"case {run.case.value}: {run.description}")
    print(
        f"  {res.model.length_m:g} m, {res.model.segments} segments, {res.times_s[-1] - res.times_s[0]:.2f} s simulated "
        f"in {res.steps} steps of {res.dt_s * 1e3:.2f} ms, {res.wall_time_s:.2f} s wall ({res.realtime_factor:.1f}x real time)"
    )
    print(f"  end at ({end[0]:.4f}, {end[1]:.4f}, {end[2]:.4f}) m, {np.linalg.norm(end - res.positions_m[-1, 0]):.4f} m from the base")
    print(f"  segment tension at the end: {res.tensions_n[-1, -1]:.3f} N (max over the run {res.tensions_n.max():.3f} N)")
    if args.plot:
        from render.dynamics.plot import plot_case_png

        _write(args.plot, lambda: write_atomic(args.plot, plot_case_png(run)))
    if args.json:
        _write(args.json, lambda: write_json_atomic(
            args.json,
            {
                "case": run.case.value,
                "times_s": res.times_s.tolist(),
                "snapshot_indices": run.snapshot_indices.tolist(),
                "positions_m": np.round(res.positions_m, 6).tolist(),
                "tensions_n": np.round(res.tensions_n, 6).tolist(),
                "dt_s": res.dt_s,
                "realtime_factor": res.realtime_factor if math.isfinite(res.realtime_factor) else None,
            },
        ))
    return 0


def _write(path: str, write: Callable[[], None]) -> None:
    try:
        write()
    except OSError as exc:
        raise ConfigError(f"cannot write {path!r}: {exc.strerror or exc}") from None
    print(f"  wrote {path}")
