"""The closed loop that ``camchain run`` performs, as a library function: render a
simulated chain → localise it from its pixels → score against the truth.

Evaluation sweeps call `run_closed_loop` directly (no argparse). The localiser gets
what a real one would have: the frames, the chain spec and the surveyed base pose;
the truth is used to score only.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from camchain import constants
from camchain.aiding import SENSOR_MODEL, AidingKind, AidingReadings, parse_aiding
from camchain.camera import CameraModel, rpi_v2_camera
from camchain.errors import ConfigError, FlexError
from camchain.evaluate import build_result
from camchain.flex.comparison import flex_monte_carlo
from camchain.graph.bound import cramer_rao_bound
from camchain.frames import ChainTruth, Frame
from camchain.graph.aiding import aiding_factors
from camchain.io.camera_yaml import load_camera_model
from camchain.io.node_yaml import chain_with_node_specs
from camchain.pipeline import Localisation, LocaliserConfig, localise
from camchain.spec import DEFAULT_DESIGN, ChainSpec
from camchain.stream_data import StreamEstimate
from camchain.streaming import Localiser
from render.capture import capture_schedule, check_capture
from render.faults import Fault, FaultPlan, plan_faults
from render.hardware import HardwareError, built_cameras, built_chain, clamp_errors
from render.sensors import SensorBiases, draw_biases, simulate_readings
from render.shapes import TetherShape, make_shape
from render.simulate import SimulatedChain, simulate_chain
from render.smoothing import smoothing_record, stream_update
from render.water import WaterModel

if TYPE_CHECKING:  # the lumped-mass model is imported when a dynamic run needs it
    from render.dynamics.scenario import DynamicRun

log = logging.getLogger(__name__)

SCENARIOS = ("s-curve", "straight", "arc", "helix", "corner", "random", "dynamic")
WATER_TYPES = ("I", "1C", "3C", "7C", "9C")


@dataclass
class RunOutput:
    """The last frame's localisation (and, for frames > 1, every frame's images).

    result : the result.json record (schema camchain.result/1)
    chain : the `ChainSpec` the localiser was given (with the known base pose)
    aiding : the aiding sensors' readings it was given (last frame), or None
    time_s : the frames' capture time, s (the dynamic scenario's clock; with
        asynchronous capture the frame set's reference time, `render.capture`), or None
    camera_truth : with asynchronous capture, camera node id -> the chain's truth at
        that camera's own capture time (``truth`` is at the reference time); else {}
    """

    result: dict[str, Any]
    localisation: Localisation
    frames: list[Frame]
    truth: ChainTruth
    shape: TetherShape
    frame_images: list[list[Frame]] | None = None
    chain: ChainSpec | None = None
    aiding: AidingReadings | None = None
    time_s: float | None = None
    stream: StreamEstimate | None = None  # a sequence's filtered estimate of this frame set
    camera_truth: dict[int, ChainTruth] = field(default_factory=dict)


def run_closed_loop(
    *,
    turbidity_per_m: float = 0.3,
    water_type: str = "3C",
    scenario: str = "s-curve",
    length_m: float = constants.DEFAULT_TETHER_LENGTH_M,
    spacing_m: float = constants.DEFAULT_SPACING_M,
    seed: int = 1,
    resolution_px: tuple[int, int] | None = None,
    camera_file: str | None = None,
    node_spec_files: dict[int, str] | None = None,
    bend_sigma_deg: float | None = None,
    sheath_spans: bool = False,
    frames: int = 1,
    faults: Sequence[str | Fault] = (),
    shape_seed: int = 0,
    hardware_error: HardwareError | str | None = None,
    node_design: str = DEFAULT_DESIGN,
    progress: bool = True,
    config: dict[str, Any] | None = None,
    aiding: str | Sequence[str] | None = None,
    on_frame: Callable[[int, RunOutput], None] | None = None,
    capture_period_s: float | None = None,
    capture_jitter_s: float = 0.0,
    capture_free_running: bool = True,
) -> RunOutput:
    """Render → detect → PnP → solve → score, for one simulated chain per frame.

    The top-level record is the last frame's; with frames > 1 ``result["frames"]``
    holds every frame's robot error, status and timings. ``config`` is recorded in
    result.json as the run's parameters. ``aiding`` ("accel,depth,heading,chord", or
    None: cameras only) simulates those sensors (`render.sensors`) for the localiser.
    ``bend_sigma_deg``: the bend prior's σ per span (None: physics; 0: off); ``sheath_spans``
    as `LocaliserConfig`'s. ``node_design`` (`camchain.NODE_DESIGNS`) is the LED layout,
    in the simulator and in the localiser's spec. ``on_frame(index, output)`` sees each
    frame's own output as it is made (a recording of every frame: `camchain.cli.recordings`).
    ``capture_period_s`` (dynamic; None: all cameras at once): asynchronous capture
    (`render.capture`: jitter ±``capture_jitter_s``; not ``capture_free_running``: one
    shared trigger). A sequence is also smoothed (`render.smoothing`: result["stream"])."""
    camera = _camera(camera_file, resolution_px)
    chain = ChainSpec(length_m=length_m, spacing_m=spacing_m, camera=camera, design=node_design)
    if node_spec_files:
        chain = chain_with_node_specs(chain, node_spec_files)
    plan = plan_faults(list(faults), chain.node_count)
    water = WaterModel(turbidity_per_m=turbidity_per_m, water_type=water_type)
    config = {**(config or {}), "camera_model": _camera_record(camera), "faults": plan.specs, "node_design": chain.design,
              "sheath_spans": sheath_spans}
    shapes, times_s, dynamic = _shapes(scenario, length_m, spacing_m, frames, seed, shape_seed, chain,
                                       capture_period_s, capture_jitter_s, capture_free_running)
    if dynamic is not None and dynamic.capture is not None:
        config["capture"] = dynamic.capture.to_json()
    rng = np.random.default_rng(seed)
    localiser = LocaliserConfig(bend_sigma_rad=bend_sigma_setting(bend_sigma_deg), sheath_spans=sheath_spans)
    per_frame: list[dict[str, Any]] = []
    images: list[list[Frame]] = []
    output: RunOutput | None = None
    # The base's pose is surveyed once, at deployment (in simulation: node 0 of the first
    # frame); the localiser keeps it for every frame.
    surveyed = replace(chain, world_from_base=chain.world_from_base @ shapes[0].node_poses(chain.arc_lengths_m[:1])[0])
    hardware = HardwareError.parse(hardware_error) if isinstance(hardware_error, str) else hardware_error
    config["hardware_error"] = hardware.to_json() if hardware is not None else None
    world, surveyed, clamps, cameras = _as_built(chain, surveyed, hardware, plan, seed)
    kinds = parse_aiding(aiding)
    config["aiding"] = {"sensors": [k.value for k in kinds], "sigma": SENSOR_MODEL.to_json(kinds)}
    sensors = (kinds, draw_biases(chain.node_count, np.random.default_rng([seed, 14]))) if kinds else None
    stream = Localiser(surveyed, localiser) if len(shapes) > 1 else None  # its snapshots: frame by frame
    filtered, truths = [], []
    for index, shape in enumerate(shapes):
        own, stamps = _own_captures(dynamic, index)
        output = _one_frame(world, surveyed, shape, water, rng, localiser, config, seed, progress, plan, index, clamps,
                            sensors, cameras, time_s=None if times_s is None else float(times_s[index]),
                            camera_shapes=own, capture_times_s=stamps, stream=stream)
        filtered, truths = filtered + ([output.stream] if output.stream else []), truths + [output.truth]
        if on_frame is not None:
            on_frame(index, output)
        per_frame.append(_frame_summary(index, output.result))
        images.append(output.frames)
        _log_frame(index, len(shapes), output.result["robot"]["error_m"])
    assert output is not None
    if len(shapes) > 1:
        output.result["frames"] = per_frame
        output.frame_images = images
    if stream is not None:
        _score_stream(output, stream, filtered, truths, world, surveyed)
    return output


def _log_frame(index: int, frames: int, error_m: float | None) -> None:
    if frames > 1:
        log.info("frame %d/%d: robot error %s", index + 1, frames, "lost" if error_m is None else f"{error_m:.3f} m")


def _score_stream(output: RunOutput, stream: Localiser, filtered: list[StreamEstimate], truths: list[ChainTruth],
                  world: ChainSpec, surveyed: ChainSpec) -> None:
    """result["stream"] (`render.smoothing`), and its robot RMS in the log."""
    output.result["stream"] = smoothing_record(stream, filtered, truths, world, surveyed)
    rms = output.result["stream"]["robot_rms_common_m"]
    log.info("robot RMS over the %d frame sets: frame by frame %s, smoothed %s", len(filtered),
             *("lost" if rms[k] is None else f"{rms[k]:.3f} m" for k in ("snapshot", "smoothed")))


def _camera_record(camera: CameraModel) -> dict[str, Any]:
    """result.json's ``config.camera_model``."""
    return {
        "name": camera.name, "width": camera.width, "height": camera.height,
        "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy,
        "dist_k1_k2_p1_p2_k3": [float(v) for v in camera.dist[:5]],
    }


def _as_built(
    chain: ChainSpec, surveyed: ChainSpec, hardware: HardwareError | None, plan: FaultPlan, seed: int
) -> tuple[ChainSpec, ChainSpec, tuple[np.ndarray, np.ndarray] | None, dict[int, CameraModel]]:
    """The chain as built (hardware error, faults), what the localiser believes, the
    clamps' errors and the cameras as built."""
    if hardware is not None:  # the localiser knows the tolerance its nominal specs hold to
        surveyed = stated_tolerance(surveyed, hardware)
    world = chain if hardware is None else built_chain(chain, hardware, np.random.default_rng([seed, 12]))
    clamps = None if hardware is None else clamp_errors(chain.node_count, hardware, np.random.default_rng([seed, 13]))
    cameras = {} if hardware is None else built_cameras(chain, hardware, np.random.default_rng([seed, 16]))
    return plan.world_chain(world), surveyed, clamps, cameras  # the chain as it is; the localiser believes `surveyed`


def _own_captures(dynamic: DynamicRun | None, index: int) -> tuple[dict[int, TetherShape], dict[int, float] | None]:
    """Frame set ``index`` with asynchronous capture: each camera's tether and capture
    time, s; ({}, None) otherwise."""
    if dynamic is None or dynamic.capture is None:
        return {}, None
    return dynamic.camera_shapes(index), dynamic.capture.frame_times(index)


def bend_sigma_setting(bend_sigma_deg: float | None) -> float | str | None:
    """--bend-sigma-deg as `LocaliserConfig.bend_sigma_rad`: None → "physics", 0 → off."""
    if bend_sigma_deg is None:
        return "physics"
    return float(np.deg2rad(bend_sigma_deg)) if bend_sigma_deg > 0 else None


def stated_tolerance(chain: ChainSpec, hardware: HardwareError) -> ChainSpec:
    """The nominal chain with each node's stated σ set to the hardware error's: the
    localiser is told how far a real node may be from its spec, never by how much this
    one is.

    The intrinsics' error is stated as the node camera's focal and principal-point σ: a
    single frame's solve folds them into the mount's rotation σ
    (`NodeSpec.mount_rotation_sigma_rad`), the streaming smoother estimates them.
    """
    nodes = tuple(
        replace(n, led_sigma_m=hardware.led_mm * 1e-3, mount_sigma_rad=float(np.deg2rad(hardware.mount_deg)),
                mount_sigma_m=hardware.mount_mm * 1e-3, focal_sigma_frac=hardware.focal_pct / 100.0,
                principal_sigma_px=hardware.principal_px)
        for n in chain.nodes
    )
    return replace(chain, nodes=nodes)


def _camera(camera_file: str | None, resolution_px: tuple[int, int] | None) -> CameraModel:
    """The node camera: a calibrated file (rescaled to ``resolution_px`` if given) or the
    RPi camera v2 behind a flat port."""
    if camera_file:
        camera = load_camera_model(camera_file)
        if resolution_px and camera.size != tuple(resolution_px):
            camera = camera.scaled(*resolution_px)
        return camera
    return rpi_v2_camera(tuple(resolution_px or constants.DEFAULT_RESOLUTION))


def _shapes(
    scenario: str, length_m: float, spacing_m: float, frames: int, seed: int, shape_seed: int,
    chain: ChainSpec | None = None, capture_period_s: float | None = None, capture_jitter_s: float = 0.0,
    free_running: bool = True,
) -> tuple[list[TetherShape], np.ndarray | None, DynamicRun | None]:
    """One tether shape per frame: the lumped-mass model for ``dynamic`` (with each
    frame's time, s, and the run: each camera's own shape with asynchronous capture),
    else the same kinematic shape every frame (no time, no run)."""
    if capture_period_s is not None and scenario != "dynamic":
        raise ConfigError(f"asynchronous capture needs a moving tether (scenario 'dynamic'), not {scenario!r}")
    check_capture(capture_period_s, capture_jitter_s)
    if scenario == "dynamic":
        from render.dynamics.scenario import RAMP_S, run_dynamic

        capture = None
        if capture_period_s is not None:  # the cameras' clocks: a stream of their own
            assert chain is not None
            capture = capture_schedule(chain.camera_ids(), frames, period_s=capture_period_s,
                                       jitter_s=capture_jitter_s, rng=np.random.default_rng([seed, 17]),
                                       start_s=RAMP_S, free_running=free_running)
        run = run_dynamic(length_m, frames, rng=np.random.default_rng([seed, 5]), spacing_m=spacing_m, capture=capture)
        return run.shapes, np.asarray(run.times_s, dtype=float), run
    return [make_shape(scenario, length_m, shape_seed=shape_seed)] * frames, None, None


def _one_frame(
    chain: ChainSpec,
    surveyed: ChainSpec,
    shape: TetherShape,
    water: WaterModel,
    rng: np.random.Generator,
    localiser: LocaliserConfig,
    config: dict[str, Any],
    seed: int,
    progress: bool,
    plan: FaultPlan,
    index: int,
    clamps: tuple[np.ndarray, np.ndarray] | None = None,
    sensors: tuple[tuple[AidingKind, ...], SensorBiases] | None = None,
    cameras: dict[int, CameraModel] | None = None,
    time_s: float | None = None,
    stream: Localiser | None = None,
    camera_shapes: dict[int, TetherShape] | None = None,
    capture_times_s: dict[int, float] | None = None,
) -> RunOutput:
    """Render the world's ``chain`` (with its faults), localise it with what the
    localiser believes (``surveyed``: the calibrated specs and the surveyed base pose),
    score it. ``time_s``: the frames' capture time, when the scenario has one (with
    ``camera_shapes``/``capture_times_s``, asynchronous capture: the reference time, and
    each camera's own tether and capture time)."""
    sim = simulate_chain(chain, shape, water, rng, progress=progress, faults=plan, fault_seed=seed, clamp_errors=clamps,
                         node_cameras=cameras, camera_shapes=camera_shapes or None)
    frames = plan.apply_to_frames(sim.frames, np.random.default_rng([seed, 8, index]))
    if time_s is not None:
        stamps = capture_times_s or {}
        frames = [replace(f, timestamp_s=stamps.get(f.node_id, time_s)) for f in frames]
    aiding_hook, readings = None, None
    if sensors is not None:  # the readings only: the localiser never sees the truth
        readings = simulate_readings(sim.truth, sensors[0], sensors[1], np.random.default_rng([seed, 15, index]))
        aiding_hook = aiding_factors(readings, surveyed, sensors[0])
    filtered = None
    if stream is None:
        loc = localise(frames, surveyed, localiser, progress=progress, extra_factors=aiding_hook)
    else:
        loc, filtered = stream_update(stream, frames, time_s if time_s is not None else float(index), aiding_hook,
                                      stamp=time_s is None)
    timings = {"render": float(sim.timings_s.get("render", 0.0)), **loc.timings_s}
    extra: dict[str, Any] = {}
    if capture_times_s is not None:  # where the truth is taken, and when each camera captured
        extra["capture"] = {"reference_time_s": time_s,
                            "capture_times_s": {str(k): v for k, v in sorted(capture_times_s.items())}}
    flex = flex_comparison(shape, seed)
    if flex is not None:
        extra["flex"] = flex
    extra["bound"] = bound_record(loc, sim.truth, surveyed, localiser, extra_factors=aiding_hook)
    result = build_result(config, loc, sim.truth, timings, truth_reasons=dict(sim.link_truth),
                          extra=extra, truth_leds_visible=leds_visible(sim))
    return RunOutput(result, loc, frames, sim.truth, shape, chain=surveyed, aiding=readings, time_s=time_s,
                     camera_truth=sim.camera_truth, stream=filtered)


def bound_record(
    loc: Localisation, truth: ChainTruth, chain: ChainSpec, localiser: LocaliserConfig, extra_factors=None,  # type: ignore[no-untyped-def]
) -> dict[str, Any]:
    """result["bound"]: the Cramér–Rao bound (camchain.graph.bound) of the robot and of
    every node the localiser placed, √trace of the position covariance in m: from the
    pixels only, and with the priors (and aiding) the localiser used. None where a node
    is not placed or the information does not determine it."""
    placed = {k: truth.world_from_node[k] for k in loc.estimate.world_from_node}
    empty = {"pixels_only_m": [], "with_priors_m": [], "robot_pixels_only_m": None, "robot_with_priors_m": None}
    if not placed:
        return empty
    try:
        return _bounds(loc, placed, chain, localiser, extra_factors)
    except (RuntimeError, np.linalg.LinAlgError) as exc:  # scoring only: never lose the run for it
        log.warning("no Cramér–Rao bound for this run: %s", str(exc).strip().splitlines()[0] if str(exc).strip() else exc)
        return {**empty, "reason": "the bound's information matrix could not be factorised"}


def _bounds(loc, placed, chain, localiser, extra_factors):  # type: ignore[no-untyped-def]
    pixels = cramer_rao_bound(chain, placed, loc.led_observations, chain.camera, pose_links=loc.pose_links)
    bend = loc.estimate.bend_sigma_rad  # as rescaled by the data (camchain.graph.variance), if it was
    priors = cramer_rao_bound(chain, placed, loc.led_observations, chain.camera, pose_links=loc.pose_links,
                              bend_sigma_rad=bend if bend is not None else localiser.span_bend_sigma_rad(chain.spacing_m),
                              extra_factors=extra_factors)
    robot = chain.node_count - 1
    return {
        "pixels_only_m": [pixels.sigma_m(k) for k in range(chain.node_count)],
        "with_priors_m": [priors.sigma_m(k) for k in range(chain.node_count)],
        "robot_pixels_only_m": pixels.sigma_m(robot),
        "robot_with_priors_m": priors.sigma_m(robot),
    }


def _frame_summary(index: int, result: dict[str, Any]) -> dict[str, Any]:
    """One frame of a sequence in result["frames"] (with asynchronous capture, its times)."""
    return {
        "index": index,
        **({"capture": result["capture"]} if "capture" in result else {}),
        "robot": result["robot"],
        "robot_bound_m": result["bound"]["robot_with_priors_m"],
        "nodes_localised": sum(1 for n in result["nodes"] if n["estimate"] is not None),
        "links_used": sum(1 for ln in result["links"] if ln["used"]),
        "flex_error_m": (result.get("flex") or {}).get("error_m"),
        "timings_s": result["timings_s"],
    }


def leds_visible(sim: SimulatedChain) -> dict[tuple[int, int], int]:
    """(camera, node) -> how many of the node's LEDs were really in that camera's image
    (unoccluded), for j up to VIEWS_AHEAD ahead: scoring only."""
    out: dict[tuple[int, int], int] = {}
    for cam, leds in sim.led_truth.items():
        for j in range(cam + 1, cam + constants.VIEWS_AHEAD + 1):
            out[(cam, j)] = int(np.sum((leds.node_ids == j) & leds.visible))
    return out


def flex_comparison(shape: TetherShape, seed: int) -> dict[str, Any] | None:
    """The thesis's flex-sensor chain on the same tether (camchain.flex): a Monte Carlo
    over its reading noise, the best of its four separation methods on this shape."""
    rng = np.random.default_rng([seed, 4])  # a stream of its own: adding it changes nothing else
    try:
        return flex_monte_carlo(shape.points_m, shape.arc_m, rng=rng)
    except FlexError as exc:  # e.g. a tether too short for one sensor
        log.warning("no flex comparison: %s", exc)
        return {"error_m": None, "reason": str(exc)}
