"""Why a node ahead was not seen, predicted from the estimate alone (no ground truth):
out of view, behind a nearer node, or too faint."""

from __future__ import annotations

import numpy as np

from camchain.camera import CameraModel
from camchain.geometry import invert_pose, transform_points
from camchain.graph.solve import ChainEstimate
from camchain.spec import ChainSpec

NEAR_BLOB_PX = 6.0  # a detected blob this close to a predicted LED counts as "seen"


def diagnose_unseen(
    i: int,
    j: int,
    chain: ChainSpec,
    estimate: ChainEstimate,
    camera: CameraModel,
    blobs_uv_px: np.ndarray,
) -> tuple[int, str]:
    """(LEDs with a blob near their predicted pixel, reason) for camera ``i`` not
    finding node ``j``.

    blobs_uv_px : (N, 2) every blob the camera detected, pixels
    """
    if i not in estimate.world_from_node or j not in estimate.world_from_node:
        return 0, "not detected (no estimate to predict where it should be)"
    world_from_cam = estimate.world_from_node[i] @ chain.nodes[i].node_from_cam
    cam_from_world = invert_pose(world_from_cam)
    leds_world = transform_points(estimate.world_from_node[j], chain.nodes[j].led_positions_in_node)
    leds_cam = transform_points(cam_from_world, leds_world)
    uv = camera.project(leds_cam)
    inside = camera.in_image(uv) & (leds_cam[:, 2] > 0)
    if not inside.any():
        return 0, "out of view"
    near = 0
    for p in uv[inside]:
        if len(blobs_uv_px) and np.min(np.linalg.norm(blobs_uv_px - p, axis=1)) < NEAR_BLOB_PX:
            near += 1
    if hidden_by_chain(world_from_cam[:3, 3], leds_world, i, j, chain, estimate):
        return near, "occluded (behind a nearer node)"
    if inside.sum() < 3:
        return near, "partly out of view"
    return near, "too faint" if near > 0 else "too faint or occluded"


def hidden_by_chain(
    camera_world: np.ndarray,
    leds_world: np.ndarray,
    i: int,
    j: int,
    chain: ChainSpec,
    estimate: ChainEstimate,
) -> bool:
    """True if every LED's line of sight passes through an intermediate node's body."""
    blocked = np.zeros(len(leds_world), dtype=bool)
    for m in range(i + 1, j):
        pose = estimate.world_from_node.get(m)
        if pose is None:
            continue
        spec = chain.nodes[m]
        # Closest approach of each sight line to the node's centre, vs the body radius.
        for k, led in enumerate(leds_world):
            d = led - camera_world
            t = np.clip(np.dot(pose[:3, 3] - camera_world, d) / np.dot(d, d), 0.0, 1.0)
            gap = np.linalg.norm(camera_world + t * d - pose[:3, 3])
            if gap < spec.body_radius_m:
                blocked[k] = True
    return bool(blocked.all())
