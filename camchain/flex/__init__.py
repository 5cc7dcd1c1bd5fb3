"""The thesis's flex-sensor chain (chapter 4), kept as a comparator.

`model` (planar kinematics, eqs. 4.4–4.11, the four separation methods), `montecarlo`
(error statistics and the precision a target needs), `gamma` (the single-section and
spiral analysis), `budget` (power and cost, eqs. 4.1, 4.19, 5.1), `readings` (flex
readings simulated from a 3D tether and the end-point comparison), `comparison` (the
Monte-Carlo figure beside the camera chain), `plots`. Imports
run model ← montecarlo, readings ← plots; no cycle.
"""

from camchain.flex.budget import ChainBudget, camera_budget, flex_budget
from camchain.flex.comparison import flex_monte_carlo
from camchain.flex.gamma import SpiralResult, single_section_error_m, spiral_mse, spiral_points_m
from camchain.flex.model import FlexLayout, Junction, Method, NoiseModel, end_point, joint_points, modelled_shape
from camchain.flex.montecarlo import MonteCarloResult, linear_std_m, monte_carlo, required_sigma_rad
from camchain.flex.readings import FlexReadings, best_fit_plane, compare_flex, simulate_readings

__all__ = [
    "ChainBudget", "FlexLayout", "FlexReadings", "Junction", "Method", "MonteCarloResult", "NoiseModel",
    "SpiralResult", "best_fit_plane", "camera_budget", "compare_flex", "end_point", "flex_budget", "flex_monte_carlo",
    "joint_points", "linear_std_m", "modelled_shape", "monte_carlo", "required_sigma_rad",
    "simulate_readings", "single_section_error_m", "spiral_mse", "spiral_points_m",
]
