"""Fallback at corners: place the next node from the yellow tether sheath.

When a camera sees no LED triplet ahead (the tether went round a pillar), its image
still shows the yellow sheath leaving the node (thesis §5, "the last node that can be
localised ... search[es] for the tether (yellow sheath) ... from its shape and its
known length, the approximate location of the next node"). We model the span to the
next node as a circular arc: it leaves node i's centre along node i's axis, bends with
curvature κ towards direction φ (about the axis), and has the known arc length s. A
grid search over (κ, φ) picks the arc whose projected tube (known radius) best
explains the sheath pixels. Beyond the last point in view the tether may keep bending or
run straight (a wrap round a pillar ends unseen), so the next node is placed in the
middle of that family: the arc continued halfway to the span's end, then straight. The
answer is approximate, and its covariance says so.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from camchain import constants
from camchain.camera import CameraModel
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec, transform_points

log = logging.getLogger(__name__)

SCALE = 4  # fit on a 4x downsampled mask
MIN_SHEATH_PX = 400  # full-resolution pixels of sheath needed to try
CURVATURES_PER_M = np.linspace(0.0, 3.0, 31)
DIRECTIONS_RAD = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
OUTSIDE_WEIGHT = 0.5  # model pixels on non-sheath pixels cost this much each
# Uncertainty of the placed node (1σ): position as a share of the span, rotation.
SIGMA_POSITION_FRACTION = 0.25
SIGMA_ROTATION_RAD = 0.15  # floor; the unseen part of the turn adds to it (fit_sheath)
SIGMA_ROLL_RAD = 1.0


@dataclass(frozen=True)
class SheathFit:
    """node_i_from_node_j: (4, 4) the placed node; covariance (6, 6), gtsam order;
    curvature_per_m, direction_rad: the arc; score: share of sheath pixels explained."""

    node_i_from_node_j: np.ndarray
    covariance: np.ndarray
    curvature_per_m: float
    direction_rad: float
    score: float


def sheath_mask(image_rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: yellow (R ≈ G ≫ B) or clipped-white pixels of the component that
    touches the bottom edge (the sheath leaves the camera's own node below it)."""
    r, g, b = (image_rgb[:, :, k].astype(np.int16) for k in range(3))
    low = np.minimum(r, g)
    yellow = (low > 25) & (b < 0.7 * low) & (np.abs(r - g) < 0.45 * np.maximum(r, g))
    white = (r >= 250) & (g >= 250)
    mask = (yellow | white).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    bottom = set(np.unique(labels[-1, :])) - {0}
    if not bottom:
        return np.zeros(mask.shape, dtype=bool)
    best = max(bottom, key=lambda lab: stats[lab, cv2.CC_STAT_AREA])
    return labels == best


def arc_points(curvature_per_m: float, direction_rad: float, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, 3) and unit tangents (K, 3) in node i's frame of a circular arc leaving
    the origin along +x, bending towards (0, cos φ, sin φ) with curvature κ."""
    n = np.array([0.0, np.cos(direction_rad), np.sin(direction_rad)])
    x = np.array([1.0, 0.0, 0.0])
    if curvature_per_m < 1e-9:
        return s_m[:, None] * x, np.tile(x, (len(s_m), 1))
    k = curvature_per_m
    pts = (np.sin(k * s_m) / k)[:, None] * x + ((1 - np.cos(k * s_m)) / k)[:, None] * n
    tang = np.cos(k * s_m)[:, None] * x + np.sin(k * s_m)[:, None] * n
    return pts, tang


def fit_sheath(
    image_rgb: np.ndarray, camera: CameraModel, node_from_cam: np.ndarray, span_m: float,
    tether_radius_m: float = constants.TETHER_RADIUS_M,
) -> SheathFit | None:
    """Fit the arc to the sheath in one image; None when too little sheath is visible."""
    mask = sheath_mask(image_rgb)
    if mask.sum() < MIN_SHEATH_PX:
        return None
    small = cv2.resize(mask.astype(np.uint8), (camera.width // SCALE, camera.height // SCALE),
                       interpolation=cv2.INTER_AREA) > 0
    observed = small.sum()
    cam_from_node = invert_pose(node_from_cam)
    s = np.linspace(constants.NODE_BODY_LENGTH_M / 2, span_m - constants.NODE_BODY_LENGTH_M / 2, 40)
    best = None
    canvas = np.zeros(small.shape, np.uint8)
    for kappa in CURVATURES_PER_M:
        for phi in DIRECTIONS_RAD if kappa > 0 else DIRECTIONS_RAD[:1]:
            pts, _ = arc_points(kappa, phi, s)
            in_cam = transform_points(cam_from_node, pts)
            front = in_cam[:, 2] > 0.05
            if front.sum() < 2:
                continue
            uv = camera.project(in_cam[front]) / SCALE
            radius = camera.fx * tether_radius_m / in_cam[front, 2] / SCALE
            canvas[:] = 0
            for (u, v), rad in zip(uv, radius):
                if -50 < u < canvas.shape[1] + 50 and -50 < v < canvas.shape[0] + 50:
                    cv2.circle(canvas, (int(round(u)), int(round(v))), max(1, int(round(rad))), 1, -1)
            model = canvas > 0
            hit = np.logical_and(model, small).sum()
            outside = np.logical_and(model, ~small).sum()
            score = (hit - OUTSIDE_WEIGHT * outside) / observed
            if best is None or score > best[0]:
                best = (score, kappa, phi)
    if best is None:
        return None
    score, kappa, phi = best
    # The image shows the arc only as far as it stays in view; beyond that the tether may
    # keep wrapping or run straight (a pillar's wrap ends somewhere unseen). Take the
    # middle of that family: bend to halfway between the last visible point and the
    # span's end, then straight; the rotation σ covers the rest of the family.
    s_dense = np.linspace(0.0, span_m, 200)
    pts, _ = arc_points(kappa, phi, s_dense)
    in_cam = transform_points(cam_from_node, pts)
    ok = in_cam[:, 2] > 0.05
    uv = np.full((len(s_dense), 2), np.nan)
    uv[ok] = camera.project(in_cam[ok])
    visible = ok & camera.in_image(uv)
    s_visible = float(s_dense[visible].max()) if visible.any() else 0.0
    s_bend = 0.5 * (s_visible + span_m)
    bend_end, bend_tangent = arc_points(kappa, phi, np.array([s_bend]))
    end = bend_end + (span_m - s_bend) * bend_tangent
    x_axis = bend_tangent[0]
    angle = kappa * s_bend
    binormal = np.cross([1.0, 0.0, 0.0], [0.0, np.cos(phi), np.sin(phi)])
    rotation = rotation_from_rotvec(binormal * angle)  # node i's frame carried along the arc
    pose = make_pose(rotation, end[0])
    assert np.allclose(rotation[:, 0], x_axis, atol=1e-6)
    sp = SIGMA_POSITION_FRACTION * span_m
    # The unseen turn is anywhere in [0, κ·(span − s_visible)]: uniform, σ = range/√12.
    sr = max(SIGMA_ROTATION_RAD, kappa * (span_m - s_visible) / np.sqrt(12.0))
    cov = np.diag([SIGMA_ROLL_RAD**2, sr**2, sr**2, sp**2, sp**2, sp**2])
    # Roll is about the node's own x axis, which is the first tangent coordinate.
    return SheathFit(pose, cov, float(kappa), float(phi), float(score))
