"""The options a sweep command shares (``camchain eval``; ``camchain design`` when it
comes): where its jobs run. The executor itself is `camchain.executors.open_executor`."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from concurrent.futures import Executor

from camchain.errors import ConfigError
from camchain.executors import SCHEDULER_HELP, check_scheduler_address, open_executor


def scheduler_address(text: str) -> str:
    """argparse type: a Dask scheduler address (tcp://HOST:PORT)."""
    try:
        return check_scheduler_address(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("--scheduler must be", "must be")) from None


def add_scheduler_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scheduler", metavar="tcp://HOST:8786", type=scheduler_address, default=None,
                        help=SCHEDULER_HELP)


@contextlib.contextmanager
def sweep_executor(args: argparse.Namespace, jobs: int) -> Iterator[Executor | None]:
    """The sweep's executor: the Dask cluster at ``args.scheduler`` if given, else
    ``jobs`` local processes (None: one, in this process)."""
    with open_executor(jobs=jobs, scheduler=args.scheduler) as executor:
        yield executor


def where(args: argparse.Namespace, jobs: int) -> str:
    """Where the jobs ran, for the summary line."""
    return f"on the Dask cluster at {args.scheduler}" if args.scheduler else f"on {jobs} process(es)"
