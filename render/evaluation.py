"""Many closed-loop runs: N tether shapes × noise seeds, in parallel over local
processes, each reduced to a small record (`camchain eval`).

Every trial has explicit seeds (its shape seed and its noise seed), so a record does not
depend on where or in what order it ran. A trial that fails (a `CamchainError`: e.g.
the chain cannot be solved) is recorded with its reason; the sweep goes on.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from camchain.errors import CamchainError
from camchain.evaluate import position_nees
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
    node_error, node_sigma, node_nees = [], [], []
    for k in range(len(truth)):
        pose = est.world_from_node.get(k)
        if pose is None or k == 0:
            node_error.append(None)
            node_sigma.append(None)
            node_nees.append(None)
            continue
        e = pose[:3, 3] - truth[k][:3, 3]
        cov = est.position_cov_world[k]
        node_error.append(float(np.linalg.norm(e)))
        node_sigma.append(float(np.sqrt(np.trace(cov))))
        node_nees.append(position_nees(e, cov))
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
        futures = [executor.submit(run_trial, t) for t in trials]
        for future in as_completed(futures):
            yield future.result()
        return
    workers = max(1, min(jobs or os.cpu_count() or 1, len(trials)))
    if workers == 1:
        for t in trials:
            yield run_trial(t)
        return
    with ProcessPoolExecutor(max_workers=workers, initializer=_quiet_worker) as pool:
        futures = [pool.submit(run_trial, t) for t in trials]
        for future in as_completed(futures):
            yield future.result()


def _quiet_worker() -> None:
    """Workers log warnings only: a sweep's per-run INFO lines would bury the progress bar."""
    root = logging.getLogger()
    root.setLevel(max(root.level, logging.WARNING))


def _progress(total: int, enabled: bool):  # type: ignore[no-untyped-def]
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="eval", unit="trial")


def trial_json(trial: Trial) -> dict[str, Any]:
    return asdict(trial)
