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
- `capture_schedule(camera_ids, frames, period_s=, jitter_s=, rng=)` → `CaptureSchedule`:
  asynchronous capture, each camera on its own free-running clock (`run_closed_loop`'s
  ``capture_period_s``/``capture_jitter_s``; `ChainScene.move_chain` renders a camera
  on its own capture time's tether);
- `render.dynamics`: the lumped-mass tether model and its cases.

Imports camchain's data model and localiser; camchain's core never imports render.
"""

import os

# Headless rendering: pyrender must see the platform before PyOpenGL is first imported.
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from render.capture import CaptureSchedule, capture_schedule  # noqa: E402
from render.closed_loop import RunOutput, run_closed_loop  # noqa: E402
from render.evaluation import Trial, make_trials, run_trials  # noqa: E402
from render.design_study import DesignCell, design_grid, run_design_study  # noqa: E402
from render.scene import ChainScene  # noqa: E402
from render.shapes import Pillar, Scenario, TetherShape, Vessel, make_shape  # noqa: E402
from render.simulate import SimulatedChain, render_view, simulate_chain  # noqa: E402
from render.water import WaterModel, WaterType  # noqa: E402

__all__ = [
    "CaptureSchedule", "ChainScene", "Pillar", "RunOutput", "Scenario", "SimulatedChain", "TetherShape", "Vessel", "WaterModel", "WaterType",
    "Trial", "DesignCell", "capture_schedule", "design_grid", "run_design_study", "make_shape", "make_trials", "render_view", "run_closed_loop", "run_trials", "simulate_chain",
]
