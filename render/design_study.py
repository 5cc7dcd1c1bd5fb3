"""The node-design study (`camchain design`, issue 10 item 8): every cell of a grid of
LED layout × node spacing × camera resolution × turbidity rendered and localised on the
same shapes and noise seeds, each cell's figures beside its power and cost
(`camchain.design`).

Every cell runs trial i on shape seed FIRST+i with noise seed SEED+i, so the designs are
compared on the same tethers (a paired comparison), and any trial is reproducible alone
with `camchain run`. The trials of all cells go to one `run_trials` call: one pool,
one progress bar, and a failed trial is recorded in its cell while the sweep goes on.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

from camchain.design import node_cost_gbp, standoff_count, summarise_cell
from camchain.errors import ConfigError
from camchain.flex.budget import camera_budget
from camchain.io.dataset import check_chain_size
from camchain.spec import ChainSpec, node_design
from render.evaluation import FIRST_HELD_OUT_SHAPE_SEED, Trial, run_trials

#: The options a cell sets; the sweep's other `run_closed_loop` options may not.
CELL_OPTIONS = ("node_design", "spacing_m", "resolution_px", "turbidity_per_m")
MAX_CELLS = 256
MAX_RESOLUTION_PX = 16384


@dataclass(frozen=True)
class DesignCell:
    """One cell of the grid: the LED layout (`camchain.NODE_DESIGNS`), the node spacing
    (m), the node cameras' resolution (width, height px) and the turbidity (c at green,
    1/m)."""

    design: str
    spacing_m: float
    resolution_px: tuple[int, int]
    turbidity_per_m: float

    @property
    def label(self) -> str:
        w, h = self.resolution_px
        return f"{self.design}, {self.spacing_m:g} m, {w}x{h}, c = {self.turbidity_per_m:g}"

    def run_options(self) -> dict[str, Any]:
        """The `run_closed_loop` keyword arguments this cell sets."""
        return {"node_design": self.design, "spacing_m": self.spacing_m,
                "resolution_px": self.resolution_px, "turbidity_per_m": self.turbidity_per_m}

    def to_json(self) -> dict[str, Any]:
        return {"design": self.design, "spacing_m": self.spacing_m,
                "resolution_px": list(self.resolution_px), "turbidity_per_m": self.turbidity_per_m}


def design_grid(
    designs: Sequence[str],
    spacings_m: Sequence[float],
    resolutions_px: Sequence[tuple[int, int]],
    turbidities_per_m: Sequence[float],
    *,
    length_m: float,
) -> list[DesignCell]:
    """Every combination, design first; `ConfigError` for an empty list, an unknown
    design, a spacing the chain refuses, a bad resolution or turbidity, or more than
    `MAX_CELLS` cells."""
    for name, values in (("designs", designs), ("spacings", spacings_m), ("resolutions", resolutions_px),
                         ("turbidities", turbidities_per_m)):
        if len(values) == 0:
            raise ConfigError(f"the design grid needs at least one of its {name}")
    count = len(designs) * len(spacings_m) * len(resolutions_px) * len(turbidities_per_m)
    if count > MAX_CELLS:
        raise ConfigError(f"the design grid has {count} cells; the limit is {MAX_CELLS}")
    for name in designs:
        node_design(name)
    for spacing in spacings_m:
        check_chain_size(length_m, spacing)
        ChainSpec(length_m=length_m, spacing_m=spacing)  # refuses a spacing the nodes do not fit
    for w, h in resolutions_px:
        if not (16 <= w <= MAX_RESOLUTION_PX and 16 <= h <= MAX_RESOLUTION_PX):
            raise ConfigError(f"resolution {w}x{h} is out of range (16..{MAX_RESOLUTION_PX} px a side)")
    for c in turbidities_per_m:
        if not (math.isfinite(c) and c >= 0):
            raise ConfigError(f"turbidity must be finite and >= 0, got {c}")
    return [DesignCell(d, float(s), (int(r[0]), int(r[1])), float(c))
            for d, s, r, c in itertools.product(designs, spacings_m, resolutions_px, turbidities_per_m)]


def cell_budget(cell: DesignCell, length_m: float) -> dict[str, Any]:
    """The chain's power (thesis eq. 5.1, `camera_budget`) and cost for ``cell``."""
    budget = camera_budget(tether_length_m=length_m, spacing_m=cell.spacing_m)
    design = node_design(cell.design)
    per_node = node_cost_gbp(design)
    return {"nodes": budget.nodes, "power_w": budget.power_w, "standoffs_per_node": standoff_count(design),
            "cost_per_node_gbp": per_node, "cost_gbp": budget.nodes * per_node}


def design_trials(
    cells: Sequence[DesignCell], trials_per_cell: int, *, first_shape_seed: int = FIRST_HELD_OUT_SHAPE_SEED,
    seed: int = 1, **run: Any,
) -> list[Trial]:
    """The trials of every cell, cell by cell: trial i of each cell on shape seed
    first_shape_seed + i and noise seed seed + i; ``run`` holds the other
    `run_closed_loop` options every trial shares."""
    clash = sorted(set(run) & set(CELL_OPTIONS))
    if clash:
        raise ConfigError(f"the grid sets {', '.join(clash)} per cell; do not pass it for the whole study")
    return [Trial(k * trials_per_cell + i, first_shape_seed + i, seed + i, {**run, **cell.run_options()})
            for k, cell in enumerate(cells) for i in range(trials_per_cell)]


def run_design_study(
    cells: Sequence[DesignCell],
    *,
    trials_per_cell: int,
    length_m: float,
    first_shape_seed: int = FIRST_HELD_OUT_SHAPE_SEED,
    seed: int = 1,
    jobs: int | None = None,
    executor: Executor | None = None,
    progress: bool = True,
    **run: Any,
) -> list[dict[str, Any]]:
    """Each cell's record: its label and parameters, power and cost (`cell_budget`),
    figures (`camchain.design.summarise_cell`) and its trials' records. ``jobs``,
    ``executor`` and ``progress`` as in `run_trials`."""
    trials = design_trials(cells, trials_per_cell, first_shape_seed=first_shape_seed, seed=seed,
                           length_m=length_m, **run)
    records = run_trials(trials, jobs=jobs, executor=executor, progress=progress)
    out = []
    for k, cell in enumerate(cells):
        mine = records[k * trials_per_cell:(k + 1) * trials_per_cell]
        out.append({"label": cell.label, "cell": cell.to_json(), "budget": cell_budget(cell, length_m),
                    **summarise_cell(mine), "trials": mine})
    return out
