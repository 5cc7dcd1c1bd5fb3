"""A synthetic node bench with known truth, for `calib.node` (test and demo).

The bench of `calib.node`'s procedure, ray-cast like `calib.synth`: the board is the
world frame (z = 0 on the printed face, the cameras at z < 0); the node stands beside
and in front of it with its camera turned to the board; the reference camera stands
behind the node. The node's back face is a dark disc (it hides the board behind it);
the LEDs are added with `render.water.add_leds` in clear water (air) and the sensor
is `render.water.apply_sensor`. The true node has manufacturing errors: LEDs moved by
up to ``led_error_m`` per axis, the camera mount by ``cam_error_m`` and
``cam_error_rad``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.boards import BoardSpec
from calib.node import BenchShot
from calib.synth import BoardTexture, RayGrid, cast_board, downsample, ray_grid
from camchain.camera import CameraModel, rpi_v2_camera
from camchain.errors import CalibrationError
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec, transform_points
from camchain.spec import DEFAULT_DESIGN, NodeSpec, default_node_spec

BENCH_LED_INTENSITY = 0.25  # LEDs dimmed (PWM) on the bench so the cores do not clip
ROOM_LIGHT = 0.9  # radiance of white paper, full-scale units
BODY_ALBEDO = 0.08
DEFAULT_BENCH_BOARD = "chessboard:9x6:0.04"  # 400 x 280 mm: fits on A3


@dataclass(frozen=True)
class Bench:
    """What the synthetic bench was: truth, cameras and every shot."""

    truth: NodeSpec
    node_camera: CameraModel
    reference_camera: CameraModel
    board: BoardSpec
    shots: tuple[BenchShot, ...]
    world_from_node: tuple[np.ndarray, ...]
    world_from_ref: np.ndarray


def perturbed_node(nominal: NodeSpec, rng: np.random.Generator, *, led_error_m: float = 0.0008,
                   cam_error_m: float = 0.002, cam_error_rad: float = 0.017) -> NodeSpec:
    """The as-built node: the design with uniform random manufacturing errors."""
    leds = nominal.led_positions_in_node + rng.uniform(-led_error_m, led_error_m, (3, 3))
    tweak = make_pose(rotation_from_rotvec(rng.uniform(-cam_error_rad, cam_error_rad, 3)),
                      rng.uniform(-cam_error_m, cam_error_m, 3))
    return NodeSpec(leds, nominal.led_colours, nominal.node_from_cam @ tweak,
                    nominal.body_radius_m, nominal.body_length_m, nominal.led_intensity)


def _look_at(position: np.ndarray, target: np.ndarray, down: np.ndarray) -> np.ndarray:
    """world_from_cam (optical frame: z to the target, y as near ``down`` as it can)."""
    z = target - position
    z /= np.linalg.norm(z)
    y = down - (down @ z) * z
    y /= np.linalg.norm(y)
    return make_pose(np.column_stack([np.cross(y, z), y, z]), position)


def _node_pose(truth: NodeSpec, cam_position: np.ndarray, target: np.ndarray, jitter: np.ndarray) -> np.ndarray:
    """world_from_node with the node's camera at ``cam_position`` looking near ``target``."""
    world_from_cam = _look_at(cam_position, target, np.array([0.0, 1.0, 0.0]))
    world_from_cam = world_from_cam @ make_pose(rotation_from_rotvec(jitter), np.zeros(3))
    return world_from_cam @ invert_pose(truth.node_from_cam)


def _cast_disc(grid: RayGrid, cam_from_world: np.ndarray, centre: np.ndarray, normal: np.ndarray,
               radius: float) -> np.ndarray:
    """(H·s, W·s) range to a disc (0 where missed)."""
    centre_c = transform_points(cam_from_world, centre[None])[0]
    normal_c = cam_from_world[:3, :3] @ normal
    denom = grid.rays @ normal_c
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (centre_c @ normal_c) / denom
    hit_points = grid.rays * t[..., None]
    inside = np.linalg.norm(hit_points - centre_c, axis=-1) <= radius
    hit = np.isfinite(t) & (t > 0) & inside
    return np.where(hit, t * np.linalg.norm(grid.rays, axis=-1), 0.0)


def render_shot(
    grid: RayGrid, texture: BoardTexture, world_from_cam: np.ndarray, rng: np.random.Generator,
    *, node: NodeSpec | None = None, world_from_node: np.ndarray | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of the bench seen by a camera; with a node, its back
    face hides what is behind it and its lit LEDs are added."""
    from render.water import OPTICS_PSF_SIGMA_PX, WaterModel, add_leds, apply_sensor, led_emission_factor

    cam_from_world = invert_pose(world_from_cam)
    albedo, _, board_range = cast_board(grid, texture, cam_from_world)
    colour = albedo * ROOM_LIGHT
    if node is not None and world_from_node is not None:
        back_x = world_from_node[:3, 0]
        centre = transform_points(world_from_node, np.array([[-node.body_length_m / 2, 0.0, 0.0]]))[0]
        disc_range = _cast_disc(grid, cam_from_world, centre, back_x, node.body_radius_m)
        front = (disc_range > 0) & ((board_range == 0) | (disc_range < board_range))
        colour = np.where(front, BODY_ALBEDO * ROOM_LIGHT, colour)
    radiance = np.repeat(downsample(colour, grid.supersample)[..., None], 3, axis=2).astype(np.float32)
    radiance = cv2.GaussianBlur(radiance, (0, 0), OPTICS_PSF_SIGMA_PX)
    if node is not None and world_from_node is not None:
        leds_in_cam = transform_points(cam_from_world @ world_from_node, node.led_positions_in_node)
        to_cam = -leds_in_cam / np.linalg.norm(leds_in_cam, axis=1, keepdims=True)
        led_normal_in_cam = -(cam_from_world @ world_from_node)[:3, 0]
        factor = led_emission_factor(to_cam @ led_normal_in_cam)
        intensity = np.array([c.rgb for c in node.led_colours]) * BENCH_LED_INTENSITY * factor[:, None]
        uv = grid.camera.project(leds_in_cam)
        jac = grid.camera.project_jacobian(leds_in_cam / leds_in_cam[:, 2:3])[:, :, :2]
        add_leds(radiance, None, uv, np.linalg.norm(leds_in_cam, axis=1), intensity,
                 WaterModel(turbidity_per_m=0.0), grid.camera.fx, pixels_per_rad=jac)
    return apply_sensor(radiance, rng)


def _visible(camera: CameraModel, cam_from_world: np.ndarray, points: np.ndarray, margin_px: float) -> bool:
    in_cam = transform_points(cam_from_world, points)
    return bool(np.all(in_cam[:, 2] > 0.05) and np.all(camera.in_image(camera.project(in_cam), margin_px)))


def _board_clear_of_node(camera: CameraModel, cam_from_world: np.ndarray, corners: np.ndarray,
                         node: NodeSpec, world_from_node: np.ndarray) -> bool:
    """No board corner within the image of the node body (both end discs, with margin)."""
    uv = camera.project(transform_points(cam_from_world, corners))
    for x in (-node.body_length_m / 2, node.body_length_m / 2):
        centre = transform_points(cam_from_world @ world_from_node, np.array([[x, 0.0, 0.0]]))[0]
        radius_px = camera.fx * (node.body_radius_m + 0.01) / centre[2]
        if np.any(np.linalg.norm(uv - camera.project(centre[None])[0], axis=1) < radius_px):
            return False
    return True


def synthesise_bench(
    shots: int = 6,
    seed: int = 0,
    *,
    board: BoardSpec | None = None,
    node_camera: CameraModel | None = None,
    reference_camera: CameraModel | None = None,
    supersample: int = 2,
    truth: NodeSpec | None = None,
    node_id: int = 0,
    design: str = DEFAULT_DESIGN,
) -> Bench:
    """Render ``shots`` bench shots of a perturbed node with known truth.

    Defaults: 9x6 chessboard of 40 mm squares; node camera the RPi v2 in air at
    640x480; reference camera the RPi v2 in air at 1280x960 (fx ≈ 1060 px); the node
    is node ``node_id`` of ``design`` (its LED colour code), perturbed.
    """
    rng = np.random.default_rng(seed)
    board = board or BoardSpec.parse(DEFAULT_BENCH_BOARD)
    node_camera = node_camera or rpi_v2_camera(in_water=False)
    reference_camera = reference_camera or rpi_v2_camera((1280, 960), in_water=False)
    truth = truth or perturbed_node(default_node_spec(node_id, design=design), rng)
    corners = board.object_points()
    centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    world_from_ref = _look_at(np.array([-0.15, centre[1], -0.95]), np.array([0.05, centre[1], -0.2]),
                              np.array([0.0, 1.0, 0.0]))
    ref_from_world = invert_pose(world_from_ref)
    texture = BoardTexture.of(board)
    node_grid = ray_grid(node_camera, supersample)
    ref_grid = ray_grid(reference_camera, supersample)
    poses, images = [], []
    for _ in range(100 * shots):
        if len(poses) == shots:
            break
        cam_position = np.array([-0.10, centre[1], -0.45]) + rng.uniform(-0.03, 0.03, 3)
        world_from_node = _node_pose(truth, cam_position, centre, rng.uniform(-0.2, 0.2, 3))
        cam_from_world = invert_pose(world_from_node @ truth.node_from_cam)
        leds_world = transform_points(world_from_node, truth.led_positions_in_node)
        facing = (world_from_ref[:3, 3] - leds_world.mean(axis=0)) @ (-world_from_node[:3, 0])
        if not (facing > 0 and _visible(node_camera, cam_from_world, corners, 10)
                and _visible(reference_camera, ref_from_world, np.vstack([corners, leds_world]), 10)
                and _board_clear_of_node(reference_camera, ref_from_world, corners, truth, world_from_node)):
            continue
        node_image = render_shot(node_grid, texture, invert_pose(cam_from_world), rng)
        reference_image = render_shot(ref_grid, texture, world_from_ref, rng, node=truth,
                                      world_from_node=world_from_node)
        poses.append(world_from_node)
        images.append(BenchShot(f"shot{len(poses):02d}", node_image, reference_image))
    if len(poses) < shots:
        raise CalibrationError(f"could only place {len(poses)} of {shots} bench shots")
    return Bench(truth, node_camera, reference_camera, board, tuple(images), tuple(poses), world_from_ref)
