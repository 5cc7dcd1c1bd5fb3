"""camchain: localise a tethered underwater robot from a chain of camera + LED nodes.

The stable public API (scripts and notebooks import these names from ``camchain``
only; they keep working across releases):

Data model
    `CameraModel`, `rpi_v2_camera` — pinhole + OpenCV distortion camera (project,
    unproject, Jacobian); `NodeSpec`, `ChainSpec`, `LedColour`, `default_node_spec` —
    the nodes and the chain; `NodeDesign`, `NODE_DESIGNS`, `node_design` — the named
    LED layouts (``ChainSpec(design=...)``, ``camchain run --node-design``); `Frame` — one node camera's image; `ChainTruth` — a
    simulator's ground truth (scoring only).
Localise
    `localise(frames, chain, config, extra_factors=...)` → `Localisation` (its
    ``estimate`` is a `ChainEstimate`: poses and covariances); `LocaliserConfig`;
    `ExtraFactors` (your own gtsam factors, e.g. aiding sensors, in every solve).
Stream
    `Localiser` (frames in as they arrive, ``update()`` → `StreamEstimate`: every node
    with its covariance, smoothed over a window of epochs, the mounts self-calibrated);
    `EpochInput` (an epoch's measurements, e.g. LED pixels from the bus); `MotionModel`.
Aiding sensors
    `AidingReadings` (accelerometer, depth, heading readings), `AidingKind`,
    `SensorModel`, `parse_aiding`, `aiding_factors(readings, chain, kinds)` → an
    ``extra_factors`` hook of `localise`.
Files
    `load_dataset` / `Dataset` (offline datasets, schema camchain.dataset/1),
    `load_camera_model` / `save_camera_model` (OpenCV, ROS, Kalibr YAML),
    `load_node_spec` / `save_node_spec`.
Score
    `score_nodes`, `build_result` (the camchain.result/1 record), `format_table`;
    `cramer_rao_bound` → `ChainBound` (the bound of every node for the same
    detections); `summarise_trials` / `format_trials` (the statistics of a sweep,
    camchain.eval/1; `ACCURACY_TARGETS` / `judge_target`: the accuracy issue's targets and a
    sweep judged against one, ``camchain eval --target``); `format_design` / `markdown_design` (a node-design study's
    table, camchain.design/1: `render.run_design_study`, ``camchain design``).
Errors
    `CamchainError` and its subclasses (`ConfigError`, `DetectionError`, ...).

The subpackages are the pipeline's stages: `camchain.vision` (per-camera detection,
triplets, P3P, sheath), `camchain.graph` (the gtsam back end), `camchain.io` (file
formats), `camchain.flex` (the thesis's flex-sensor comparator), `camchain.cli`.
The core never imports the simulator (`render`) or the calibration tool (`calib`).
"""

from camchain.aiding import AidingKind, AidingReadings, SensorModel, parse_aiding
from camchain.camera import CameraModel, rpi_v2_camera
from camchain.errors import (
    CalibrationError,
    CamchainError,
    ConfigError,
    DetectionError,
    FlexError,
    RenderError,
    SolveError,
    TetherModelError,
)
from camchain.evaluate import build_result, format_table, score_nodes
from camchain.frames import ChainTruth, Frame
from camchain.graph.aiding import aiding_factors
from camchain.graph.bound import ChainBound, cramer_rao_bound
from camchain.graph.solve import ChainEstimate, ExtraFactors
from camchain.io.camera_yaml import load_camera_model, save_camera_model
from camchain.io.dataset import Dataset, load_dataset
from camchain.io.node_yaml import load_node_spec, save_node_spec
from camchain.pipeline import Localisation, LocaliserConfig, localise
from camchain.stream_data import EpochInput, StreamEstimate
from camchain.streaming import Localiser
from camchain.graph.stream_factors import MotionModel
from camchain.spec import NODE_DESIGNS, ChainSpec, LedColour, NodeDesign, NodeSpec, default_node_spec, node_design
from camchain.trials import format_trials, summarise_trials
from camchain.targets import TARGETS as ACCURACY_TARGETS, judge_target
from camchain.design import format_design, markdown_design

__version__ = "0.1.0"
__all__ = [
    "AidingKind", "AidingReadings", "SensorModel", "aiding_factors", "parse_aiding",
    "CalibrationError", "CamchainError", "CameraModel", "ChainBound", "ChainEstimate", "ExtraFactors",
    "cramer_rao_bound", "format_trials", "summarise_trials", "ACCURACY_TARGETS", "judge_target", "format_design", "markdown_design", "ChainSpec", "ChainTruth",
    "ConfigError", "Dataset", "DetectionError", "FlexError", "Frame", "LedColour", "Localisation",
    "LocaliserConfig", "NODE_DESIGNS", "NodeDesign", "NodeSpec", "RenderError", "SolveError", "TetherModelError", "__version__",
    "build_result", "default_node_spec", "format_table", "load_camera_model", "load_dataset",
    "Localiser", "StreamEstimate", "EpochInput", "MotionModel",
    "load_node_spec", "localise", "node_design", "rpi_v2_camera", "save_camera_model", "save_node_spec", "score_nodes",
]
