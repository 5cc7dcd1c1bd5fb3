"""Asynchronous capture: every node camera free-runs on its own clock.

A real chain has no shutter line along 30 m of tether: each node's camera takes
pictures at its own rate from its own start, and the tether moves between one node's
picture and the next's. Node i's picture of frame set k is taken at

    t_{i,k} = t_0 + k·T + φ_i + ε_{i,k},   φ_i ~ U[0, T),   ε_{i,k} ~ U[−J, J]

with T the capture period, φ_i the camera's clock phase (drawn once: the camera is
free-running) and ε_{i,k} the jitter of each capture (a bound, not a σ: J < T/2 keeps
one camera's captures in order, each inside its own period). The frame set's reference
time, where the truth it is scored against is taken, is the set's mean capture time
t_k = t_0 + (k + ½)·T (E[φ_i] = T/2, E[ε] = 0): the error measured is then the
asynchrony's, not a constant lag.

The batch localiser (`camchain.localise`) solves a frame set as one snapshot and ignores
the frames' times, so the asynchrony is an error it does not model; a streaming
localiser that puts each frame at its own time (`Frame.timestamp_s`) can remove it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from camchain.errors import ConfigError


@dataclass(frozen=True)
class CaptureSchedule:
    """When every camera captured each frame set.

    Attributes
    ----------
    period_s : T, the capture period, s
    jitter_s : J, the bound of each capture's time offset, s
    free_running : each camera on its own clock (else a shared trigger: φ_i = T/2)
    camera_ids : (C,) the node ids of the cameras, in the columns' order
    phase_s : (C,) float, each camera's clock phase φ_i in [0, T), s
    times_s : (F, C) float, t_{i,k}: camera column i's capture of frame set k, s
    reference_times_s : (F,) float, t_k = t_0 + (k + ½)·T, s
    """

    period_s: float
    jitter_s: float
    free_running: bool
    camera_ids: tuple[int, ...]
    phase_s: np.ndarray
    times_s: np.ndarray
    reference_times_s: np.ndarray

    @property
    def frame_count(self) -> int:
        return int(self.times_s.shape[0])

    def frame_times(self, index: int) -> dict[int, float]:
        """Frame set ``index``: camera node id -> its capture time, s."""
        return {cam: float(t) for cam, t in zip(self.camera_ids, self.times_s[index])}

    def to_json(self) -> dict[str, Any]:
        """result.json's ``capture`` record (the per-frame times are in ``frames``)."""
        return {
            "period_s": self.period_s, "jitter_s": self.jitter_s, "jitter": "uniform ±jitter_s",
            "clocks": "free-running" if self.free_running else "shared trigger",
            "phase_s": {str(c): float(p) for c, p in zip(self.camera_ids, self.phase_s)},
            "reference": "the frame set's mean capture time t0 + (k + 1/2)·period",
        }


def check_capture(period_s: float | None, jitter_s: float | None) -> None:
    """`ConfigError` unless the period is > 0 (or None: synchronous) and the jitter in
    [0, period/2) (a jitter needs a period)."""
    if period_s is None:
        if jitter_s:
            raise ConfigError("a capture jitter needs a capture period (--capture-period S, e.g. 0.1 for 10 Hz)")
        return
    if not (math.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"the capture period must be a positive number of seconds, got {period_s}")
    jitter = 0.0 if jitter_s is None else jitter_s
    if not (math.isfinite(jitter) and 0.0 <= jitter < 0.5 * period_s):
        raise ConfigError(f"the capture jitter must be >= 0 and below half the period ({0.5 * period_s:g} s), "
                          f"got {jitter_s}: a camera's captures would overtake one another")


def capture_schedule(
    camera_ids: Sequence[int],
    frames: int,
    *,
    period_s: float,
    jitter_s: float = 0.0,
    rng: np.random.Generator,
    start_s: float = 0.0,
    free_running: bool = True,
) -> CaptureSchedule:
    """Draw every camera's capture times (the module's t_{i,k}).

    Parameters
    ----------
    camera_ids : the node ids of the cameras
    frames : F, the number of frame sets
    period_s, jitter_s : T and J, s (`check_capture`)
    rng : draws the phases, then the jitters: same seed, same schedule
    start_s : t_0, s
    free_running : each camera on its own clock (phase φ_i); False: a shared trigger,
        every φ_i = T/2 (all cameras at the reference time up to their jitter: the
        synchronous baseline at the same times)
    """
    check_capture(period_s, jitter_s)
    if int(frames) != frames or frames < 1:
        raise ConfigError(f"frames must be a positive integer, got {frames}")
    cams = tuple(int(c) for c in camera_ids)
    phase = rng.uniform(0.0, period_s, size=len(cams)) if free_running else np.full(len(cams), 0.5 * period_s)
    jitter = rng.uniform(-jitter_s, jitter_s, size=(int(frames), len(cams))) if jitter_s > 0 else \
        np.zeros((int(frames), len(cams)))
    epochs = start_s + period_s * np.arange(int(frames), dtype=float)
    times = epochs[:, None] + phase[None, :] + jitter
    return CaptureSchedule(float(period_s), float(jitter_s), bool(free_running), cams, phase, times, epochs + 0.5 * period_s)


def interpolate_records(times_s: np.ndarray, values: np.ndarray, at_s: np.ndarray | float) -> np.ndarray:
    """Linear interpolation of recorded states between the two records around each time.

    times_s : (K,) increasing record times, s; values : (K, ...) the records;
    at_s : (M,) or scalar, times inside [times_s[0], times_s[-1]] → (M, ...) or (...)
    """
    at = np.atleast_1d(np.asarray(at_s, dtype=float))
    if np.any(at < times_s[0] - 1e-9) or np.any(at > times_s[-1] + 1e-9):
        raise ConfigError(f"capture times {at.min():.3f}..{at.max():.3f} s are outside the simulated "
                          f"{times_s[0]:.3f}..{times_s[-1]:.3f} s")
    hi = np.clip(np.searchsorted(times_s, at, side="right"), 1, len(times_s) - 1)
    w = np.clip((at - times_s[hi - 1]) / (times_s[hi] - times_s[hi - 1]), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    out = (1.0 - w) * values[hi - 1] + w * values[hi]
    return out if np.ndim(at_s) else out[0]
