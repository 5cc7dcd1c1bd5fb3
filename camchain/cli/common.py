"""Helpers shared by the CLI commands: argument types and the output folder.

Atomic writes live in camchain.io.files (re-exported here for the commands)."""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path

from camchain.errors import ConfigError
from camchain.io.files import write_atomic, write_json_atomic

__all__ = [
    "finite_float", "non_negative_float", "positive_float", "positive_int", "resolution",
    "prepare_out_dir", "write_atomic", "write_json_atomic",
]


def finite_float(text: str) -> float:
    """argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return value


def non_negative_float(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def resolution(text: str) -> tuple[int, int]:
    """argparse type: WIDTHxHEIGHT, e.g. 640x480."""
    try:
        w, h = (int(p) for p in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution must look like 640x480, got {text!r}") from None
    if w < 16 or h < 16 or w > 8192 or h > 8192:
        raise argparse.ArgumentTypeError(f"resolution out of range (16..8192): {text}")
    return (w, h)


def prepare_out_dir(path: str | os.PathLike[str]) -> Path:
    """Create ``path`` if needed and check it is writable; `ConfigError` otherwise."""
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ConfigError(f"cannot write to output directory {str(out)!r}: {exc.strerror or exc}") from None
    return out
