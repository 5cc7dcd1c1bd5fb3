"""Where a sweep's jobs run: local processes by default, or the workers of an existing
Dask cluster (``--scheduler tcp://HOST:8786``), behind one
`concurrent.futures.Executor` (`open_executor`), so a sweep's code does not change with
the place it runs in. ``camchain eval`` uses it (and ``camchain design`` is meant to).

A job must carry everything it depends on, its seeds included, so a result does not
depend on the worker that ran it (`render.evaluation.Trial`). Dask (``distributed``) is
the optional extra ``camchain[dask]``, imported only when a scheduler is given; the
workers need camchain installed (and, for rendering, EGL) like this machine.
"""

from __future__ import annotations

import contextlib
import logging
import re
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor

from camchain.errors import ConfigError, require_extra

log = logging.getLogger(__name__)

#: How long to wait for the scheduler to answer, and then for its first worker, seconds.
CONNECT_TIMEOUT_S = 10.0
WORKER_WAIT_S = 60.0
_ADDRESS = re.compile(r"^(tcp|tls|ws|wss|ucx)://[^\s/:]+(:\d{1,5})?$")

SCHEDULER_HELP = ("run the jobs on the workers of an existing Dask cluster at this scheduler address, e.g. "
                  "tcp://HOST:8786 (start one with `dask scheduler` and, on each machine, `dask worker "
                  "tcp://HOST:8786 --nthreads 1`; the workers need camchain installed); --jobs is then ignored. "
                  "Needs pip install 'camchain[dask]'")


def quiet_worker() -> None:
    """Workers log warnings only: a sweep's per-run INFO lines would bury the progress bar."""
    root = logging.getLogger()
    root.setLevel(max(root.level, logging.WARNING))


def check_scheduler_address(address: str) -> str:
    """``address`` if it looks like a Dask scheduler address (tcp://HOST:PORT, tls://...);
    a `ConfigError` saying what one looks like otherwise."""
    if not _ADDRESS.match(address.strip()):
        raise ConfigError(f"--scheduler must be a Dask scheduler address such as tcp://HOST:8786, got {address!r}")
    return address.strip()


@contextlib.contextmanager
def open_executor(
    *, jobs: int = 1, scheduler: str | None = None, initializer: Callable[[], None] | None = quiet_worker,
) -> Iterator[Executor | None]:
    """The executor a sweep's jobs run on, shut down when the block ends.

    scheduler : a Dask scheduler address: a `distributed.Client` connected to it, and
        its `concurrent.futures` executor (``Client.get_executor``); `ConfigError` when
        it cannot be reached within `CONNECT_TIMEOUT_S` or has no worker within
        `WORKER_WAIT_S`
    jobs : otherwise, that many local processes (``initializer`` runs in each); 1 yields
        None: run the jobs here, in this process
    """
    if scheduler is not None:
        with _dask_executor(check_scheduler_address(scheduler)) as executor:
            yield executor
        return
    if jobs <= 1:
        yield None
        return
    with ProcessPoolExecutor(max_workers=jobs, initializer=initializer) as pool:
        yield pool


@contextlib.contextmanager
def _dask_executor(address: str) -> Iterator[Executor]:
    distributed = require_extra("distributed", what="--scheduler (a Dask cluster)", extra="dask")
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except (OSError, TimeoutError):
            raise ConfigError(f"the Dask scheduler at {address} has no worker (start one with "
                              f"`dask worker {address} --nthreads 1`)") from None
        workers = client.scheduler_info().get("workers", {})
        threads = sum(int(w.get("nthreads", 1)) for w in workers.values())
        log.info("Dask cluster at %s: %d worker(s), %d thread(s)", address, len(workers), threads)
        executor = client.get_executor(pure=False)  # every job runs, even two alike
        try:
            yield executor
        finally:
            executor.shutdown(wait=True)
    finally:
        client.close()
