"""Penalty contact of the tether's nodes with the vessel (floor, walls) and pillars.

Each model node is a sphere of its contact radius (the tether's radius, or a node
body's). With segments much shorter than a pillar's radius a segment cuts the curve
by at most l²/(8R) (3 mm for 0.1 m segments on a 0.4 m pillar), so node contact is
enough for the tether to wrap round a pillar.

Vectorised over nodes: one matrix product finds every penetration, then only the
active (node, obstacle) pairs are processed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from render.dynamics.params import ContactParams
from render.shapes import Pillar, Vessel


@dataclass(frozen=True)
class Obstacles:
    """Half-spaces and vertical cylinders the tether must stay out of.

    Parameters
    ----------
    plane_normals : (P, 3) unit normals pointing into the free space
    plane_offsets_m : (P,) free space is ``normal · x >= offset``
    pillar_centres_xy_m : (C, 2) pillar axes
    pillar_radii_m : (C,)
    pillar_z_range_m : (C, 2) z_min, z_max of each pillar
    """

    plane_normals: np.ndarray
    plane_offsets_m: np.ndarray
    pillar_centres_xy_m: np.ndarray
    pillar_radii_m: np.ndarray
    pillar_z_range_m: np.ndarray
    max_radius_m: float | None = None  # largest node contact radius, if known

    @property
    def empty(self) -> bool:
        return len(self.plane_offsets_m) == 0 and len(self.pillar_radii_m) == 0


def make_obstacles(vessel: Vessel | None = None, pillars: tuple[Pillar, ...] = ()) -> Obstacles:
    """Floor and four walls of ``vessel`` (open on top) plus the ``pillars``."""
    normals: list[list[float]] = []
    offsets: list[float] = []
    if vessel is not None:
        normals += [[0, 0, 1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]]
        offsets += [
            vessel.floor_z_m,
            vessel.x_range_m[0],
            -vessel.x_range_m[1],
            vessel.y_range_m[0],
            -vessel.y_range_m[1],
        ]
    return Obstacles(
        plane_normals=np.asarray(normals, dtype=float).reshape(-1, 3),
        plane_offsets_m=np.asarray(offsets, dtype=float),
        pillar_centres_xy_m=np.asarray([p.centre_xy_m for p in pillars], dtype=float).reshape(-1, 2),
        pillar_radii_m=np.asarray([p.radius_m for p in pillars], dtype=float),
        pillar_z_range_m=np.asarray([(p.z_min_m, p.z_max_m) for p in pillars], dtype=float).reshape(-1, 2),
    )


@dataclass
class ContactResult:
    """Active contacts of one evaluation.

    nodes : (K,) node index of each contact
    normals : (K, 3) unit contact normals (into free space)
    force_n : (K, 3) contact force (normal + friction) on each node, N
    stiffness_n_m : (K,) normal stiffness k·l of each active contact, N/m
    normal_damping_n_s_m : (K,) normal damping, N s/m
    friction_damping_n_s_m : (K,) friction force / sliding speed (the secant), N s/m
    """

    nodes: np.ndarray
    normals: np.ndarray
    force_n: np.ndarray
    stiffness_n_m: np.ndarray
    normal_damping_n_s_m: np.ndarray
    friction_damping_n_s_m: np.ndarray


def _penetrations(
    obstacles: Obstacles, positions_m: np.ndarray, radii_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Touching (node, obstacle) pairs, planes first, then pillar by pillar; None when nothing touches.

    Returns the node index (K,), unit normal into free space (K, 3) and penetration depth (K,), m, of each.
    """
    # Most steps touch nothing: each test below is a handful of whole-array operations
    # (cheaper than a bounding box, whose axis-0 reductions are slow on (n, 3) arrays).
    r_max = obstacles.max_radius_m if obstacles.max_radius_m is not None else float(radii_m.max())
    nodes_list, normals_list, pen_list = [], [], []
    if len(obstacles.plane_offsets_m):
        pen = obstacles.plane_offsets_m + radii_m[:, None] - positions_m @ obstacles.plane_normals.T
        hit = pen > 0.0
        if hit.any():
            node_idx, plane_idx = np.nonzero(hit)
            nodes_list.append(node_idx)
            normals_list.append(obstacles.plane_normals[plane_idx])
            pen_list.append(pen[node_idx, plane_idx])
    # pillars: few, so one vectorised pass over the nodes per pillar
    px, py = positions_m[:, 0], positions_m[:, 1]
    for k in range(len(obstacles.pillar_radii_m)):
        cx, cy = obstacles.pillar_centres_xy_m[k]
        reach = obstacles.pillar_radii_m[k] + r_max
        dx, dy = px - cx, py - cy
        rho2 = dx * dx + dy * dy
        z_lo, z_hi = obstacles.pillar_z_range_m[k]
        (node_idx,) = np.nonzero(rho2 < reach * reach)
        if not len(node_idx):
            continue
        rho = np.sqrt(rho2[node_idx])
        pen = obstacles.pillar_radii_m[k] + radii_m[node_idx] - rho
        z = positions_m[node_idx, 2]
        keep = (pen > 0.0) & (z >= z_lo) & (z <= z_hi)
        if not keep.any():
            continue
        node_idx, rho, pen = node_idx[keep], rho[keep], pen[keep]
        safe = np.maximum(rho, 1e-12)
        nodes_list.append(node_idx)
        normals_list.append(np.column_stack([dx[node_idx] / safe, dy[node_idx] / safe, np.zeros(len(node_idx))]))
        pen_list.append(pen)
    if not nodes_list:
        return None
    return np.concatenate(nodes_list), np.concatenate(normals_list), np.concatenate(pen_list)


def contact_forces(
    obstacles: Obstacles,
    params: ContactParams,
    positions_m: np.ndarray,
    velocities_m_s: np.ndarray,
    radii_m: np.ndarray,
    node_length_m: np.ndarray,
) -> ContactResult | None:
    """Penalty forces on every node touching an obstacle; None when nothing touches.

    Parameters
    ----------
    positions_m, velocities_m_s : (n, 3) node states, world frame
    radii_m : (n,) contact radius of each node
    node_length_m : (n,) tether length each node stands for (scales the penalty)
    """
    touching = _penetrations(obstacles, positions_m, radii_m)
    if touching is None:
        return None
    nodes, normals, pen = touching
    length = node_length_m[nodes]
    v = velocities_m_s[nodes]
    v_normal = (v * normals).sum(axis=1)
    k = params.stiffness_n_m2 * length
    c = params.damping_n_s_m2 * length
    # Normal force k·p + c·ṗ (ṗ = −v·n); a penalty never pulls (Hunt-Crossley style clip).
    f_normal = np.maximum(k * pen - c * v_normal, 0.0)
    v_tangent = v - v_normal[:, None] * normals
    # Regularised Coulomb friction; the secant μN/sqrt(|v_t|²+ε²) is its damping.
    friction_secant = params.friction * f_normal / np.sqrt(
        (v_tangent**2).sum(axis=1) + params.friction_velocity_m_s**2
    )
    force = f_normal[:, None] * normals - friction_secant[:, None] * v_tangent
    active = f_normal > 0.0
    return ContactResult(
        nodes=nodes,
        normals=normals,
        force_n=force,
        stiffness_n_m=np.where(active, k, 0.0),
        normal_damping_n_s_m=np.where(active, c, 0.0),
        friction_damping_n_s_m=friction_secant,
    )
