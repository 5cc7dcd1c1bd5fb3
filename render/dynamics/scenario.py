"""The ``dynamic`` scenario: the robot drives a path through the vessel and the tether
follows under the lumped-mass model (render.dynamics.integrate); one `TetherShape` per frame.

World frame as render.shapes: z up, the base at the origin, the tether leaving along
+x. The tether starts at rest on a gentle horizontal wave (`initial_positions`, its
end 6 % nearer than its length), carrying a neutrally buoyant camera node every
``spacing_m``. The robot end then drives, at
``speed_m_s`` (after a 2 s smooth start): left by 12 % of the length, then back
towards the base by 25 % while descending 2 %, past a 0.3 m pillar standing inside the
turn (clear of the robot's path by max(5 % of L, 0.6 m)).
Corners are rounded (1 m). Every waypoint stays well inside the tether's reach, so the robot never has to stretch
it. A seeded generator jitters the waypoints (±0.3 m) for variety.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np

from camchain import constants
from camchain.errors import TetherModelError
from render.capture import CaptureSchedule, interpolate_records
from render.dynamics.integrate import EndPath, SimulationResult, build_model, simulate, to_tether_shape
from render.dynamics.params import ModelConfig, camera_node_bodies
from render.shapes import Pillar, TetherShape, vessel_around

log = logging.getLogger(__name__)

SCENARIO_NAME = "dynamic"
RAMP_S = 2.0  # smooth start of the robot
SEGMENT_M = 0.1  # default model segment length
VESSEL_MARGIN_M = 2.5
PILLAR_RADIUS_M = 0.3
FILLET_M = 1.0  # corner radius of the robot's path
#: Record spacing for asynchronous capture: a camera's shape is interpolated linearly
#: between the two records around its capture time (2 steps of the 5 ms implicit step).
CAPTURE_RECORD_S = 0.01


@dataclass(frozen=True)
class RobotPath:
    """A polyline driven at constant speed after a smooth start.

    Parameters
    ----------
    waypoints_m : (K, 3) world positions, the first is the start
    speed_m_s : cruising speed
    """

    waypoints_m: np.ndarray
    speed_m_s: float

    def __post_init__(self) -> None:
        seg = np.linalg.norm(np.diff(self.waypoints_m, axis=0), axis=1)
        object.__setattr__(self, "_cumulative_m", np.concatenate([[0.0], np.cumsum(seg)]))

    @property
    def length_m(self) -> float:
        return float(self._cumulative_m[-1])  # type: ignore[attr-defined]

    @property
    def duration_s(self) -> float:
        """Time to drive the whole path (the start ramp costs RAMP_S/2)."""
        return self.length_m / self.speed_m_s + 0.5 * RAMP_S

    def distance_m(self, t_s: float) -> float:
        if t_s <= 0.0:
            return 0.0
        if t_s < RAMP_S:  # speed ramps linearly from 0
            s = 0.5 * self.speed_m_s * t_s * t_s / RAMP_S
        else:
            s = self.speed_m_s * (t_s - 0.5 * RAMP_S)
        return min(s, self.length_m)

    def position_m(self, t_s: float) -> np.ndarray:
        """(3,) robot position at time ``t_s``."""
        cum = self._cumulative_m  # type: ignore[attr-defined]
        s = self.distance_m(t_s)
        k = min(int(np.searchsorted(cum, s, side="right")) - 1, len(cum) - 2)
        w = (s - cum[k]) / max(cum[k + 1] - cum[k], 1e-12)
        return (1.0 - w) * self.waypoints_m[k] + w * self.waypoints_m[k + 1]


@dataclass
class DynamicRun:
    """A run of the dynamic scenario.

    Parameters
    ----------
    shapes : one `TetherShape` per frame (same pillars and vessel)
    times_s : (F,) frame times
    robot_positions_m : (F, 3) the robot end at each frame, world frame
    robot_pull_n : (F, 3) force the tether exerts on the robot, N
    path : the robot's path
    simulation : the model's recorded states (one per frame; every CAPTURE_RECORD_S
        with ``capture``)
    capture : the cameras' capture times (asynchronous capture), or None: every camera
        captures each frame at ``times_s`` (then the frame sets' reference times)
    """

    shapes: list[TetherShape]
    times_s: np.ndarray
    robot_positions_m: np.ndarray
    robot_pull_n: np.ndarray
    path: RobotPath
    simulation: SimulationResult
    capture: CaptureSchedule | None = None

    def shape_at(self, time_s: float) -> TetherShape:
        """The tether at ``time_s`` (inside the simulated run): the model's node
        positions interpolated linearly between the two records around it (≤
        CAPTURE_RECORD_S apart with ``capture``), base clamped as in ``shapes``."""
        sim = self.simulation
        return _shape(interpolate_records(sim.times_s, sim.positions_m, float(time_s)), sim, self.shapes[0].base_pose)

    def camera_shapes(self, index: int) -> dict[int, TetherShape]:
        """Frame set ``index``: camera node id -> the tether at its capture time ({}
        without ``capture``: every camera sees ``shapes[index]``)."""
        if self.capture is None:
            return {}
        return {cam: self.shape_at(t) for cam, t in self.capture.frame_times(index).items()}


def _fillet(corners_m: np.ndarray, radius_m: float) -> np.ndarray:
    """Round each interior corner of a polyline with a quadratic Bézier from
    ``radius_m`` before it to ``radius_m`` after it (a robot turns smoothly)."""
    points = [corners_m[0]]
    for k in range(1, len(corners_m) - 1):
        w = corners_m[k]
        d_in = w - corners_m[k - 1]
        d_out = corners_m[k + 1] - w
        r = min(radius_m, 0.4 * np.linalg.norm(d_in), 0.4 * np.linalg.norm(d_out))
        a = w - r * d_in / np.linalg.norm(d_in)
        b = w + r * d_out / np.linalg.norm(d_out)
        u = np.linspace(0.0, 1.0, 21)[:, None]
        points.extend((1 - u) ** 2 * a + 2 * u * (1 - u) * w + u**2 * b)
    points.append(corners_m[-1])
    return np.asarray(points)


def initial_positions(length_m: float, segments: int) -> np.ndarray:
    """(segments+1, 3) nodes of the resting start shape: a horizontal wave
    y = A·(1 − cos(2πu/λ)), A = 0.04·L, λ = L/2, descending 2 cm per metre, with
    chords of exactly L/segments (its end is about 6 % nearer the base than L)."""
    amplitude, wavelength = 0.04 * length_m, 0.5 * length_m
    u = np.linspace(0.0, 1.2 * length_m, 4000)
    dense = np.column_stack([u, amplitude * (1.0 - np.cos(2 * np.pi * u / wavelength)), -0.02 * u])
    return _walk_chords(dense, length_m / int(segments), int(segments))


def _walk_chords(dense: np.ndarray, chord_m: float, segments: int) -> np.ndarray:
    """Nodes on a dense polyline with every chord exactly ``chord_m`` (stress-free
    segments, not the slightly short chords of equal arc steps). Set-up only."""
    nodes = [dense[0]]
    start = 0
    for _ in range(segments):
        p = nodes[-1]
        dist = np.linalg.norm(dense[start:] - p, axis=1)
        j = start + int(np.argmax(dist >= chord_m))  # first dense point a chord away
        a, b = dense[j - 1], dense[j]
        # solve |a + τ(b − a) − p| = chord for τ in [0, 1]
        d, e = b - a, a - p
        qa, qb, qc = d @ d, 2 * d @ e, e @ e - chord_m**2
        tau = (-qb + np.sqrt(max(qb * qb - 4 * qa * qc, 0.0))) / (2 * qa)
        nodes.append(a + tau * d)
        start = j - 1
    return np.asarray(nodes)


def run_dynamic(
    length_m: float,
    frames: int,
    *,
    rng: np.random.Generator | None = None,
    segments: int | None = None,
    speed_m_s: float = 0.2,
    spacing_m: float = constants.DEFAULT_SPACING_M,
    dt_s: float | None = None,
    config: ModelConfig | None = None,
    capture: CaptureSchedule | None = None,
) -> DynamicRun:
    """Simulate the dynamic scenario and return its frames.

    Parameters
    ----------
    length_m : tether length, m
    frames : number of frames, spread evenly from the start to the end of the drive
        (without ``capture``)
    rng : jitters the waypoints (None: the nominal path)
    segments : model segments (default one per 0.1 m, at least 20)
    speed_m_s : robot cruising speed
    spacing_m : camera-node spacing (their masses and sizes are in the model)
    dt_s : integration step (default: the model's, 5 ms)
    config : physical parameters (default: the 16 mm neutrally buoyant umbilical in
        fresh water); node bodies are added unless ``config.bodies`` is set
    capture : every camera's capture times (`render.capture`; its frame count replaces
        ``frames``): the model is recorded every CAPTURE_RECORD_S up to the last
        capture, the frames' shapes are at the sets' reference times and
        `DynamicRun.camera_shapes` gives each camera's own
    """
    if not (math.isfinite(length_m) and length_m > 0):
        raise TetherModelError(f"tether length must be positive, got {length_m}")
    if int(frames) != frames or frames < 1:
        raise TetherModelError(f"frames must be a positive integer, got {frames}")
    if not (math.isfinite(speed_m_s) and speed_m_s > 0):
        raise TetherModelError(f"robot speed must be positive, got {speed_m_s}")
    segments = int(segments) if segments is not None else max(20, int(round(length_m / SEGMENT_M)))
    config = config or ModelConfig()
    if not config.bodies:
        config = ModelConfig(config.tether, config.medium, config.contact, camera_node_bodies(length_m, spacing_m))
    x0 = initial_positions(length_m, segments)
    corners, path = _robot_path(x0[-1], length_m, speed_m_s, rng)
    pillar = _pillar_inside_turn(corners, length_m, float(x0[:, 2].min() - 1.5))
    pillar_xy = pillar.centre_xy_m
    vessel = vessel_around(np.vstack([x0, path.waypoints_m, [[pillar_xy[0], pillar_xy[1], 0.0]]]), VESSEL_MARGIN_M)
    # The base is a surveyed clamp: the tether leaves it along its resting direction,
    # whatever the robot does (a pinned base would swing and the localiser's known base
    # would then be a fiction).
    model = build_model(length_m, segments, config, pillars=(pillar,), vessel=vessel, base_direction=x0[1] - x0[0])
    if capture is None:
        interval = path.duration_s / max(frames - 1, 1)
        duration = interval * max(frames - 1, 1)
    else:  # the drive goes on (the robot at its last waypoint) until the last capture
        interval = CAPTURE_RECORD_S
        last = max(float(capture.times_s.max()), float(capture.reference_times_s.max()))
        if last > path.duration_s or float(capture.times_s.min()) < 0.0:
            raise TetherModelError(f"the captures run from {float(capture.times_s.min()):.2f} s to {last:.2f} s, "
                                   f"outside the robot's drive (0 to {path.duration_s:.1f} s): fewer frames or a "
                                   "shorter capture period")
        duration = interval * (math.ceil(last / interval + 1e-9) + 1)
    result = simulate(model, x0, EndPath(path.position_m), duration, record_interval_s=interval, dt_s=dt_s)
    return _frames(result, frames, path, capture)


def _robot_path(
    start_m: np.ndarray, length_m: float, speed_m_s: float, rng: np.random.Generator | None
) -> tuple[np.ndarray, RobotPath]:
    """The corners (3, 3) of the robot's drive from ``start_m`` (world frame, m; jittered by ``rng``) and
    its rounded `RobotPath`."""
    offsets = np.array([[0.0, 0.0, 0.0], [0.0, 0.12, 0.0], [-0.25, 0.12, -0.02]]) * length_m
    if rng is not None:
        offsets[1:] += rng.uniform(-0.3, 0.3, size=(2, 3)) * np.array([1.0, 1.0, 0.3])
    corners = start_m + offsets
    path = RobotPath(waypoints_m=_fillet(corners, FILLET_M), speed_m_s=float(speed_m_s))
    reach = np.linalg.norm(path.waypoints_m, axis=1).max()
    if reach > 0.97 * length_m:  # pragma: no cover - the offsets keep it near 0.9
        raise TetherModelError(f"robot path reaches {reach:.2f} m, beyond the tether's {length_m} m")
    return corners, path


def _pillar_inside_turn(corners_m: np.ndarray, length_m: float, z_min_m: float) -> Pillar:
    """The pillar inside the turn at the middle corner of ``corners_m`` (3, 3), clear of the second leg."""
    # the pillar stands inside the turn, clear of the robot's second leg
    w0, w1, w2 = corners_m[:, :2]
    along = (w2 - w1) / np.linalg.norm(w2 - w1)
    normal = np.array([-along[1], along[0]])
    if normal @ (w0 - w1) < 0:
        normal = -normal
    centre = 0.5 * (w1 + w2) + (PILLAR_RADIUS_M + max(0.05 * length_m, 0.6)) * normal
    pillar_xy = (float(centre[0]), float(centre[1]))
    return Pillar(centre_xy_m=pillar_xy, radius_m=PILLAR_RADIUS_M, z_min_m=z_min_m, z_max_m=3.0)


def _shape(positions_m: np.ndarray, result: SimulationResult, base_pose: np.ndarray | None) -> TetherShape:
    """(n, 3) model node positions -> the `TetherShape` the renderer draws."""
    model = result.model
    shape = to_tether_shape(positions_m, scenario=SCENARIO_NAME, pillars=model.pillars, vessel=model.vessel,
                            material_arc_m=model.rest_length_m * np.arange(model.n_nodes))
    return shape if base_pose is None else dataclasses.replace(shape, base_pose=base_pose)


def _frames(result: SimulationResult, frames: int, path: RobotPath, capture: CaptureSchedule | None = None
            ) -> DynamicRun:
    """The first ``frames`` records of ``result`` (with ``capture``: the states at its
    reference times) as a `DynamicRun` (shapes, robot positions, pull)."""
    model = result.model
    if capture is None:
        times, positions, tensions = result.times_s[:frames], result.positions_m[:frames], result.tensions_n[:frames]
    else:
        times, frames = capture.reference_times_s, capture.frame_count
        positions = interpolate_records(result.times_s, result.positions_m, times)
        tensions = interpolate_records(result.times_s, result.tensions_n, times)
    # The base node is rigidly clamped: its pose is the resting shape's, every frame.
    clamp = _shape(result.positions_m[0], result, None).node_poses(np.array([0.0]))[0]
    shapes = [_shape(p, result, clamp) for p in positions]
    last = positions[:, -2] - positions[:, -1]
    pull = tensions[:, -1:] * last / np.linalg.norm(last, axis=1, keepdims=True)
    log.info(
        "dynamic scenario: %d frames over %.1f s, %d segments, %.1fx real time",
        frames,
        path.duration_s,
        model.segments,
        result.realtime_factor,
    )
    return DynamicRun(
        shapes=shapes,
        times_s=np.asarray(times, dtype=float),
        robot_positions_m=positions[:, -1].copy(),
        robot_pull_n=pull,
        path=path,
        simulation=result,
        capture=capture,
    )


def dynamic_shapes(
    length_m: float,
    frames: int,
    *,
    rng: np.random.Generator | None = None,
    segments: int | None = None,
    speed_m_s: float = 0.2,
    spacing_m: float = constants.DEFAULT_SPACING_M,
    dt_s: float | None = None,
) -> list[TetherShape]:
    """One `TetherShape` per frame of the dynamic scenario (see `run_dynamic`)."""
    run = run_dynamic(
        length_m, frames, rng=rng, segments=segments, speed_m_s=speed_m_s, spacing_m=spacing_m, dt_s=dt_s
    )
    return run.shapes
