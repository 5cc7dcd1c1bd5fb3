"""render: the camchain simulator — the world the localiser only believes in.

The stable public API (scripts and notebooks import these names from ``render``):

- `make_shape(scenario, length_m)` → `TetherShape` (kinematic scenarios; `Scenario`);
- `WaterModel` (turbidity, Jerlov water type) — the turbid-water image model;
- `simulate_chain(chain, shape, water, rng)` → `SimulatedChain` (frames for the
  localiser, ground truth kept apart); `ChainScene` + `render_view` for one view;
- `run_closed_loop(...)` → `RunOutput`: what ``camchain run`` does (render → localise
  → score), for evaluation sweeps without argparse;
- `make_trials` / `run_trials` (`Trial`): many closed loops in parallel, one record
  each (what ``camchain eval`` does);
- `design_grid` → `DesignCell` list and `run_design_study(cells, ...)`: node designs
  side by side over spacing, resolution and turbidity, with each cell's power (thesis
  eq. 5.1) and cost (what ``camchain design`` does; `camchain.format_design` prints it);
- `render.dynamics`: the lumped-mass tether model and its cases.

Imports camchain's data model and localiser; camchain's core never imports render.
"""

import os

# Headless rendering: pyrender must see the platform before PyOpenGL is first imported.
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from render.closed_loop import RunOutput, run_closed_loop  # noqa: E402
from render.evaluation import Trial, make_trials, run_trials  # noqa: E402
from render.design_study import DesignCell, design_grid, run_design_study  # noqa: E402
from render.scene import ChainScene  # noqa: E402
from render.shapes import Pillar, Scenario, TetherShape, Vessel, make_shape  # noqa: E402
from render.simulate import SimulatedChain, render_view, simulate_chain  # noqa: E402
from render.water import WaterModel, WaterType  # noqa: E402

__all__ = [
    "ChainScene", "Pillar", "RunOutput", "Scenario", "SimulatedChain", "TetherShape", "Vessel", "WaterModel", "WaterType",
    "Trial", "DesignCell", "design_grid", "run_design_study", "make_shape", "make_trials", "render_view", "run_closed_loop", "run_trials", "simulate_chain",
]
