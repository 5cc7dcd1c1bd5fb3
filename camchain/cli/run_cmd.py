"""`camchain run`: render a simulated chain, localise it, report."""


def register(subparsers) -> None:  # type: ignore[no-untyped-def]
    pass
