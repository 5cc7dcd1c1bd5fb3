"""Placeholder registration; the owning work replaces this module."""


def register(subparsers) -> None:  # type: ignore[no-untyped-def]
    pass
