"""One root exception; each module raises a subclass. The CLI turns any of them into a
one-line message and exit code 2 (tracebacks only with ``--debug``)."""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import Any, TypeVar

E = TypeVar("E", bound=enum.Enum)


class CamchainError(Exception):
    """Root of every error camchain raises on purpose."""


class ConfigError(CamchainError):
    """A parameter or input file is invalid (bad value, wrong shape, unknown name)."""


class RenderError(CamchainError):
    """The simulator could not render (e.g. no EGL/OpenGL available)."""


class DetectionError(CamchainError):
    """LED detection failed on an image in a way the caller must hear about."""


class SolveError(CamchainError):
    """The factor-graph solve failed."""


class CalibrationError(CamchainError):
    """Calibration input is unusable (no board found, inconsistent image sizes...)."""


class FlexError(CamchainError):
    """Invalid input to the flex-sensor comparator."""


class TetherModelError(CamchainError):
    """Invalid input to, or divergence of, the tether dynamics model."""


def parse_choice(
    cls: type[E],
    value: Any,
    what: str,
    *,
    error: type[CamchainError] = ConfigError,
    normalise: Callable[[Any], Any] = str,
) -> E:
    """The member of Enum ``cls`` whose value is ``normalise(value)`` (a member is
    returned as it is); ``error`` naming ``what`` and the choices otherwise."""
    if isinstance(value, cls):
        return value
    try:
        return cls(normalise(value))
    except ValueError:
        known = ", ".join(str(m.value) for m in cls)
        raise error(f"unknown {what} {value!r}; choose one of: {known}") from None


def require_extra(module: str, *, what: str, extra: str, package: str | None = None) -> Any:
    """Import an optional dependency when it is asked for; a `ConfigError` saying how to
    install it (``pip install 'camchain[EXTRA]'``) when it is absent."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ConfigError(f"{what} needs {package or module.split('.')[0]}, which is not installed "
                          f"({exc}): pip install 'camchain[{extra}]'") from None
