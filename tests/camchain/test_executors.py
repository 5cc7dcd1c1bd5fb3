"""camchain.executors and `camchain eval --scheduler`: a sweep on a two-worker Dask
cluster (separate processes on 127.0.0.1) gives the same numbers as in this process;
a bad address, an unreachable scheduler and a missing extra are one line and exit 2."""

import json

import pytest

from camchain import executors
from camchain.cli.main import main
from camchain.errors import ConfigError
from helpers import hide_module

SWEEP = ["eval", "--trials", "2", "--length", "4", "--resolution", "320x240", "--no-progress", "--json"]


def _records(capsys):  # type: ignore[no-untyped-def]
    document = json.loads(capsys.readouterr().out)
    return document, [{k: v for k, v in r.items() if k != "seconds"} for r in document["trials"]]


def test_a_dask_cluster_gives_the_numbers_of_a_local_run(capsys):
    from distributed import LocalCluster

    assert main([*SWEEP, "--jobs", "1"]) == 0
    _, local = _records(capsys)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert main([*SWEEP, "--scheduler", cluster.scheduler_address]) == 0
    document, remote = _records(capsys)
    assert document["ran"].startswith("on the Dask cluster at tcp://127.0.0.1:")
    assert remote == local
    assert all(r["failed"] is None and r["robot"]["error_m"] is not None for r in remote)


@pytest.mark.parametrize("address", ["127.0.0.1:8786", "http://host:8786", "tcp://"])
def test_a_bad_address_is_one_line_and_exit_2(address, capsys):
    assert main(["eval", "--trials", "1", "--no-progress", "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tcp://HOST:8786" in err


def test_an_unreachable_scheduler_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        with executors.open_executor(scheduler="tcp://127.0.0.1:9"):
            pass


def test_without_dask_the_message_says_how_to_install(monkeypatch):
    hide_module(monkeypatch, "distributed")
    with pytest.raises(ConfigError, match=r"pip install 'camchain\[dask\]'"):
        with executors.open_executor(scheduler="tcp://127.0.0.1:8786"):
            pass


def test_local_jobs_one_runs_here_and_more_use_processes():
    with executors.open_executor(jobs=1) as here:
        assert here is None
    with executors.open_executor(jobs=2) as pool:
        assert pool.submit(pow, 2, 10).result() == 1024


def test_a_cluster_without_workers_is_a_clear_error(monkeypatch):
    from distributed import LocalCluster

    monkeypatch.setattr(executors, "WORKER_WAIT_S", 1.0)
    with LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None) as cluster:
        with pytest.raises(ConfigError, match="has no worker"):
            with executors.open_executor(scheduler=cluster.scheduler_address):
                pass
