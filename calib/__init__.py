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
