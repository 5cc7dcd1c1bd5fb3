"""Shared fakes for the tests: synthetic LED images with known centroids.

These images are drawn analytically (Gaussian spots at projected LED positions), not
rendered: they test detection and geometry in isolation from the simulator.
"""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np

from camchain.camera import CameraModel
from camchain.frames import Frame
from camchain.geometry import invert_pose, transform_points
from camchain.graph.bundle import LedObservation, gtsam_calibration
from camchain.graph.solve import pose3
from camchain.spec import ChainSpec, LedColour


def draw_spots(
    camera: CameraModel,
    uv_px: np.ndarray,
    colours: list[LedColour],
    *,
    peak_dn: float = 180.0,
    sigma_px: float = 1.2,
    background_dn: float = 8.0,
    read_noise_dn: float = 1.5,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 image with one Gaussian spot per LED (its centre is exact)."""
    rng = rng or np.random.default_rng(0)
    img = np.full((camera.height, camera.width, 3), background_dn, dtype=float)
    vv, uu = np.mgrid[0 : camera.height, 0 : camera.width]
    for (u, v), colour in zip(uv_px, colours):
        r = int(np.ceil(5 * sigma_px))
        u0, v0 = int(round(u)), int(round(v))
        sl = (slice(max(v0 - r, 0), v0 + r + 1), slice(max(u0 - r, 0), u0 + r + 1))
        g = np.exp(-((uu[sl] - u) ** 2 + (vv[sl] - v) ** 2) / (2 * sigma_px**2))
        img[sl] += peak_dn * g[:, :, None] * colour.rgb[None, None, :]
    img += rng.normal(0.0, read_noise_dn, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def synthetic_chain_frames(
    chain: ChainSpec,
    world_from_node: np.ndarray,
    *,
    rng: np.random.Generator,
    peak_at_1m_dn: float = 200.0,
) -> list[Frame]:
    """One synthetic frame per camera: the LEDs of the next four nodes, brightness ∝ 1/z²."""
    frames = []
    camera = chain.camera
    for i in chain.camera_ids():
        cam_from_world = invert_pose(world_from_node[i] @ chain.nodes[i].node_from_cam)
        uvs, cols, peaks = [], [], []
        for j in range(i + 1, min(i + 5, chain.node_count)):
            leds = transform_points(cam_from_world @ world_from_node[j], chain.nodes[j].led_positions_in_node)
            if np.any(leds[:, 2] <= 0.05):
                continue
            uv = camera.project(leds)
            hidden = _hidden(world_from_node, i, j, chain, cam_from_world)
            for p, z, c, h in zip(uv, leds[:, 2], chain.nodes[j].led_colours, hidden):
                if camera.in_image(p[None], margin_px=4)[0] and not h:
                    uvs.append(p)
                    cols.append(c)
                    peaks.append(min(peak_at_1m_dn / z**2, 240.0))
        img = np.full((camera.height, camera.width, 3), 8.0)
        for p, c, pk in zip(uvs, cols, peaks):
            img = np.maximum(img, draw_spots(camera, p[None], [c], peak_dn=pk, read_noise_dn=0.0,
                                             background_dn=8.0).astype(float))
        img += rng.normal(0.0, 1.5, img.shape)
        frames.append(Frame(i, np.clip(np.round(img), 0, 255).astype(np.uint8), camera))
    return frames


def _hidden(world_from_node, i, j, chain, cam_from_world):  # type: ignore[no-untyped-def]
    """(3,) bool: LED sight lines that pass through an intermediate node's body."""
    cam = invert_pose(cam_from_world)[:3, 3]
    leds = transform_points(world_from_node[j], chain.nodes[j].led_positions_in_node)
    hidden = np.zeros(3, dtype=bool)
    for m in range(i + 1, j):
        centre = world_from_node[m][:3, 3]
        for k, led in enumerate(leds):
            d = led - cam
            t = np.clip(np.dot(centre - cam, d) / np.dot(d, d), 0.0, 1.0)
            if np.linalg.norm(cam + t * d - centre) < chain.nodes[m].body_radius_m:
                hidden[k] = True
    return hidden


def true_pixels(
    chain: ChainSpec, poses: np.ndarray, led_offsets: np.ndarray | None = None, *,
    mounts: dict[int, np.ndarray] | None = None, sigma_px: float = 0.3,
) -> list[LedObservation]:
    """Noise-free projections of every LED of the next four nodes in each camera that
    has it in front and inside the image (gtsam's own camera model, so the model is
    exact); the LEDs sit ``led_offsets`` ((N, 3, 3), m) off their calibrated place and the
    cameras on ``mounts`` (node id -> node_from_cam) instead of their spec's."""
    cal = gtsam_calibration(chain.camera)
    out = []
    for cam in chain.camera_ids():
        mount = (mounts or {}).get(cam, chain.nodes[cam].node_from_cam)
        camera = gtsam.PinholeCameraCal3DS2(pose3(poses[cam] @ mount), cal)
        for j in range(cam + 1, min(cam + 5, chain.node_count)):
            for k, p in enumerate(chain.nodes[j].led_positions_in_node):
                p = p + (led_offsets[j, k] if led_offsets is not None else 0.0)
                world = poses[j][:3, :3] @ p + poses[j][:3, 3]
                in_cam = camera.pose().transformTo(world)
                if in_cam[2] < 0.1:
                    continue
                uv = camera.project(world)
                if 0 <= uv[0] < chain.camera.width and 0 <= uv[1] < chain.camera.height:
                    out.append(LedObservation(cam, j, k, np.asarray(uv), sigma_px))
    return out


def axial_chain(length_m: float) -> ChainSpec:
    """Nodes whose middle LED stands 10 cm forward of the ring, on top: the triplet is not
    face-on, so the pixels alone fix each node's tilt and the problem is nearly linear
    at this noise (with the face-on ring and pixels only, the robot's tilt is so weak that
    the spread departs from this local bound along one direction)."""
    base = ChainSpec(length_m=length_m)

    def axial(node):  # type: ignore[no-untyped-def]
        leds = node.led_positions_in_node.copy()
        leds[1] = [leds[1][0] + 0.10, 0.0, 0.045]
        return dataclasses.replace(node, led_positions_in_node=leds)

    return dataclasses.replace(base, nodes=tuple(axial(n) for n in base.nodes))


# --- recordings: a scene frame made by hand, and readers of the files written -------------
def fake_scene_frame(index: int = 0, length_m: float = 3.0, seed: int = 0):  # type: ignore[no-untyped-def]
    """A `SceneFrame` of a straight chain along x with known poses, covariances, links and
    one small image per camera (two blobs, one triplet each): no rendering, no solve."""
    from camchain.camera import rpi_v2_camera
    from camchain.geometry import make_pose
    from camchain.io.scene import CameraView, SceneFrame

    rng = np.random.default_rng(seed)
    chain = ChainSpec(length_m=length_m, camera=rpi_v2_camera((64, 48)))
    poses = {k: make_pose(np.eye(3), [float(k), 0.0, 0.0]) for k in range(chain.node_count)}
    covs = {}
    for k in range(1, chain.node_count):
        a = rng.normal(size=(3, 3)) * 0.01 * k
        covs[k] = a @ a.T + np.eye(3) * 1e-6
    covs[0] = np.eye(3) * 1e-12
    links = [{"from": i, "to": i + 1, "used": True, "reason": "", "leds_detected": 3} for i in range(chain.node_count - 1)]
    links.append({"from": 0, "to": 2, "used": False, "reason": "rejected: occluded", "leds_detected": 1})
    robot = chain.robot_id
    result = {
        "robot": {"id": robot, "error_m": 0.1 + index, "sigma_m": 0.05, "nees": 4.0, "status": "localised"},
        "nodes": [{"id": k, "status": "localised"} for k in range(chain.node_count)],
        "links": links,
    }
    views = tuple(
        CameraView(k, np.full((48, 64, 3), 10 + k, dtype=np.uint8), np.array([[10.0, 12.0], [30.0, 20.0]]),
                   ("RED", "GREEN"), ((k + 1, np.array([[10.0, 12.0], [30.0, 20.0], [20.0, 30.0]])),))
        for k in chain.camera_ids()
    )
    truth = np.stack([poses[k] for k in range(chain.node_count)])
    return SceneFrame(index, chain, result, poses, covs, views, capture_time_s=None,
                      truth_world_from_node=truth, tether_points_m=truth[:, :3, 3])


def rrd_rows(path):  # type: ignore[no-untyped-def]
    """entity path -> list of (frame index, {column: value}) read back from an .rrd file
    with rerun's own reader."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if ":" in n]
        frames = batch.column("frame").to_pylist() if "frame" in batch.schema.names else [None] * batch.num_rows
        for row in range(batch.num_rows):
            out.setdefault(chunk.entity_path, []).append(
                (frames[row], {n: batch.column(n)[row].as_py() for n in names}))
    return out


def mcap_messages(path):  # type: ignore[no-untyped-def]
    """topic -> list of (log time in ns, decoded message), read back with the mcap reader
    (protobuf messages decoded with their embedded schemas, JSON ones parsed)."""
    import json

    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    protobuf = DecoderFactory()
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
            if channel.message_encoding == "json":
                decoded = json.loads(message.data)
            else:
                decoded = protobuf.decoder_for(channel.message_encoding, schema)(message.data)
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def hide_module(monkeypatch, hidden: str) -> None:  # type: ignore[no-untyped-def]
    """Make ``importlib.import_module(hidden)`` fail as if the package were not installed
    (how camchain imports its optional extras)."""
    import importlib

    real = importlib.import_module

    def import_module(name, *args, **kwargs):  # type: ignore[no-untyped-def]
        if name == hidden or name.startswith(hidden + "."):
            raise ImportError(f"No module named {hidden!r}")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(importlib, "import_module", import_module)


def record_fake_frames(recording, path, count: int):  # type: ignore[no-untyped-def]
    """Log ``count`` `fake_scene_frame`s through a writer (``rerun_recording`` or
    ``mcap_recording``) to ``path``; returns the frames."""
    frames = [fake_scene_frame(i) for i in range(count)]
    with recording(path) as log:
        for frame in frames:
            log.log(frame)
    return frames

def small_rendered_run(out, *, seed: int, design: str = "ring70-peek"):
    """``camchain run --out out`` of a small chain (4 m, 5 nodes, 320x240 frames): a
    rendered frame set and its result, in a few seconds."""
    from camchain.cli.main import main

    assert main(["run", "--length", "4", "--resolution", "320x240", "--seed", str(seed), "--out", str(out),
                 "--node-design", design, "--no-progress"]) == 0
    return out


def jpeg_4_4_4_q99() -> list[int]:
    """cv2.imwrite flags of the JPEG `camchain dataset check` accepts without a warning
    (4:4:4, quality 99): stronger compression loses faint LEDs and their colour codes."""
    import cv2

    return [cv2.IMWRITE_JPEG_QUALITY, 99, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]


def draw_sheath(camera: CameraModel, node_from_cam: np.ndarray, curvature_per_m: np.ndarray, span_m: float = 1.0,
                *, level_dn: float = 200.0, read_noise_dn: float = 1.5, supersample: int = 4,
                rng: np.random.Generator | None = None) -> np.ndarray:
    """(H, W, 3) uint8 image of a yellow tube of the tether's radius on black, leaving
    the node along its axis with the given curvature (`camchain.vision.sheath_span`'s
    model), drawn far to near as quads between consecutive outline points (its own
    occlusion right), ``supersample``× anti-aliased, with Gaussian read noise."""
    import cv2

    from camchain import constants
    from camchain.vision import sheath_span

    rng = rng or np.random.default_rng(0)
    s = np.linspace(0.0, span_m, 2000)
    points, tangents = sheath_span.span_curve(np.asarray(curvature_per_m, dtype=float), span_m, s)
    cam_from_node = invert_pose(node_from_cam)
    edges = sheath_span.silhouette_edges(transform_points(cam_from_node, points), tangents @ cam_from_node[:3, :3].T,
                                         constants.TETHER_RADIUS_M)
    ok = np.all(edges[..., 2] > 1e-3, axis=1)
    uv = np.full((len(s), 2, 2), np.nan)
    uv[ok] = camera.project(edges[ok].reshape(-1, 3)).reshape(-1, 2, 2)
    big = np.zeros((camera.height * supersample, camera.width * supersample), np.uint8)
    order = np.flatnonzero(np.all(np.isfinite(uv), axis=(1, 2)))[::-1]
    half = (supersample - 1) / 2.0  # pixel centres of the fine grid
    for k0, k1 in zip(order[:-1], order[1:]):
        quad = np.array([uv[k0, 0], uv[k0, 1], uv[k1, 1], uv[k1, 0]]) * supersample + half
        if np.all(np.abs(quad) < 1e5):
            cv2.fillConvexPoly(big, np.round(quad).astype(np.int32), int(level_dn), lineType=cv2.LINE_AA)
    grey = cv2.resize(big, (camera.width, camera.height), interpolation=cv2.INTER_AREA).astype(float)
    grey = np.clip(grey + rng.normal(0.0, read_noise_dn, grey.shape), 0, 255)
    return np.dstack([grey, grey, 0.1 * grey]).astype(np.uint8)
