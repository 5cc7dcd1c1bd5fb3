"""Many closed-loop runs: N tether shapes × noise seeds, in parallel over local
processes or any `concurrent.futures.Executor` (a Dask cluster's:
`camchain.executors.open_executor`), each reduced to a small record (`camchain eval`).

Every trial has explicit seeds (its shape seed and its noise seed), so a record does not
depend on where or in what order it ran. A trial that fails (a `CamchainError`: e.g.
the chain cannot be solved) is recorded with its reason, and so is one that hits a bug
(any other exception, logged with its traceback, recorded as "bug: ..."); the sweep
goes on.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass, field
from typing import Any


from camchain.errors import CamchainError
from camchain.evaluate import position_nees, score_nodes
from camchain.executors import open_executor
from render.closed_loop import RunOutput, run_closed_loop

log = logging.getLogger(__name__)

#: Shape seeds from here up were never looked at while the localiser was built.
FIRST_HELD_OUT_SHAPE_SEED = 100


@dataclass(frozen=True)
class Trial:
    """One closed-loop run: ``run`` holds `run_closed_loop` keyword arguments shared by
    the sweep (scenario, turbidity, hardware error, ...)."""

    index: int
    shape_seed: int
    seed: int
    run: dict[str, Any] = field(default_factory=dict)


def make_trials(
    count: int, *, first_shape_seed: int = FIRST_HELD_OUT_SHAPE_SEED, seed: int = 1, **run: Any
) -> list[Trial]:
    """``count`` trials: shape seeds first_shape_seed, +1, ...; noise seeds seed, +1, ..."""
    return [Trial(i, first_shape_seed + i, seed + i, dict(run)) for i in range(count)]


def trial_record(trial: Trial, output: RunOutput, seconds: float) -> dict[str, Any]:
    """A trial's record: the robot's error, σ, NEES, verdict and Cramér–Rao bound, and per
    node the same (None where a node was not placed)."""
    result = output.result
    est = output.localisation.estimate
    truth = output.truth.world_from_node
    bound = result.get("bound") or {}
    scores = score_nodes(output.localisation, output.truth)
    node_error = [None if k == 0 else s.position_error_m for k, s in enumerate(scores)]
    node_sigma = [None if k == 0 else s.position_sigma_m for k, s in enumerate(scores)]
    node_nees = [
        None if k == 0 or k not in est.world_from_node
        else position_nees(est.world_from_node[k][:3, 3] - truth[k][:3, 3], est.position_cov_world[k])
        for k in range(len(truth))
    ]
    robot = result["robot"]
    return {
        "index": trial.index,
        "shape_seed": trial.shape_seed,
        "seed": trial.seed,
        "failed": None,
        "robot": {
            "error_m": robot["error_m"], "sigma_m": robot["sigma_m"], "nees": robot["nees"],
            "verdict": robot["verdict"], "status": robot["status"],
            "bound_m": bound.get("robot_with_priors_m"), "bound_pixels_only_m": bound.get("robot_pixels_only_m"),
        },
        "nodes": {"error_m": node_error, "sigma_m": node_sigma, "nees": node_nees,
                  "bound_m": bound.get("with_priors_m")},
        "nodes_localised": sum(1 for k in range(1, len(truth)) if k in est.world_from_node),
        "node_count": len(truth) - 1,
        "links_used": sum(1 for ln in result["links"] if ln["used"]),
        "link_candidates": len(result["links"]),
        "seconds": seconds,
    }


def run_trial(trial: Trial) -> dict[str, Any]:
    """Run one trial in this process; a `CamchainError` becomes a failed record."""
    t0 = time.perf_counter()
    try:
        output = run_closed_loop(shape_seed=trial.shape_seed, seed=trial.seed, progress=False, **trial.run)
    except CamchainError as exc:
        log.warning("trial %d (shape %d, seed %d) failed: %s", trial.index, trial.shape_seed, trial.seed, exc)
        return {"index": trial.index, "shape_seed": trial.shape_seed, "seed": trial.seed, "failed": str(exc),
                "seconds": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 - a bug in one trial must not lose the sweep's others
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        log.exception("trial %d (shape %d, seed %d) hit a bug", trial.index, trial.shape_seed, trial.seed)
        return {"index": trial.index, "shape_seed": trial.shape_seed, "seed": trial.seed,
                "failed": f"bug: {type(exc).__name__}: {first}", "seconds": time.perf_counter() - t0}
    return trial_record(trial, output, time.perf_counter() - t0)


def run_trials(
    trials: Sequence[Trial],
    *,
    jobs: int | None = None,
    executor: Executor | None = None,
    progress: bool = True,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Every trial's record, in trial order. On ``executor`` if given (any
    `concurrent.futures.Executor`), else ``jobs`` local processes (default: the CPUs);
    ``jobs=1`` runs in this process. ``on_record`` sees each record as it arrives."""
    records: dict[int, dict[str, Any]] = {}
    bar = _progress(len(trials), progress)
    try:
        for record in _records(trials, jobs, executor):
            records[record["index"]] = record
            if on_record is not None:
                on_record(record)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return [records[t.index] for t in trials]


def _records(trials: Sequence[Trial], jobs: int | None, executor: Executor | None) -> Iterable[dict[str, Any]]:
    if executor is not None:
        yield from _completed(executor, trials)
        return
    workers = max(1, min(jobs or os.cpu_count() or 1, len(trials)))
    with open_executor(jobs=workers) as pool:
        if pool is None:
            for t in trials:
                yield run_trial(t)
            return
        yield from _completed(pool, trials)


def _completed(executor: Executor, trials: Sequence[Trial]) -> Iterable[dict[str, Any]]:
    """Every trial submitted to ``executor``; the records as they complete."""
    futures = [executor.submit(run_trial, t) for t in trials]
    for future in as_completed(futures):
        yield future.result()


def _progress(total: int, enabled: bool):  # type: ignore[no-untyped-def]
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="eval", unit="trial")
