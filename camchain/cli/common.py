"""Helpers shared by the CLI commands: argument types, the output folder and saving.

Atomic writes live in camchain.io.files (re-exported here for the commands)."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from camchain.errors import ConfigError
from camchain.io.files import RUN_ENTRIES, holds_run, staged_folder, write_atomic, write_json_atomic

__all__ = [
    "bounded_int", "finite_float", "non_negative_float", "non_negative_int", "out_path", "plot_file",
    "positive_float", "positive_int", "resolution", "prepare_out_dir", "saving", "staged_output",
    "write_atomic", "write_json_atomic",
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


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text[:40]!r}") from None


def positive_int(text: str) -> int:
    value = _integer(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0 (a random seed: numpy refuses negative ones)."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def bounded_int(low: int, high: int) -> Callable[[str], int]:
    """argparse type factory: an integer in ``low..high`` (the limit is stated on refusal)."""

    def parse(text: str) -> int:
        value = _integer(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in {low}..{high}, got {text}")
        return value

    parse.__name__ = "integer"
    return parse


def resolution(text: str) -> tuple[int, int]:
    """argparse type: WIDTHxHEIGHT, e.g. 640x480."""
    try:
        w, h = (int(p) for p in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution must look like 640x480, got {text!r}") from None
    if w < 16 or h < 16 or w > 8192 or h > 8192:
        raise argparse.ArgumentTypeError(f"resolution out of range (16..8192): {text}")
    return (w, h)


def out_path(text: str) -> str:
    """argparse type: a non-empty output path (``--out ""`` would otherwise be ignored)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    if "\0" in text:
        raise argparse.ArgumentTypeError("must not contain a NUL character")
    return text


def plot_file(text: str) -> str:
    """argparse type: a PNG file to write, not an existing folder."""
    text = out_path(text)
    if os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; give a file name, e.g. {os.path.join(text, 'plot.png')}")
    if Path(text).suffix.lower() != ".png":
        raise argparse.ArgumentTypeError(f"the picture is a PNG: give a name ending in .png, got {text!r}")
    return text


def prepare_out_dir(path: str | os.PathLike[str], *, force: bool = False,
                    protect: str | os.PathLike[str] | None = None) -> Path:
    """Create ``path`` if needed and check it is writable; `ConfigError` otherwise.

    With ``force`` False, a folder that already holds a run (result.json or
    dataset.json) is refused. ``protect`` is a folder that must not be written into
    (the dataset a command reads).
    """
    out = Path(path)
    if not str(path).strip():
        raise ConfigError("the output directory must not be empty")
    if protect is not None and os.path.realpath(out) == os.path.realpath(protect):
        raise ConfigError(f"--out {str(out)!r} is the dataset folder itself: its files would be replaced; "
                          "write the result to another folder")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"output directory {str(out)!r} exists and is not a folder")
    found = holds_run(out) if out.is_dir() else None
    if found and not force:
        raise ConfigError(f"output directory {str(out)!r} already holds a run ({found}); "
                          "pass --force to replace it, or choose another folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ConfigError(f"cannot write to output directory {str(out)!r}: {exc.strerror or exc}") from None
    return out


@contextlib.contextmanager
def saving(what: str) -> Iterator[None]:
    """Turn an OSError while writing ``what`` into a one-line `ConfigError`."""
    try:
        yield
    except OSError as exc:
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        raise ConfigError(f"cannot write {what}: {exc.strerror or exc}{where}; nothing was replaced") from None


@contextlib.contextmanager
def staged_output(out: Path, replace: Sequence[str] = RUN_ENTRIES) -> Iterator[Path]:
    """`camchain.io.files.staged_folder` with write errors as a `ConfigError`: yields the
    temporary folder to write the whole output set into."""
    with saving(f"the output to {str(out)!r}"), staged_folder(out, replace) as stage:
        yield stage
