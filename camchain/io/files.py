"""Files: atomic writes (a temporary file in the same folder, then a rename, so a reader
never sees half a file and an interrupted write leaves the old one), an output folder
written as a whole (staged in a temporary folder, moved into place at the end), and
bounded reads of input files (regular files only, with a size cap).

Written files get the mode an ordinary ``open()`` would give them (0666 less the
umask), not `tempfile.mkstemp`'s private 0600.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import stat
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from camchain.errors import ConfigError

# Input files a dataset names (dataset.json, camera YAML, node spec) are small text files.
MAX_TEXT_FILE_BYTES = 1 << 20
# What a run's output folder holds; with --force these are replaced, nothing else is touched.
RUN_ENTRIES = ("result.json", "dataset.json", "camera.yaml", "estimate.tum", "truth.tum", "chain.png",
               "images", "node_specs", "report.html")
RUN_MARKERS = ("result.json", "dataset.json")


def _create_new(path: Path) -> int:
    """Open a new file for writing with mode 0666 less the umask (O_EXCL: never an existing one)."""
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)


def _temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Write a file via a temporary file in the same directory and a rename."""
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    tmp = _temporary_name(path)
    fd = _create_new(tmp)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def staged_file(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary name beside ``path`` for a writer that wants a file name (a
    recording SDK); the file is renamed to ``path`` when the block ends, and removed on
    an error, so ``path`` is never half written."""
    path = Path(path)
    tmp = _temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> None:
    """JSON (indented, no NaN) written atomically."""
    write_atomic(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def write_text_atomic(target: str | os.PathLike[str] | IO[str], text: str, what: str = "file") -> None:
    """Write ``text`` to a file object, or atomically to a path; `ConfigError` (naming
    ``what``) if the path cannot be written."""
    if hasattr(target, "write"):
        target.write(text)  # type: ignore[union-attr]
        return
    name = os.fspath(target)  # type: ignore[arg-type]
    try:
        write_atomic(name, text.encode("utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot write {what} {name!r}: {exc.strerror or exc}") from None


# --- bounded reads ------------------------------------------------------------------------
def read_bounded(path: str | os.PathLike[str], what: str, max_bytes: int = MAX_TEXT_FILE_BYTES) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; `ConfigError` naming the file
    (and ``what`` it should be) for anything else: missing, a folder, a FIFO or device (which
    could block or never end), or too big."""
    name = os.fspath(path)
    try:
        info = os.stat(name)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f"{what} {name!r} is not a regular file")
        if info.st_size > max_bytes:
            raise ConfigError(f"{what} {name!r} is {info.st_size} bytes; the limit is {max_bytes}")
        # O_NONBLOCK: should the file have been swapped for a FIFO since the stat, do not hang.
        fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ConfigError(f"{what} {name!r} is not a regular file")
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {name!r}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise ConfigError(f"{what} {name!r} is larger than the limit of {max_bytes} bytes")
    return data


def read_text_bounded(path: str | os.PathLike[str], what: str, max_bytes: int = MAX_TEXT_FILE_BYTES) -> str:
    """`read_bounded` decoded as UTF-8; `ConfigError` for a binary file."""
    data = read_bounded(path, what, max_bytes)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {os.fspath(path)!r} is not a UTF-8 text file (byte {exc.start})") from None


# --- an output folder written as a whole -------------------------------------------------
def holds_run(folder: Path) -> str | None:
    """The name of the run file (result.json or dataset.json) in ``folder``, if any."""
    for name in RUN_MARKERS:
        if (folder / name).exists() or (folder / name).is_symlink():
            return name
    return None


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold Ctrl-C back while a few renames run, so they are not left half done."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[Any] = []
    previous = signal.signal(signal.SIGINT, lambda *a: caught.append(a))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            raise KeyboardInterrupt


def _make_private_sibling(out: Path, tag: str) -> Path:
    """A new empty folder next to ``out`` (or inside it when its parent is not writable)."""
    for parent in (out.parent, out):
        for _ in range(10):
            candidate = parent / f".{out.name or 'out'}.{tag}-{secrets.token_hex(4)}"
            try:
                os.mkdir(candidate, 0o777)
                return candidate
            except FileExistsError:
                continue
            except OSError:
                break
    raise ConfigError(f"cannot create a temporary folder beside or in {str(out)!r}")


def _commit(stage: Path, out: Path, replace: Sequence[str]) -> None:
    """Move the staged files into ``out``: one rename when ``out`` is new or empty, else
    the old run entries (``replace``) moved aside and the new ones moved in."""
    with _sigint_deferred():
        if not out.exists() or (out.is_dir() and not any(out.iterdir())):
            with contextlib.suppress(OSError):
                if out.exists():
                    out.rmdir()
                os.rename(stage, out)
                return
            out.mkdir(parents=True, exist_ok=True)
        old = _make_private_sibling(out, "old")
        names = set(replace) | {entry.name for entry in stage.iterdir()}
        for name in sorted(names):
            if (out / name).exists() or (out / name).is_symlink():
                os.rename(out / name, old / name)
        for entry in sorted(stage.iterdir()):
            os.rename(entry, out / entry.name)
        stage.rmdir()
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_folder(out: str | os.PathLike[str], replace: Sequence[str] = RUN_ENTRIES) -> Iterator[Path]:
    """Write a set of files into a temporary folder beside ``out`` and move it into
    place when the block ends; on an error (or Ctrl-C) the temporary folder is removed
    and ``out`` keeps what it had. Existing entries named in ``replace`` (and any the new
    set has) are replaced as a whole: no stale image of an earlier, longer run is left.

    Yields the temporary folder to write into.
    """
    out = Path(out)
    stage = _make_private_sibling(out, "tmp")
    try:
        yield stage
        _commit(stage, out, replace)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
