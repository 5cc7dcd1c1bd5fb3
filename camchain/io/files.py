"""Atomic file writing: a temporary file in the same folder, then a rename, so a
reader never sees half a file and an interrupted write leaves the old one."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import IO, Any

from camchain.errors import ConfigError


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Write a file via a temporary file in the same directory and a rename."""
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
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
    tmp = f"{name}.tmp-{os.getpid()}"
    try:
        Path(tmp).write_text(text, encoding="utf-8")
        os.replace(tmp, name)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise ConfigError(f"cannot write {what} {name!r}: {exc.strerror or exc}") from None
