"""calib: calibration of the node cameras (in air and in water) and the LED geometry.

Imports camchain's camera model; camchain's core never imports calib. `calib.simulate`,
`calib.synth` and `calib.node_bench` also use render/'s water and sensor model.

Modules: `boards` (board specs, detection, printable boards), `intrinsics` (Zhang
calibration with per-view errors and standard deviations), `crossval` (how far two
models project apart; split-half cross-validation), `plots` (coverage and residuals),
`synth` (ray-cast board images), `simulate` (in-water end-to-end check by turbidity),
`node` (the bench procedure for LED positions and camera pose), `node_bench` (a
synthetic bench with known truth). The command line is `camchain calib ...`.
"""

from calib.boards import BoardDetection, BoardSpec, detect_board, write_printable_board  # noqa: E402
from calib.crossval import CrossValidation, cross_validate, model_disagreement  # noqa: E402
from calib.intrinsics import IntrinsicsResult, calibrate_detections, calibrate_intrinsics, detect_views  # noqa: E402
from calib.node import BenchShot, NodeCalibration, calibrate_node, compare_with_truth  # noqa: E402
from calib.node_bench import synthesise_bench  # noqa: E402
from calib.simulate import SimulationResult, simulate_calibration  # noqa: E402

__all__ = [
    "BenchShot", "BoardDetection", "BoardSpec", "CrossValidation", "IntrinsicsResult", "NodeCalibration",
    "SimulationResult", "calibrate_detections", "calibrate_intrinsics", "calibrate_node", "compare_with_truth",
    "cross_validate", "detect_board", "detect_views", "model_disagreement", "simulate_calibration",
    "synthesise_bench", "write_printable_board",
]
