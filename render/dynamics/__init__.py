"""The lumped-mass tether model (thesis ch. 3, extended in 3D): `params` (physical
parameters), `model` (the discretised tether and its forces), `contact` (vessel and
pillars), `integrate` (the linearly implicit integrator), `scenario` (the robot
driving through the vessel), `cases` (named runs for ``camchain tether``), `plot`."""

from render.dynamics.cases import CaseRun, run_case
from render.dynamics.integrate import SimulationResult, Stepper, explicit_stable_dt, simulate, to_tether_shape
from render.dynamics.model import EndForce, EndPath, TetherModel, build_model
from render.dynamics.params import ContactParams, Medium, ModelConfig, NodeBody, TetherParams
from render.dynamics.scenario import DynamicRun, RobotPath, dynamic_shapes, run_dynamic

__all__ = [
    "CaseRun", "ContactParams", "DynamicRun", "EndForce", "EndPath", "Medium", "ModelConfig", "NodeBody",
    "RobotPath", "SimulationResult", "Stepper", "TetherModel", "TetherParams", "build_model", "dynamic_shapes",
    "explicit_stable_dt", "run_case", "run_dynamic", "simulate", "to_tether_shape",
]
