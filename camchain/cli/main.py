"""`camchain` entry point: one sub-command per tool.

Every `CamchainError` (and every argparse error) becomes a one-line message and exit
code 2, and so does an OSError no command caught (a full disk, a read-only folder);
``--debug`` keeps the traceback. A closed stdout (``camchain ... --json | head``) ends
the command quietly.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from camchain import __version__
from camchain.errors import CamchainError

# Each command module exposes register(subparsers) -> None and sets `func` on its parser.
COMMAND_MODULES = ("run_cmd", "eval_cmd", "design_cmd", "localise_cmd", "flex_cmd", "calib_cmd", "tether_cmd",
                   "report_cmd", "dataset_cmd")


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    import importlib

    parser = _Parser(
        prog="camchain",
        description=(
            "Localise a tethered underwater robot from a chain of camera + LED nodes "
            "along its tether (simulate, localise, calibrate, compare)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"camchain {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and results")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"camchain.cli.{name}").register(subparsers)
    _add_global_flags(subparsers)
    return parser


def _add_global_flags(subparsers: argparse._SubParsersAction) -> None:  # noqa: SLF001
    """--debug and --quiet after any (sub-)command too (`camchain run --debug`); SUPPRESS
    keeps a flag given before the command from being reset by the sub-parser."""
    for sub in subparsers.choices.values():
        sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                         help="show tracebacks and debug logs")
        sub.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                         help="only warnings and results")
        for action in sub._actions:  # noqa: SLF001 - nested commands (flex forward, calib node)
            if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
                _add_global_flags(action)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a bad argument (2)
        return int(exc.code or 0)
    logging.basicConfig(
        level=logging.DEBUG if args.debug else (logging.WARNING if args.quiet else logging.INFO),
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # here, not at exit, so a full or closed stdout is reported below
        return code
    except BrokenPipeError:
        _silence_stdout()
        return 1
    except CamchainError as exc:
        if args.debug:
            raise
        print(f"camchain: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if args.debug:
            raise
        where = f": {exc.filename}" if getattr(exc, "filename", None) else " (standard output?)"
        _silence_stdout()
        print(f"camchain: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("camchain: interrupted", file=sys.stderr)
        return 130


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so Python's flush at exit does not fail again
    (the recipe of the `signal` module's documentation for SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # a replaced stdout without a descriptor (tests)
        pass


if __name__ == "__main__":
    sys.exit(main())
