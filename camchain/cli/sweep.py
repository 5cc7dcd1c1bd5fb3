"""What the sweep commands share (`camchain eval`, `camchain design`): the options every
trial of a sweep takes, the checks made before any worker starts, the output folder and
the executor the trials run on: local processes, or an existing Dask cluster with
``--scheduler`` (`camchain.executors.open_executor`, one place for both commands).
"""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from pathlib import Path
from typing import Any, TypeVar

from camchain import constants
from camchain.aiding import parse_aiding
from camchain.cli.common import bounded_int, non_negative_float, non_negative_int, out_path, positive_float, \
    positive_int, prepare_out_dir
from camchain.errors import ConfigError
from camchain.executors import SCHEDULER_HELP, check_scheduler_address, open_executor
from render.closed_loop import SCENARIOS, WATER_TYPES
from render.evaluation import FIRST_HELD_OUT_SHAPE_SEED

MAX_TRIALS = 10_000
T = TypeVar("T")


def add_sweep_options(p: argparse.ArgumentParser, *, default_trials: int, trials_help: str, out_help: str) -> None:
    """The options of a sweep's trials besides what the command varies: how many, which
    shapes and seeds, the water, the tether, the hardware, the priors and aiding, where
    they run and what is written."""
    p.add_argument("--trials", type=bounded_int(1, MAX_TRIALS), default=default_trials, metavar="N",
                   help=f"{trials_help} (default {default_trials})")
    p.add_argument("--scenario", choices=[s for s in SCENARIOS if s != "dynamic"], default="random",
                   help="tether shape (default random: a new shape per trial)")
    p.add_argument("--first-shape-seed", type=non_negative_int, default=FIRST_HELD_OUT_SHAPE_SEED, metavar="N",
                   help=f"shape seed of trial 0 (default {FIRST_HELD_OUT_SHAPE_SEED})")
    p.add_argument("--seed", type=non_negative_int, default=1, help="noise seed of trial 0 (default 1)")
    p.add_argument("--water", choices=WATER_TYPES, default="3C", help="water type (default 3C)")
    p.add_argument("--length", type=positive_float, default=constants.DEFAULT_TETHER_LENGTH_M, metavar="M",
                   help="tether length in metres (default 30)")
    p.add_argument("--hardware-error", default=None, metavar="SPEC",
                   help="as `camchain run --hardware-error` ('default' = 0.5,0.2,0.5,5,1,0.3,1; default: perfect nodes)")
    p.add_argument("--bend-sigma-deg", type=non_negative_float, default=None, metavar="DEG",
                   help="σ of the smooth-bend prior per span, degrees (default: from the tether's physics, "
                        "0.33° at 1 m spacing; 0 = off)")
    p.add_argument("--sheath-spans", action="store_true",
                   help="as `camchain run --sheath-spans`: measure every span's bend from the sheath too")
    p.add_argument("--aiding", default=None, metavar="SENSOR[,SENSOR...]",
                   help="as `camchain run --aiding` (accel, depth, heading, chord, all; default: cameras only)")
    p.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1, metavar="J",
                   help=f"parallel local processes (default: the CPUs, {os.cpu_count() or 1})")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786", type=scheduler_address, default=None,
                   help=SCHEDULER_HELP)
    p.add_argument("--out", metavar="DIR", type=out_path, help=out_help)
    p.add_argument("--force", action="store_true", help="--out may replace an earlier sweep of this kind in DIR")
    p.add_argument("--json", action="store_true", help="print the JSON document to stdout instead of the table")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def shared_run_options(args: argparse.Namespace) -> dict[str, Any]:
    """The `run_closed_loop` options `add_sweep_options` defines, checked: a bad
    hardware-error or aiding spec fails now, not in N workers."""
    if args.hardware_error is not None:
        from render.hardware import HardwareError

        HardwareError.parse(args.hardware_error)
    return {
        "scenario": args.scenario, "water_type": args.water, "length_m": args.length,
        "hardware_error": args.hardware_error, "bend_sigma_deg": args.bend_sigma_deg,
        "sheath_spans": args.sheath_spans, "aiding": [k.value for k in parse_aiding(args.aiding)],
    }


def sweep_options_record(options: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """``options`` as plain JSON (tuples as lists) with the sweep's seeds and size."""
    plain = {k: (list(v) if isinstance(v, tuple) else v) for k, v in options.items()}
    return {**plain, "trials": args.trials, "first_shape_seed": args.first_shape_seed, "seed": args.seed}


def scheduler_address(text: str) -> str:
    """argparse type: a Dask scheduler address (tcp://HOST:PORT)."""
    try:
        return check_scheduler_address(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("--scheduler must be", "must be")) from None


@contextlib.contextmanager
def sweep_executor(args: argparse.Namespace, jobs: int) -> Iterator[Executor | None]:
    """The sweep's executor (`camchain.executors.open_executor`): the Dask cluster at
    ``args.scheduler`` if given, else ``jobs`` local processes (None: one, in this
    process)."""
    with open_executor(jobs=jobs, scheduler=args.scheduler) as executor:
        yield executor


def where(args: argparse.Namespace, jobs: int) -> str:
    """Where the jobs ran, for the summary line."""
    return f"on the Dask cluster at {args.scheduler}" if args.scheduler else f"on {jobs} process(es)"


def prepare_sweep_dir(path: str, force: bool, filename: str, what: str) -> Path:
    """The output folder, created; one that holds an earlier ``filename`` is refused
    without ``force``."""
    out = prepare_out_dir(path, force=True)
    if (out / filename).exists() and not force:
        raise ConfigError(f"output directory {str(out)!r} already holds {what} ({filename}); "
                          "pass --force to replace it, or choose another folder")
    return out


def comma_list(parse_one: Callable[[str], T], what: str) -> Callable[[str], list[T]]:
    """argparse type factory: a comma-separated list of ``what``, each item parsed by
    ``parse_one``; an empty list, an empty item or a repeated value is refused."""

    def parse(text: str) -> list[T]:
        items = [s.strip() for s in text.split(",")]
        if not text.strip() or any(not s for s in items):
            raise argparse.ArgumentTypeError(f"give a comma-separated list of {what}, got {text[:60]!r}")
        values = [parse_one(s) for s in items]
        if len(set(map(repr, values))) != len(values):
            raise argparse.ArgumentTypeError(f"a value is repeated in {text[:60]!r}")
        return values

    parse.__name__ = f"list of {what}"
    return parse
