"""The discretised tether and the forces on its nodes (see render.dynamics.integrate for the
model and its integrators): boundary conditions, `TetherModel`, `build_model`, and
the vectorised force evaluation (thesis eq. 3.1 extended)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from camchain.errors import TetherModelError
from render.dynamics.contact import ContactResult, Obstacles, contact_forces, make_obstacles
from render.dynamics.params import ModelConfig
from render.shapes import Pillar, Vessel

_ONES3 = np.ones(3)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (..., 3) arrays (a matrix product beats .sum(axis=-1))."""
    return (a * b) @ _ONES3


# --- boundary conditions ----------------------------------------------------------------
@dataclass(frozen=True)
class EndPath:
    """The robot end follows ``position_m(t) -> (3,)`` (world frame, m)."""

    position_m: Callable[[float], np.ndarray]


@dataclass(frozen=True)
class EndForce:
    """The robot end is free and pulled by ``force_n`` (N): a constant (3,) vector or
    a function of time returning one. ``EndForce()`` is a free end."""

    force_n: Callable[[float], np.ndarray] | tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)

    def at(self, t_s: float) -> np.ndarray:
        f = self.force_n(t_s) if callable(self.force_n) else self.force_n
        return np.asarray(f, dtype=float).reshape(3)


EndCondition = EndPath | EndForce


# --- the model --------------------------------------------------------------------------
@dataclass(frozen=True)
class TetherModel:
    """Per-node constants of a discretised tether (built by `build_model`).

    Arrays have one entry per model node (n = segments + 1) unless stated.

    Parameters
    ----------
    config : physical parameters
    length_m, segments : tether length and segment count; rest length l0 = L/N
    node_length_m : (n,) tether length each node stands for (l0/2 at the ends)
    mass_kg : (n,) mass in air (tether share + bodies)
    net_weight_n : (n, 3) weight minus buoyancy, world frame
    added_normal_kg, added_tangential_kg, added_isotropic_kg : (n,) added masses
        (tether normal/tangential, bodies isotropic)
    drag_normal_kg_m, drag_tangential_kg_m, drag_isotropic_kg_m : (n,) quadratic drag
        factors: force = factor·|u|·u (N for u in m/s)
    linear_damping_n_s_m : (n,) eq. 3.1 damping per node
    contact_radius_m : (n,)
    obstacles : floor, walls, pillars
    base_direction : (3,) unit clamp direction at the base, or None (pinned)
    """

    config: ModelConfig
    length_m: float
    segments: int
    node_length_m: np.ndarray
    mass_kg: np.ndarray
    net_weight_n: np.ndarray
    added_normal_kg: np.ndarray
    added_tangential_kg: np.ndarray
    added_isotropic_kg: np.ndarray
    drag_normal_kg_m: np.ndarray
    drag_tangential_kg_m: np.ndarray
    drag_isotropic_kg_m: np.ndarray
    linear_damping_n_s_m: np.ndarray
    contact_radius_m: np.ndarray
    obstacles: Obstacles
    base_direction: np.ndarray | None = None
    pillars: tuple[Pillar, ...] = ()
    vessel: Vessel | None = None

    @property
    def rest_length_m(self) -> float:
        return self.length_m / self.segments

    @property
    def n_nodes(self) -> int:
        return self.segments + 1


def build_model(
    length_m: float,
    segments: int,
    config: ModelConfig | None = None,
    *,
    pillars: tuple[Pillar, ...] = (),
    vessel: Vessel | None = None,
    base_direction: np.ndarray | None = None,
) -> TetherModel:
    """Discretise a tether of ``length_m`` into ``segments`` equal segments.

    Parameters
    ----------
    length_m : unstretched length, m
    segments : number of segments N (N+1 nodes)
    config : physical parameters (default: the 16 mm neutrally buoyant umbilical in
        fresh water, no node bodies)
    pillars, vessel : obstacles for contact
    base_direction : (3,) clamp the base so the tether leaves along this direction;
        None pins it (free to rotate)
    """
    config = config or ModelConfig()
    if not (math.isfinite(length_m) and length_m > 0):
        raise TetherModelError(f"tether length must be positive, got {length_m}")
    if int(segments) != segments or segments < 2:
        raise TetherModelError(f"need at least 2 segments, got {segments}")
    segments = int(segments)
    tp, medium = config.tether, config.medium
    l0 = length_m / segments
    n = segments + 1
    node_length = np.full(n, l0)
    node_length[[0, -1]] = 0.5 * l0
    rho = medium.density_kg_m3
    volume = tp.area_m2 * node_length
    mass = tp.mass_per_length_kg_m * node_length
    added_iso, drag_iso, body_volume, radius = _lump_bodies(config, length_m, segments, mass)
    gravity = np.asarray(medium.gravity_m_s2, dtype=float)
    net_weight = ((mass - rho * (volume + body_volume))[:, None]) * gravity[None, :]
    if base_direction is not None:
        base_direction = _unit_direction(base_direction)
    return TetherModel(
        config=config,
        length_m=float(length_m),
        segments=segments,
        node_length_m=node_length,
        mass_kg=mass,
        net_weight_n=net_weight,
        added_normal_kg=rho * tp.added_mass_normal * volume,
        added_tangential_kg=rho * tp.added_mass_tangential * volume,
        added_isotropic_kg=added_iso,
        drag_normal_kg_m=0.5 * rho * tp.drag_normal * tp.diameter_m * node_length,
        drag_tangential_kg_m=0.5 * rho * tp.drag_tangential * math.pi * tp.diameter_m * node_length,
        drag_isotropic_kg_m=drag_iso,
        linear_damping_n_s_m=medium.linear_damping_n_s_m2 * node_length,
        contact_radius_m=radius,
        obstacles=dataclasses.replace(make_obstacles(vessel, pillars), max_radius_m=float(radius.max())),
        base_direction=base_direction,
        pillars=tuple(pillars),
        vessel=vessel,
    )


def _lump_bodies(
    config: ModelConfig, length_m: float, segments: int, mass: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Share each node body between its two nearest model nodes, adding its mass to ``mass`` (n,) kg in place.

    Returns the bodies' added mass (n,) kg, drag factors (n,) kg/m, volume (n,) m³, and every node's
    contact radius (n,) m (the tether's, or the largest body's nearest it).
    """
    tp, rho = config.tether, config.medium.density_kg_m3
    l0 = length_m / segments
    n = segments + 1
    added_iso = np.zeros(n)
    drag_iso = np.zeros(n)
    body_volume = np.zeros(n)
    radius = np.full(n, tp.diameter_m / 2.0)
    for body in config.bodies:
        if body.arc_m > length_m + 1e-9:
            raise TetherModelError(f"node body at {body.arc_m} m lies beyond the tether ({length_m} m)")
        u = body.arc_m / l0
        i0 = min(int(math.floor(u)), segments - 1)
        w1 = u - i0
        for i, w in ((i0, 1.0 - w1), (i0 + 1, w1)):
            mass[i] += w * body.mass_kg
            body_volume[i] += w * body.volume_m3
            added_iso[i] += w * rho * body.added_mass_coefficient * body.volume_m3
            drag_iso[i] += w * 0.5 * rho * body.drag_area_m2
        nearest = int(round(u))
        radius[nearest] = max(radius[nearest], body.radius_m)
    return added_iso, drag_iso, body_volume, radius


def _unit_direction(direction: np.ndarray) -> np.ndarray:
    """(3,) ``direction`` scaled to unit length; it must be non-zero."""
    base_direction = np.asarray(direction, dtype=float).reshape(3)
    norm = np.linalg.norm(base_direction)
    if not norm > 0:
        raise TetherModelError("base_direction must be a non-zero vector")
    return base_direction / norm


# --- forces -----------------------------------------------------------------------------
@dataclass
class _Eval:
    """Forces and the pieces of their Jacobians at one state (internal)."""

    force: np.ndarray  # (n, 3)
    tangent_seg: np.ndarray  # (N, 3) unit segment tangents
    seg_len: np.ndarray  # (N,)
    tension: np.ndarray  # (N,) N, negative in compression (only with EI > 0)
    strain: np.ndarray  # (N,)
    strain_rate: np.ndarray  # (N,) 1/s
    tangent_node: np.ndarray  # (n, 3)
    speed_normal: np.ndarray  # (n,) |u_n|
    speed_tangential: np.ndarray  # (n,)
    speed: np.ndarray  # (n,)
    contact: ContactResult | None


def _evaluate(model: TetherModel, x: np.ndarray, v: np.ndarray) -> _Eval:
    tp = model.config.tether
    l0 = model.rest_length_m
    seg = x[1:] - x[:-1]
    seg_len = np.sqrt(_dot(seg, seg))
    if not np.all(seg_len > 1e-9 * l0):
        raise TetherModelError("two tether nodes coincide (the model diverged or the initial shape is degenerate)")
    t = seg / seg_len[:, None]
    strain = seg_len / l0 - 1.0
    strain_rate = _dot(v[1:] - v[:-1], t) / l0
    elastic = tp.axial_stiffness_n * strain
    damping = tp.axial_damping_n_s * strain_rate
    p_cr = _buckling_load(model)
    if p_cr > 0.0:
        tension = np.maximum(elastic + damping, -p_cr)
    elif tp.slack_damping:  # MoorDyn: the damper acts slack or taut
        tension = np.where(strain > 0.0, elastic, 0.0) + damping
    else:  # tension only (thesis eq. 3.1's springs): no force while slack, never a push
        tension = np.where(strain > 0.0, np.maximum(elastic + damping, 0.0), 0.0)
    tt = tension[:, None] * t
    force = model.net_weight_n.copy()
    force[:-1] += tt
    force[1:] -= tt
    if tp.bending_stiffness_n_m2 > 0.0:
        kb = tp.bending_stiffness_n_m2 / l0
        # dE/dt_j for E = Σ kb (1 − t_{j−1}·t_j), then through dt_j/dx = (I − t tᵀ)/ℓ_j
        grad_t = np.zeros_like(t)
        grad_t[1:] -= kb * t[:-1]
        grad_t[:-1] -= kb * t[1:]
        if model.base_direction is not None:
            grad_t[0] -= 2.0 * kb * model.base_direction
        g = (grad_t - _dot(grad_t, t)[:, None] * t) / seg_len[:, None]
        force[:-1] += g
        force[1:] -= g
    # node tangent for the Morison split: mean of the adjacent segment tangents
    q = np.empty_like(x)
    q[0], q[-1] = t[0], t[-1]
    q[1:-1] = t[:-1] + t[1:]
    q /= np.maximum(np.sqrt(_dot(q, q)), 1e-12)[:, None]
    u = v - np.asarray(model.config.medium.current_m_s)
    u_t_scalar = _dot(u, q)
    u_t = u_t_scalar[:, None] * q
    u_n = u - u_t
    speed_n = np.sqrt(_dot(u_n, u_n))
    speed_t = np.abs(u_t_scalar)
    speed = np.sqrt(_dot(u, u))
    force -= (
        (model.drag_normal_kg_m * speed_n)[:, None] * u_n
        + (model.drag_tangential_kg_m * speed_t)[:, None] * u_t
        + (model.drag_isotropic_kg_m * speed + model.linear_damping_n_s_m)[:, None] * u
    )
    contact = None
    if not model.obstacles.empty:
        contact = contact_forces(
            model.obstacles, model.config.contact, x, v, model.contact_radius_m, model.node_length_m
        )
        if contact is not None:
            np.add.at(force, contact.nodes, contact.force_n)
    return _Eval(force, t, seg_len, tension, strain, strain_rate, q, speed_n, speed_t, speed, contact)


def _implicit_axial_law(
    model: TetherModel, ev: _Eval, elastic: np.ndarray, damping: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The axial law of the implicit step (render.dynamics.integrate), the counterpart of `_evaluate`'s.

    ``elastic``, ``damping`` : (N,) EA·ε and BA·ε̇ at the predictor x̃, N. Returns ``active`` (N,) bool,
    the segments in the implicit solve; ``t_new`` (N,) their tension at x̃, N; ``c_vec`` (N,) BA/l0, N s/m.
    """
    tp = model.config.tether
    # implicit where taut at x̃ or now: a segment going slack does so over a step,
    # never flip-flopping between an explicit stiff spring and none
    p_cr = _buckling_load(model)
    c_seg = tp.axial_damping_n_s / model.rest_length_m
    if p_cr > 0.0:
        t_lin = elastic + damping
        active = (t_lin > -p_cr) | (ev.tension > -p_cr)
        t_new = np.where(active, t_lin, -p_cr)
        c_vec = np.where(active, c_seg, 0.0)
    elif tp.slack_damping:
        active = (elastic > 0.0) | (ev.strain > 0.0)
        t_new = np.where(active, elastic, 0.0) + damping
        c_vec = np.full(len(elastic), c_seg)
    else:
        t_lin = elastic + damping
        active = (t_lin > 0.0) | (ev.tension > 0.0)
        t_new = np.where(active, t_lin, 0.0)
        c_vec = np.where(active, c_seg, 0.0)
    return active, t_new, c_vec


def _buckling_load(model: TetherModel) -> float:
    """π²·EI/l0², the compression a segment carries before buckling (N)."""
    return math.pi**2 * model.config.tether.bending_stiffness_n_m2 / model.rest_length_m**2


def _mass_scalars(model: TetherModel) -> tuple[np.ndarray, np.ndarray]:
    """M_i = α_i·I + β_i·q qᵀ (tether added mass split normal/tangential)."""
    alpha = model.mass_kg + model.added_normal_kg + model.added_isotropic_kg
    beta = model.added_tangential_kg - model.added_normal_kg
    return alpha, beta
