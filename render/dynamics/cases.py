"""Named runs of the tether model for ``camchain tether simulate``: the thesis's two 2D
simulations (ch. 3.2, figures 3.4–3.10) and the dynamic scenario.

- ``fall``: a chain pinned at one end, released horizontal in air, falls and swings
  to hang straight down (thesis 3.2.1; 1.45 m of 5 cm links by default).
- ``pull``: the same chain on a frictionless table, its free end pulled by a constant
  south-west force, ends straight along the diagonal (thesis 3.2.2).
- ``dynamic``: the robot drives through the vessel underwater (render.dynamics.scenario).

Both thesis cases use the C·v damping of eq. 3.1 (0.5 N s/m per m) and no bending, as
the thesis's chain.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from camchain.errors import TetherModelError, parse_choice
from render.dynamics.scenario import run_dynamic
from render.dynamics.integrate import EndForce, SimulationResult, build_model, simulate, straight_positions
from render.dynamics.params import Medium, ModelConfig, TetherParams

THESIS_LENGTH_M = 1.45
THESIS_LINK_M = 0.05
THESIS_DAMPING_N_S_M2 = 0.5
TRACE_RECORDS = 301


class Case(str, enum.Enum):
    FALL = "fall"
    PULL = "pull"
    DYNAMIC = "dynamic"

    @classmethod
    def parse(cls, name: str) -> Case:
        return parse_choice(cls, name, "case", error=TetherModelError, normalise=lambda v: v)


@dataclass
class CaseRun:
    """A named run: the recorded states and which plane to draw them in.

    result : states recorded finely (about 300 over the run) for the time traces
    snapshot_indices : the records drawn as snapshots of the chain, denser early
        (t_k ∝ (k/(K−1))², the motion is fastest at the start)
    plane : indices of the two world axes to plot, e.g. (0, 2) for x–z
    """

    case: Case
    result: SimulationResult
    snapshot_indices: np.ndarray
    plane: tuple[int, int]
    description: str


def _snapshot_indices(times_s: np.ndarray, count: int) -> np.ndarray:
    wanted = times_s[0] + (times_s[-1] - times_s[0]) * np.linspace(0.0, 1.0, count) ** 2
    return np.unique(np.abs(times_s[None, :] - wanted[:, None]).argmin(axis=1))


def run_case(
    case: Case | str,
    *,
    length_m: float | None = None,
    segments: int | None = None,
    duration_s: float | None = None,
    force_n: float = 1.0,
    dt_s: float | None = None,
    snapshots: int = 8,
    rng: np.random.Generator | None = None,
) -> CaseRun:
    """Run a named case (states recorded finely, ``snapshots`` of them marked to draw).

    Parameters
    ----------
    case : "fall", "pull" or "dynamic"
    length_m : tether length (thesis cases 1.45 m, dynamic 30 m)
    segments : default: 5 cm links (thesis cases), 0.1 m (dynamic)
    duration_s : simulated time (fall 12 s, pull 20 s, dynamic: the whole drive)
    force_n : the pull case's south-west force, N
    dt_s : integration step (default 2 ms for the thesis cases, 5 ms dynamic)
    """
    case = Case.parse(case) if isinstance(case, str) else case
    if int(snapshots) != snapshots or snapshots < 2:
        raise TetherModelError(f"need at least 2 snapshots, got {snapshots}")
    if case is Case.DYNAMIC:
        run = run_dynamic(length_m or 30.0, TRACE_RECORDS, rng=rng, segments=segments, dt_s=dt_s)
        res = run.simulation
        return CaseRun(
            case, res, _snapshot_indices(res.times_s, snapshots), (0, 1), "robot driving through the vessel, top view (underwater)"
        )
    length = THESIS_LENGTH_M if length_m is None else float(length_m)
    if not (math.isfinite(length) and length > 0):
        raise TetherModelError(f"tether length must be positive, got {length_m}")
    n = segments if segments is not None else max(2, int(round(length / THESIS_LINK_M)))
    chain = TetherParams(bending_stiffness_n_m2=0.0)
    if case is Case.FALL:
        medium = Medium.air(linear_damping_n_s_m2=THESIS_DAMPING_N_S_M2)
        start = straight_positions([0, 0, 0], [length, 0, 0], n)
        end = EndForce()
        duration = 12.0 if duration_s is None else duration_s
        plane, text = (0, 2), "chain pinned at one end falls in air (thesis 3.2.1), side view"
    else:
        if not (math.isfinite(force_n) and force_n > 0):
            raise TetherModelError(f"pull force must be positive, got {force_n}")
        medium = Medium.air(gravity_m_s2=(0.0, 0.0, 0.0), linear_damping_n_s_m2=THESIS_DAMPING_N_S_M2)
        start = straight_positions([0, 0, 0], [0, length, 0], n)
        end = EndForce(force_n * np.array([-1.0, -1.0, 0.0]) / math.sqrt(2.0))
        duration = 20.0 if duration_s is None else duration_s
        plane, text = (0, 1), f"end pulled south-west by {force_n:g} N on a table (thesis 3.2.2), top view"
    model = build_model(length, n, ModelConfig(tether=chain, medium=medium))
    result = simulate(
        model, start, end, duration, record_interval_s=duration / (TRACE_RECORDS - 1), dt_s=2e-3 if dt_s is None else dt_s
    )
    return CaseRun(case, result, _snapshot_indices(result.times_s, snapshots), plane, text)
