"""Shared fakes for the tests: synthetic LED images with known centroids.

These images are drawn analytically (Gaussian spots at projected LED positions), not
rendered: they test detection and geometry in isolation from the simulator.
"""

from __future__ import annotations

import numpy as np

from camchain.camera import CameraModel
from camchain.frames import Frame
from camchain.geometry import invert_pose, transform_points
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
