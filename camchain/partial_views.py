"""Partial views: LEDs of a node a camera saw without a whole triplet, found where the
refined chain predicts them (camchain.vision.associate), so that a node with one LED
dead or hidden still helps as two bearings instead of dropping out of the chain.

Part of the pipeline (camchain.pipeline): after the first per-LED refinement, predict
every unexplained link's LED pixels from the estimate, match blobs, and refine again
with those observations. A node no triplet reached starts from the interpolation of
its neighbours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camchain.frames import Frame
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec, rotvec_from_rotation, transform_points
from camchain.graph.bundle import LedObservation
from camchain.graph.solve import ChainEstimate
from camchain.spec import ChainSpec
from camchain.vision.associate import associate_predicted
from camchain.vision.observe import CameraObservation

GATE_SIGMAS = 3.0
MIN_GATE_PX, MAX_GATE_PX = 4.0, 20.0
INTERPOLATED_SIGMA_M = 0.05  # position σ assumed for a node placed between its neighbours


@dataclass
class PartialViews:
    """LED observations found by prediction, and the nodes they add.

    observations : the matched LEDs
    links : (camera, node) -> how many LEDs matched
    initial_world_from_node : node id -> (4, 4) start pose of nodes not yet estimated
    """

    observations: list[LedObservation]
    links: dict[tuple[int, int], int]
    initial_world_from_node: dict[int, np.ndarray]


def _interpolated(estimate: ChainEstimate, node: int, spacing_m: float) -> np.ndarray | None:
    """A start pose for ``node`` between its nearest estimated neighbours a < node < b
    (each within two nodes): the cubic Hermite curve through their positions along
    their tangents (node x axes) for the position, the geodesic between their
    rotations for the rotation."""
    lower = next((n for n in (node - 1, node - 2) if n in estimate.world_from_node), None)
    upper = next((n for n in (node + 1, node + 2) if n in estimate.world_from_node), None)
    if lower is None or upper is None:
        return None
    pa, pb = estimate.world_from_node[lower], estimate.world_from_node[upper]
    u = (node - lower) / (upper - lower)
    span = (upper - lower) * spacing_m
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    position = h00 * pa[:3, 3] + h10 * span * pa[:3, 0] + h01 * pb[:3, 3] + h11 * span * pb[:3, 0]
    rotation = pa[:3, :3] @ rotation_from_rotvec(u * rotvec_from_rotation(pa[:3, :3].T @ pb[:3, :3]))
    return make_pose(rotation, position)


def find_partial_views(
    chain: ChainSpec,
    estimate: ChainEstimate,
    observations: dict[int, CameraObservation],
    frames: dict[int, Frame],
    unexplained: list[tuple[int, int]],
) -> PartialViews:
    """Match the LEDs of every ``unexplained`` (camera, node) link by prediction."""
    found = PartialViews([], {}, {})
    claimed: dict[int, set[int]] = {}  # camera -> blobs matched here: one node each
    for i, j in sorted(unexplained):
        if i not in observations or i not in estimate.world_from_node or i not in frames:
            continue
        pose_j = estimate.world_from_node.get(j)
        sigma_m = float(np.sqrt(np.trace(estimate.position_cov_world[j]))) if pose_j is not None else INTERPOLATED_SIGMA_M
        if pose_j is None:
            pose_j = found.initial_world_from_node.get(j)
            if pose_j is None:
                pose_j = _interpolated(estimate, j, chain.spacing_m)
        if pose_j is None or not np.isfinite(sigma_m):
            continue
        camera = frames[i].camera
        cam_from_world = invert_pose(estimate.world_from_node[i] @ chain.nodes[i].node_from_cam)
        leds_cam = transform_points(cam_from_world, transform_points(pose_j, chain.nodes[j].led_positions_in_node))
        if np.any(leds_cam[:, 2] < 0.05):
            continue
        uv = camera.project(leds_cam)
        uv[~camera.in_image(uv)] = np.nan
        gate = float(np.clip(GATE_SIGMAS * sigma_m * camera.fx / np.median(leds_cam[:, 2]), MIN_GATE_PX, MAX_GATE_PX))
        obs = observations[i]
        used = {b for trip in obs.triplets for b in trip.blob_index} | claimed.setdefault(i, set())
        matches = associate_predicted(obs.detections, uv, chain.nodes[j].led_colours, gate, used)
        if not matches:
            continue
        claimed[i].update(matches.values())
        if j not in estimate.world_from_node:
            found.initial_world_from_node[j] = pose_j
        found.links[(i, j)] = len(matches)
        for k, b in sorted(matches.items()):
            blob = obs.detections.blobs[b]
            found.observations.append(LedObservation(i, j, k, np.asarray(blob.uv_px, dtype=float), float(blob.sigma_px)))
    return found
