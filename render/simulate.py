"""Simulate a chain: render every node camera's view through turbid water.

`simulate_chain` is the simulator's one entry point for `camchain run`: ChainSpec +
tether shape + water + seeded rng -> one `camchain.frames.Frame` per camera, with the
ground truth (`ChainTruth`, and per camera which LEDs were in view and where) kept
apart for scoring.

Frames are linear 8-bit RGB (no gamma curve): a pixel value is proportional to the
light that reached it, up to noise and clipping.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from camchain import constants
from camchain.camera import CameraModel
from camchain.errors import ConfigError
from camchain.frames import ChainTruth, Frame
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec, transform_points
from camchain.spec import ChainSpec
from render.faults import FaultPlan, ViewFaults, add_reflections, sheath_split_u
from render.scene import MSAA_SAMPLES, ChainScene
from render.shapes import TetherShape
from render.water import (
    READ_NOISE_DN,
    WaterModel,
    add_leds,
    apply_sensor,
    apply_water,
    led_core_peak,
    led_emission_factor,
)

log = logging.getLogger(__name__)

#: An LED is visible when the rendered surface at its pixel is no nearer than the LED's
#: own depth minus this (the LED stands 2 mm proud of the face it sits on).
LED_DEPTH_TOLERANCE_M = 0.015
#: At least this many of the 3×3 depth samples round the LED must agree it is visible.
LED_VISIBLE_MIN_SAMPLES = 5
#: `link_truth` calls an LED too faint when its noise-free core peak is below this many
#: times the read noise (above whatever background it sits on).
FAINT_PEAK_READ_NOISES = 3.0
#: Clutter that hides part of a view (a fault): a dark surface this close to the lens.
CLUTTER_REFLECTANCE = 0.02
CLUTTER_DEPTH_M = 0.4


@dataclass(frozen=True)
class LedTruth:
    """Every LED projected into one camera's image (for scoring and tests only).

    Attributes (K LEDs, one row each)
    ----------
    node_ids : (K,) int, the node carrying the LED
    led_index : (K,) int, 0..2, index into that node's LEDs (code order)
    pixels_uv : (K, 2) float, true distorted pixel position
    depth_m : (K,) float, z of the LED in the camera's optical frame
    range_m : (K,) float, LED-to-camera distance
    visible : (K,) bool, not occluded by the scene (only these are drawn)
    intensity_rgb : (K, 3) float, intensity emitted towards the camera (colour × node
        intensity × emission-angle factor), before the water
    core_peak_dn : (K,) float, noise-free peak of the LED's direct core in its dominant
        channel, DN above the background (0 when occluded); may exceed 255 (clips)
    """

    node_ids: np.ndarray
    led_index: np.ndarray
    pixels_uv: np.ndarray
    depth_m: np.ndarray
    range_m: np.ndarray
    visible: np.ndarray
    intensity_rgb: np.ndarray
    core_peak_dn: np.ndarray

    @property
    def occluded(self) -> np.ndarray:
        return ~self.visible

    def for_node(self, node_id: int) -> LedTruth:
        """The rows of one node's LEDs."""
        keep = self.node_ids == node_id
        return LedTruth(*(getattr(self, name)[keep] for name in _LED_FIELDS))


_LED_FIELDS = (
    "node_ids", "led_index", "pixels_uv", "depth_m", "range_m", "visible", "intensity_rgb", "core_peak_dn",
)


@dataclass
class SimulatedChain:
    """The simulator's output: frames for the localiser, truth kept apart.

    Attributes
    ----------
    frames : one `Frame` per node that has a camera, in node order
    truth : poses and arc lengths of every node
    led_truth : camera node id -> `LedTruth` of the LEDs projected into its image
    link_truth : (camera node i, node j) -> why the simulator knows j's triplet cannot be
        measured from i, for j = i+1 … i+VIEWS_AHEAD: "out of view" (no LED of j in the
        image, or facing away; "out of view (k of 3 LEDs in the image)" when some are),
        "occluded (k of 3 LEDs visible)" (hidden by the scene), "too faint" (all 3 seen
        but one's core peak < 3× read noise). Pairs the simulator sees no reason
        against are absent.
    timings_s : {"render": total seconds, "raster": GL + warp, "water": water + LEDs +
        sensor}
    camera_truth : camera node id -> the chain's truth when that camera captured, for
        the cameras rendered on a shape of their own (``simulate_chain(camera_shapes=)``:
        asynchronous capture); ``truth`` is then the chain at the frame set's reference time
    """

    frames: list[Frame]
    truth: ChainTruth
    led_truth: dict[int, LedTruth]
    timings_s: dict[str, float] = field(default_factory=dict)
    link_truth: dict[tuple[int, int], str] = field(default_factory=dict)
    camera_truth: dict[int, ChainTruth] = field(default_factory=dict)


def leds_in_view(
    scene: ChainScene,
    cam_node: int,
    depth_m: np.ndarray,
    water: WaterModel | None = None,
    *,
    max_range_m: float | None = None,
    dark_leds: frozenset[tuple[int, int]] = frozenset(),
) -> LedTruth:
    """Project the LEDs of the nodes ahead of ``cam_node`` and test them against depth.

    Candidates are the LEDs of nodes ``cam_node + 1 ... cam_node + VIEWS_AHEAD + 1``
    plus any LED of a later node within ``max_range_m`` (default the scene's cull
    radius), that lie in front of the camera and inside the image. An LED is visible
    when at least `LED_VISIBLE_MIN_SAMPLES` of the 3×3 depth samples round its pixel are
    no-hit or no nearer than its depth minus `LED_DEPTH_TOLERANCE_M`. LEDs in
    ``dark_leds`` ((node id, LED index): a fault) emit nothing and are never visible.
    """
    chain = scene.chain
    camera = scene.camera_of(cam_node)
    max_range = scene.cull_radius_m if max_range_m is None else float(max_range_m)
    cam_from_world = invert_pose(scene.world_from_cam(cam_node))
    cam_position = scene.world_from_cam(cam_node)[:3, 3]
    rows: dict[str, list] = {name: [] for name in _LED_FIELDS if name != "core_peak_dn"}
    ahead = constants.VIEWS_AHEAD + 1
    for j in range(cam_node + 1, chain.node_count):
        world_from_node = scene.world_from_node[j]
        distance = np.linalg.norm(world_from_node[:3, 3] - cam_position)
        if j > cam_node + ahead and distance > max_range:
            continue
        node = chain.nodes[j]
        leds_world = transform_points(world_from_node, node.led_positions_in_node)
        leds_cam = transform_points(cam_from_world, leds_world)
        in_front = leds_cam[:, 2] > 1e-3
        if not np.any(in_front):
            continue
        uv = camera.project(np.where(in_front[:, None], leds_cam, np.nan))
        inside = in_front & camera.in_image(uv)
        to_camera = cam_position - leds_world
        ranges = np.linalg.norm(to_camera, axis=1)
        normal_world = -world_from_node[:3, 0]  # the LEDs face the base: −x of their node
        cos_angle = (to_camera @ normal_world) / ranges
        emission = led_emission_factor(cos_angle)
        for k in np.flatnonzero(inside & (emission > 0)):
            rows["node_ids"].append(j)
            rows["led_index"].append(k)
            rows["pixels_uv"].append(uv[k])
            rows["depth_m"].append(leds_cam[k, 2])
            rows["range_m"].append(ranges[k])
            dark = (j, int(k)) in dark_leds
            rows["visible"].append(not dark and _depth_test(depth_m, uv[k], leds_cam[k, 2]))
            rows["intensity_rgb"].append(node.led_colours[k].rgb * node.led_intensity * emission[k] * (not dark))
    intensity_rgb = np.array(rows["intensity_rgb"], dtype=float).reshape(-1, 3)
    range_m = np.array(rows["range_m"], dtype=float)
    visible = np.array(rows["visible"], dtype=bool)
    peak = led_core_peak(range_m, intensity_rgb, water or WaterModel(0.0), camera.fx)
    dominant = np.argmax(intensity_rgb, axis=1) if len(intensity_rgb) else np.zeros(0, dtype=int)
    core_peak_dn = 255.0 * peak[np.arange(len(peak)), dominant] * visible
    return LedTruth(
        node_ids=np.array(rows["node_ids"], dtype=int),
        led_index=np.array(rows["led_index"], dtype=int),
        pixels_uv=np.array(rows["pixels_uv"], dtype=float).reshape(-1, 2),
        depth_m=np.array(rows["depth_m"], dtype=float),
        range_m=range_m,
        visible=visible,
        intensity_rgb=intensity_rgb,
        core_peak_dn=core_peak_dn,
    )


def link_reasons(cam_node: int, leds: LedTruth, node_count: int) -> dict[tuple[int, int], str]:
    """Why the simulator knows node j's triplet cannot be measured from ``cam_node``.

    For j = cam_node + 1 … cam_node + VIEWS_AHEAD (see `SimulatedChain.link_truth`).
    """
    reasons: dict[tuple[int, int], str] = {}
    faint_dn = FAINT_PEAK_READ_NOISES * READ_NOISE_DN
    for j in range(cam_node + 1, min(cam_node + constants.VIEWS_AHEAD, node_count - 1) + 1):
        mine = leds.node_ids == j
        shown = mine & leds.visible
        in_image, unhidden = int(mine.sum()), int(shown.sum())
        if in_image == 0:
            reasons[(cam_node, j)] = "out of view"
        elif unhidden < 3 and unhidden == in_image:
            reasons[(cam_node, j)] = f"out of view ({in_image} of 3 LEDs in the image)"
        elif unhidden < 3:
            reasons[(cam_node, j)] = f"occluded ({unhidden} of 3 LEDs visible)"
        elif np.min(leds.core_peak_dn[shown]) < faint_dn:
            reasons[(cam_node, j)] = "too faint"
    return reasons


def _depth_test(depth_m: np.ndarray, uv: np.ndarray, led_depth_m: float) -> bool:
    height, width = depth_m.shape
    u, v = int(round(uv[0])), int(round(uv[1]))
    patch = depth_m[max(v - 1, 0):min(v + 2, height), max(u - 1, 0):min(u + 2, width)]
    clear = (patch <= 0.0) | (patch >= led_depth_m - LED_DEPTH_TOLERANCE_M)
    needed = min(LED_VISIBLE_MIN_SAMPLES, (patch.size + 1) // 2)  # fewer samples at the border
    return bool(clear.sum() >= needed)


def render_view(
    scene: ChainScene,
    cam_node: int,
    water: WaterModel,
    rng: np.random.Generator,
    *,
    view: ViewFaults | None = None,
    fault_rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, LedTruth, dict[str, float]]:
    """One camera's frame: render, water, LEDs, sensor.

    ``view`` (render.faults) changes the view: dark LEDs, a plume's water, clutter
    hiding part of the image, reflections (drawn with ``fault_rng``, so faults never
    change the sensor noise of the rest).

    Returns
    -------
    image_rgb : (H, W, 3) uint8, linear
    led_truth : the LEDs projected into this image
    timings_s : {"raster": .., "water": ..}
    """
    t0 = time.perf_counter()
    colour, depth = scene.render(cam_node)
    t1 = time.perf_counter()
    if view is not None and view.water is not None:
        water = view.water
    if view is not None and view.hidden_from_u is not None:
        u0 = int(np.clip(np.ceil(view.hidden_from_u), 0, colour.shape[1]))
        colour[:, u0:] = CLUTTER_REFLECTANCE  # a dark object close in front of the lens
        depth[:, u0:] = CLUTTER_DEPTH_M
    range_m = scene.range_m(depth, cam_node)
    camera = scene.camera_of(cam_node)
    radiance = apply_water(colour, range_m, water, lamp_at_camera=True)
    truth = leds_in_view(scene, cam_node, depth, water, dark_leds=view.dark_leds if view else frozenset())
    shown = truth.visible
    if np.any(shown):
        leds_in_cam = truth.pixels_uv[shown]
        rays = camera.unproject(leds_in_cam)
        jac = camera.project_jacobian(rays)[:, :, :2]  # d(uv)/d(x, y) at z = 1
        add_leds(
            radiance, range_m, leds_in_cam, truth.range_m[shown], truth.intensity_rgb[shown],
            water, camera.fx, pixels_per_rad=jac,
        )
    if view is not None and view.reflections:
        add_reflections(radiance, range_m, truth.pixels_uv[shown], truth.range_m[shown], truth.intensity_rgb[shown],
                        water, camera, fault_rng or np.random.default_rng([cam_node, 7]))
    image = apply_sensor(radiance, rng)
    t2 = time.perf_counter()
    return image, truth, {"raster": t1 - t0, "water": t2 - t1}


def simulate_chain(
    chain: ChainSpec,
    shape: TetherShape,
    water: WaterModel,
    rng: np.random.Generator,
    *,
    progress: bool = True,
    camera_ids: list[int] | None = None,
    faults: FaultPlan | None = None,
    fault_seed: int = 0,
    clamp_errors: tuple[np.ndarray, np.ndarray] | None = None,
    node_cameras: dict[int, CameraModel] | None = None,
    camera_shapes: dict[int, TetherShape] | None = None,
    msaa_samples: int = MSAA_SAMPLES,
) -> SimulatedChain:
    """Render every node camera of ``chain`` on ``shape`` through ``water``.

    Parameters
    ----------
    chain : ChainSpec; shape : TetherShape, at least as long as the chain's tether; water : WaterModel
    rng : numpy.random.Generator, the only randomness (sensor noise): same seed, same frames
    progress : show a tqdm progress bar
    camera_ids : render only these cameras (default: every node with a camera)
    faults : what faults do to each view (render.faults); the frame faults (dead
        cameras, corrupt frames, ...) are applied by the caller to the returned frames
    fault_seed : seeds the faults' own randomness (reflections), per camera
    clamp_errors : ((N,) arc-length offset, m, (N,) roll about the tether, rad) of each
        node's clamp from the design (render.hardware), or None
    node_cameras : node id -> that node's camera as built (render.hardware.built_cameras):
        its view is rendered through it, while its frame carries ``chain.camera``, the
        calibration the localiser believes; None: every node is ``chain.camera``
    camera_shapes : camera node id -> the tether at that camera's own capture time
        (asynchronous capture): its pose and all it sees are rendered on that shape, one
        camera per shape; ``shape`` is then the reference time's (``truth``) and the rest's
    msaa_samples : raster samples per pixel: 4 (pyrender's anti-aliasing) or 0 (`ChainScene`)

    Returns
    -------
    SimulatedChain
    """
    if not isinstance(rng, np.random.Generator):
        raise ConfigError("simulate_chain needs a numpy.random.Generator (np.random.default_rng(seed))")
    if shape.length_m < chain.length_m * (1.0 - 1e-3):  # the dense polyline's chords run short
        raise ConfigError(
            f"tether shape is {shape.length_m:g} m long, shorter than the chain's {chain.length_m:g} m"
        )
    from tqdm import tqdm

    t_start = time.perf_counter()
    world_from_node = node_poses_on(chain, shape, clamp_errors)
    truth = ChainTruth(world_from_node=world_from_node, arc_lengths_m=chain.arc_lengths_m)
    cameras = chain.camera_ids() if camera_ids is None else list(camera_ids)
    _check_cameras(chain, cameras)
    frames: list[Frame] = []
    led_truth: dict[int, LedTruth] = {}
    link_truth: dict[tuple[int, int], str] = {}
    timings = {"raster": 0.0, "water": 0.0}
    camera_truth: dict[int, ChainTruth] = {}
    with ChainScene(chain, shape, world_from_node, cameras=node_cameras, msaa_samples=msaa_samples) as scene:
        for k in tqdm(cameras, desc="render", unit="view", disable=not progress):
            if camera_shapes and k in camera_shapes:  # this camera's own capture time
                own = node_poses_on(chain, camera_shapes[k], clamp_errors)
                scene.move_chain(camera_shapes[k], own)
                camera_truth[k] = ChainTruth(world_from_node=own, arc_lengths_m=chain.arc_lengths_m)
            view = faults.view(k, water) if faults is not None else None
            if view is not None and view.hide_sheath:
                split = sheath_split_u(scene.shape, scene.world_from_cam(k), chain.camera, float(chain.arc_lengths_m[k]),
                                       chain.spacing_m)
                view = dataclasses.replace(view, hidden_from_u=split)
            image, leds, times = render_view(scene, k, water, rng, view=view,
                                             fault_rng=np.random.default_rng([fault_seed, 7, k]))
            frames.append(Frame(node_id=k, image_rgb=image, camera=chain.camera))
            led_truth[k] = leds
            link_truth.update(link_reasons(k, leds, chain.node_count))
            for key, value in times.items():
                timings[key] += value
    timings["render"] = time.perf_counter() - t_start
    log.info(
        "rendered %d views in %.2f s (raster %.2f s, water %.2f s)",
        len(frames), timings["render"], timings["raster"], timings["water"],
    )
    return SimulatedChain(
        frames=frames, truth=truth, led_truth=led_truth, timings_s=timings, link_truth=link_truth,
        camera_truth=camera_truth,
    )


def _check_cameras(chain: ChainSpec, cameras: list[int]) -> None:
    for k in cameras:
        if not (0 <= k < chain.node_count and chain.nodes[k].has_camera):
            raise ConfigError(f"node {k} has no camera")


def node_poses_on(chain: ChainSpec, shape: TetherShape, clamp_errors: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> np.ndarray:
    """(N, 4, 4) ``world_from_node`` of every node clamped on ``shape``, with each
    clamp's arc-length offset and roll (`simulate_chain`'s ``clamp_errors``) if given."""
    if clamp_errors is None:
        return chain.world_from_base @ shape.node_poses(chain.arc_lengths_m)
    offsets, roll = clamp_errors
    arc = np.clip(chain.arc_lengths_m + offsets, 0.0, shape.length_m)
    rolled = [make_pose(rotation_from_rotvec(np.array([r, 0.0, 0.0])), np.zeros(3)) for r in roll]
    return chain.world_from_base @ shape.node_poses(arc) @ np.array(rolled)
