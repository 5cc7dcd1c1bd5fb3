"""Kinematic tether shapes: smooth 3D curves, node poses along them, and the obstacles
of each scenario.

World frame: z up, the base (node 0) at the origin, the tether leaving along +x.
Node frame (REP-103): x along the tether towards the robot, z as close to up as a
rotation-minimising frame allows (so roll does not spin along a helix).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from camchain import constants
from camchain.errors import ConfigError, parse_choice

SAMPLE_STEP_M = 0.005  # dense polyline step used to build every curve


class Scenario(str, enum.Enum):
    STRAIGHT = "straight"
    ARC = "arc"
    S_CURVE = "s-curve"
    HELIX = "helix"
    CORNER = "corner"
    RANDOM = "random"

    @classmethod
    def parse(cls, name: str) -> Scenario:
        return parse_choice(cls, name, "scenario", normalise=lambda v: v)


DEFAULT_SCENARIO = Scenario.S_CURVE


@dataclass(frozen=True)
class Pillar:
    """A vertical cylinder (a pipe, a pedestal column) from z_min_m to z_max_m."""

    centre_xy_m: tuple[float, float]
    radius_m: float
    z_min_m: float
    z_max_m: float


@dataclass(frozen=True)
class Vessel:
    """The flooded vessel: a floor and four walls (an axis-aligned box, open on top)."""

    x_range_m: tuple[float, float]
    y_range_m: tuple[float, float]
    floor_z_m: float
    ceiling_z_m: float


def _rmf_normals(x: np.ndarray, t: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """(K, 3) the frame's normal at each of the (K, 3) points ``x`` with unit tangents
    ``t``, propagated from ``r0`` by the double-reflection rotation-minimising frame
    (Wang, Jüttler, Zheng & Liu, ACM TOG 27(1), 2008, algorithm 1). Plain floats in the
    loop: the recursion is sequential and numpy's per-call cost would dominate."""
    xs, ts = x.tolist(), t.tolist()
    r = [float(v) for v in r0]
    out = [r]
    for i in range(len(xs) - 1):
        (xa, ya, za), (xb, yb, zb) = xs[i], xs[i + 1]
        v1 = (xb - xa, yb - ya, zb - za)
        c1 = v1[0] * v1[0] + v1[1] * v1[1] + v1[2] * v1[2]
        if c1 < 1e-18:
            out.append(r)
            continue
        k = 2.0 / c1 * (v1[0] * r[0] + v1[1] * r[1] + v1[2] * r[2])
        r_l = [r[j] - k * v1[j] for j in range(3)]
        ti, tn = ts[i], ts[i + 1]
        k = 2.0 / c1 * (v1[0] * ti[0] + v1[1] * ti[1] + v1[2] * ti[2])
        v2 = [tn[j] - (ti[j] - k * v1[j]) for j in range(3)]
        c2 = v2[0] * v2[0] + v2[1] * v2[1] + v2[2] * v2[2]
        if c2 > 1e-18:
            k = 2.0 / c2 * (v2[0] * r_l[0] + v2[1] * r_l[1] + v2[2] * r_l[2])
            r_l = [r_l[j] - k * v2[j] for j in range(3)]
        k = r_l[0] * tn[0] + r_l[1] * tn[1] + r_l[2] * tn[2]
        r = [r_l[j] - k * tn[j] for j in range(3)]
        n = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        r = [v / n for v in r]
        out.append(r)
    return np.array(out, dtype=float)


@dataclass(frozen=True)
class TetherShape:
    """A tether centreline as a dense polyline parameterised by arc length.

    Parameters
    ----------
    scenario : the scenario's name
    points_m : (M, 3) world positions along the centreline, M >= 2
    arc_m : (M,) cumulative arc length from the base, arc_m[0] == 0
    pillars : obstacles
    vessel : floor and walls
    base_pose : (4, 4) the base clamp's pose, or None; when set, the node at s = 0 has
        this pose whatever the centreline's tangent there (a rigid surveyed clamp)
    """

    scenario: str
    points_m: np.ndarray
    arc_m: np.ndarray
    pillars: tuple[Pillar, ...] = ()
    vessel: Vessel | None = None
    up_world: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    base_pose: np.ndarray | None = None

    @property
    def length_m(self) -> float:
        return float(self.arc_m[-1])

    def positions(self, s_m: np.ndarray) -> np.ndarray:
        """(K,) arc lengths -> (K, 3) world positions (linear interpolation)."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        return np.stack([np.interp(s, self.arc_m, self.points_m[:, k]) for k in range(3)], axis=1)

    def tangents(self, s_m: np.ndarray) -> np.ndarray:
        """(K,) arc lengths -> (K, 3) unit tangents (central differences)."""
        s = np.asarray(s_m, dtype=float)
        h = 2.0 * SAMPLE_STEP_M
        lo = np.clip(s - h, 0.0, self.length_m)
        hi = np.clip(s + h, 0.0, self.length_m)
        d = self.positions(hi) - self.positions(lo)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def node_poses(self, s_m: np.ndarray) -> np.ndarray:
        """(K,) arc lengths -> (K, 4, 4) ``world_from_node``: x along the tangent, z up-ish.

        The frame is propagated along the dense polyline by the double-reflection
        rotation-minimising frame (Wang, Jüttler, Zheng & Liu, ACM TOG 27(1), 2008),
        starting with z as close to world up as the base tangent allows.
        """
        s_nodes = np.asarray(s_m, dtype=float)
        s_dense = np.union1d(self.arc_m, s_nodes)
        x = self.positions(s_dense)
        t = self.tangents(s_dense)
        up = self.up_world - np.dot(self.up_world, t[0]) * t[0]
        if np.linalg.norm(up) < 1e-6:  # base tangent vertical: any normal will do
            up = np.cross(t[0], [1.0, 0.0, 0.0])
        normals = _rmf_normals(x, t, up / np.linalg.norm(up))  # the frame's z axis, propagated
        index = np.searchsorted(s_dense, s_nodes)
        x_axis, z_axis = t[index], normals[index]
        poses = np.zeros((len(s_nodes), 4, 4))
        poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = x_axis, np.cross(z_axis, x_axis), z_axis
        poses[:, :3, 3], poses[:, 3, 3] = x[index], 1.0
        if self.base_pose is not None:
            poses[s_nodes <= 0.0] = self.base_pose
        return poses


def _resample(points: np.ndarray, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Cut a dense polyline at arc length ``length_m`` and resample it uniformly."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] < length_m - 1e-9:
        raise AssertionError("scenario curve shorter than the tether")
    s = np.linspace(0.0, length_m, max(2, int(np.ceil(length_m / SAMPLE_STEP_M)) + 1))
    pts = np.stack([np.interp(s, arc, points[:, k]) for k in range(3)], axis=1)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    return pts, np.concatenate([[0.0], np.cumsum(seg)])


def vessel_around(points: np.ndarray, margin_m: float = 2.5) -> Vessel:
    """The axis-aligned vessel box round a tether, ``margin_m`` clear of it sideways."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return Vessel(
        x_range_m=(float(lo[0] - margin_m), float(hi[0] + margin_m)),
        y_range_m=(float(lo[1] - margin_m), float(hi[1] + margin_m)),
        floor_z_m=float(lo[2] - 1.5),
        ceiling_z_m=float(hi[2] + 1.5),
    )


def make_shape(scenario: Scenario | str, length_m: float, *, shape_seed: int = 0) -> TetherShape:
    """The tether curve of a named scenario, ``length_m`` long, base at the origin.

    - straight: along +x (node i+2 hides behind node i+1, honestly)
    - arc: planar, constant curvature min(0.15 /m, 1.5π/L)
    - s-curve: a horizontal sine (amplitude 1.2 m, wavelength 16 m; peak curvature
      0.185 /m) that also descends 4 cm per metre — the default
    - helix: radius 6 m, descending 3 m per turn (curvature 0.166 /m)
    The curve is expressed in the base node's frame (node 0's pose is the identity);
    for the s-curve and helix this tilts the scene slightly, as if the base were
    clamped along the tether's first tangent.

    - corner: straight for 40 % of the length, then wraps 90° round a 0.4 m pillar
      and carries on straight (the pillar hides what follows the corner)
    - random: a smooth random 3D curve with straight stretches and a sag, drawn from
      ``shape_seed`` (render.random_shapes)
    """
    scenario = Scenario.parse(scenario) if isinstance(scenario, str) else scenario
    if not (np.isfinite(length_m) and length_m > 0):
        raise ConfigError(f"tether length must be positive, got {length_m}")
    n = int(np.ceil(length_m * 1.3 / SAMPLE_STEP_M)) + 10
    pillars: tuple[Pillar, ...] = ()
    if scenario is Scenario.STRAIGHT:
        u = np.linspace(0.0, length_m * 1.01, n)
        dense = np.column_stack([u, np.zeros(n), np.zeros(n)])
    elif scenario is Scenario.ARC:
        kappa = min(0.15, 1.5 * np.pi / length_m)
        u = np.linspace(0.0, length_m * 1.01, n)
        dense = np.column_stack([np.sin(kappa * u) / kappa, (1 - np.cos(kappa * u)) / kappa, np.zeros(n)])
    elif scenario is Scenario.S_CURVE:
        u = np.linspace(0.0, length_m * 1.01, n)
        amp, wavelength = 1.2, 16.0
        dense = np.column_stack([u, amp * np.sin(2 * np.pi * u / wavelength), -0.04 * u])
    elif scenario is Scenario.HELIX:
        radius, rise_per_turn = 6.0, 3.0
        c = rise_per_turn / (2 * np.pi)
        phi = np.linspace(0.0, length_m * 1.01 / np.hypot(radius, c), n)
        dense = np.column_stack([radius * np.sin(phi), radius * (1 - np.cos(phi)), -c * phi])
    elif scenario is Scenario.CORNER:
        pillar_r = 0.4
        wrap_r = pillar_r + constants.NODE_BODY_RADIUS_M + 0.005
        straight_1 = 0.4 * length_m
        u1 = np.arange(0.0, straight_1, SAMPLE_STEP_M)
        leg1 = np.column_stack([u1, np.zeros_like(u1), np.zeros_like(u1)])
        phi = np.arange(0.0, np.pi / 2, SAMPLE_STEP_M / wrap_r)
        centre = np.array([straight_1, wrap_r])
        wrap = np.column_stack(
            [centre[0] + wrap_r * np.sin(phi), centre[1] - wrap_r * np.cos(phi), np.zeros_like(phi)]
        )
        u2 = np.arange(0.0, length_m, SAMPLE_STEP_M)
        leg2 = np.column_stack([np.full_like(u2, straight_1 + wrap_r), wrap_r + u2, np.zeros_like(u2)])
        dense = np.vstack([leg1, wrap, leg2])
        pillars = (Pillar((float(centre[0]), float(centre[1])), pillar_r, -4.0, 3.0),)
    elif scenario is Scenario.RANDOM:
        from render.random_shapes import random_centreline

        dense = random_centreline(length_m, shape_seed, SAMPLE_STEP_M)
    else:  # pragma: no cover - Scenario is closed
        raise ConfigError(f"scenario {scenario.value!r} has no kinematic shape")
    points, arc = _resample(dense, length_m)
    # Express the curve in the base's own frame, so node 0's pose is the identity and
    # ChainSpec.world_from_base alone places the chain in the world.
    base = TetherShape(scenario.value, points, arc).node_poses(np.array([0.0]))[0]
    to_base = base[:3, :3].T
    points = (points - base[:3, 3]) @ to_base.T
    pillars = tuple(
        Pillar(tuple((to_base @ np.array([*p.centre_xy_m, 0.0]))[:2]), p.radius_m, p.z_min_m, p.z_max_m)
        for p in pillars
    )
    return TetherShape(scenario.value, points, arc, pillars, vessel_around(points))
