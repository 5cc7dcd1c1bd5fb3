"""Lumped-mass tether dynamics in 3D (the model thesis ch. 3 asked for).

The tether of length L is cut into N equal segments of rest length l0 = L/N joining
N+1 point masses. Node 0 is the base (fixed); node N is the robot end, which either
follows a prescribed path or is pulled by a prescribed force. Per node, with the
thesis's eq. 3.1 (M·a = F_ext − C·v − K·d) extended as its §3.3 asks:

- axial springs carrying tension only, T = EA·ε + BA·ε̇ while taut (ε > 0), else 0
  (thesis eq. 3.1) — when EI = 0. With bending stiffness a segment also carries
  compression up to its own Euler buckling load π²·EI/l0² (beyond it, it would buckle
  within its length, which the hinges represent): without that a pushed tether folds
  up like an accordion of zero-length segments instead of buckling;
- bending: energy Σ (EI/l0)·(1 − t_{i−1}·t_i) over the hinges between consecutive
  unit segment tangents t (≈ ½·EI·κ²·l0 for small angles), optionally with a clamped
  base direction (hinge stiffness 2·EI/l0, half a segment in the wall);
- weight and buoyancy, (m − ρ·V)·g;
- Morison drag and added mass with normal and tangential coefficients, MoorDyn's
  convention (Hall & Goupee, Ocean Eng. 104, 2015): ½ρ·Cdn·d·l·|u_n|·u_n and
  ½ρ·Cdt·π·d·l·|u_t|·u_t; added mass ρ·V·(Can·(I − qqᵀ) + Cat·qqᵀ);
- the C·v term of eq. 3.1 itself (``Medium.linear_damping_n_s_m2``, zero by default);
- penalty contact with floor, walls and pillars (render.dynamics.contact);
- node bodies (camera nodes, robot) lumped where they sit.

Integrators (both vectorised over nodes; no Python loop over masses):

- ``"implicit"`` (default): linearly implicit Euler (Baraff & Witkin, SIGGRAPH 1998)
  taken about the explicit predictor x̃ = x + h·v (one Newton step of backward Euler
  from it): (M̃ + h·C + h²·K)·Δv = h·f̃, v += Δv, x = x̃ + h·Δv. It is implicit in
  what is stiff at the steps we want: the axial springs and their damping (exact
  rank-one Jacobian per segment, evaluated at x̃, so a segment rotating or snapping
  taut during the step keeps its length), drag (secant), added mass and contact
  (per-node 3×3 blocks). The axial part is solved exactly by the Woodbury identity,
  which leaves one scalar symmetric tridiagonal system in the N segment impulses
  (LAPACK ptsv), O(N); a segment is in it while taut at x or at x̃, so going slack
  takes one step (no flip-flop between a stiff explicit spring and none).
  Bending and the geometric stiffness T/ℓ stay explicit (symplectic): each step is
  split automatically so that h·ω ≤ 0.9·2 with ω² ≤ 16·EI/(l0³·m) + max_i
  2·(T_{i−1}/ℓ_{i−1} + T_i/ℓ_i)/m_i (Gershgorin bounds). Default step 5 ms.
- ``"explicit"``: symplectic Euler for everything, the step kept below the stability
  limit h ≤ 0.9·(2/ω_max)·(sqrt(1+ζ²) − ζ), ω_max² ≤ max_i (4·EA/l0 + 16·EI/l0³ +
  k_c·l_i)/m_i and ζ from the axial damping likewise. A reference and a baseline:
  with EA = 1e5 N and 0.1 m segments it needs ~3·10⁴ steps per simulated second.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.linalg import lapack

from camchain.errors import TetherModelError
from render.dynamics.model import (
    EndCondition,
    EndForce,
    EndPath,
    TetherModel,
    _dot,
    _Eval,
    _evaluate,
    _implicit_axial_law,
    _mass_scalars,
    build_model,
)
from render.shapes import SAMPLE_STEP_M, Pillar, TetherShape, Vessel

__all__ = [
    "EndCondition",
    "EndForce",
    "EndPath",
    "SimulationResult",
    "TetherModel",
    "build_model",
    "explicit_stable_dt",
    "positions_from_shape",
    "simulate",
    "straight_positions",
    "to_tether_shape",
]

log = logging.getLogger(__name__)

DEFAULT_IMPLICIT_DT_S = 5e-3
EXPLICIT_SAFETY = 0.9
MAX_STRAIN = 0.5  # beyond this the run has diverged
# --- integrators ------------------------------------------------------------------------
def explicit_stable_dt(model: TetherModel) -> float:
    """Largest symplectic-Euler step the explicit scheme uses (s), see the module doc."""
    tp = model.config.tether
    l0 = model.rest_length_m
    alpha, beta = _mass_scalars(model)
    m_min = np.minimum(alpha, alpha + beta)  # axial direction may carry less added mass
    stiff = 4.0 * tp.axial_stiffness_n / l0 + 16.0 * tp.bending_stiffness_n_m2 / l0**3
    stiff = stiff + model.config.contact.stiffness_n_m2 * model.node_length_m * (not model.obstacles.empty)
    omega = float(np.sqrt(np.max(stiff / m_min)))
    damp = 4.0 * tp.axial_damping_n_s / l0 + model.config.contact.damping_n_s_m2 * model.node_length_m
    zeta = float(np.max(damp / (2.0 * m_min * omega)))
    return EXPLICIT_SAFETY * (2.0 / omega) * (math.sqrt(1.0 + zeta * zeta) - zeta)


class Stepper:
    """Advances positions/velocities in place."""

    def __init__(self, model: TetherModel, end: EndCondition, scheme: str, dt: float) -> None:
        self.model, self.end, self.scheme, self.dt = model, end, scheme, dt
        self.alpha, self.beta = _mass_scalars(model)
        n = model.n_nodes
        self.prescribed_end = isinstance(end, EndPath)
        self.hi = n - 1 if self.prescribed_end else n  # free nodes are [1, hi)
        self.free = np.zeros(n)
        self.free[1 : self.hi] = 1.0
        self.inv_alpha_beta = self.beta / (self.alpha + self.beta)
        tp = model.config.tether
        m_min = np.minimum(self.alpha, self.alpha + self.beta)
        self.m_min = np.where(self.free > 0, m_min, np.inf)  # fixed nodes do not move
        # explicit bending: Gershgorin bound 16·EI/l0³ of its Hessian (module doc)
        self.omega2_bend = float(np.max(16.0 * tp.bending_stiffness_n_m2 / model.rest_length_m**3 / self.m_min))
        (self.ptsv,) = lapack.get_lapack_funcs(("ptsv",), (np.zeros(1),))
        self.substeps_taken = 0

    def step(self, x: np.ndarray, v: np.ndarray, t: float) -> None:
        """One step of ``dt``, split automatically where the explicit terms need it."""
        h = self.dt
        ev = _evaluate(self.model, x, v)
        if self.scheme == "implicit":
            # the explicit parts (bending, geometric stiffness T/ℓ) must keep h·ω ≤ 2
            geo = np.zeros(self.model.n_nodes)
            k_geo = np.abs(ev.tension) / ev.seg_len
            geo[:-1] += k_geo
            geo[1:] += k_geo
            omega2 = self.omega2_bend + float(np.max(2.0 * geo / self.m_min))
            parts = int(math.ceil(h * math.sqrt(omega2) / (EXPLICIT_SAFETY * 2.0)))
            if parts > 1:
                self.substeps_taken += parts
                sub = h / parts
                for k in range(parts):
                    self._step(x, v, t + k * sub, sub, ev if k == 0 else _evaluate(self.model, x, v))
                return
        self._step(x, v, t, h, ev)

    def _step(self, x: np.ndarray, v: np.ndarray, t: float, h: float, ev: _Eval) -> None:
        f = ev.force
        if not self.prescribed_end:
            f[-1] += self.end.at(t)  # type: ignore[union-attr]
        x_next = None
        if self.prescribed_end:
            x_next = np.asarray(self.end.position_m(t + h), dtype=float)  # type: ignore[union-attr]
        if self.scheme == "explicit":
            # a = M⁻¹f with M = αI + βqqᵀ: M⁻¹ = (I − β/(α+β)·qqᵀ)/α
            q = ev.tangent_node
            a = (f - (self.inv_alpha_beta * _dot(q, f))[:, None] * q) / self.alpha[:, None]
            v[1 : self.hi] += h * a[1 : self.hi]
        else:
            self._implicit_dv(x, v, ev, f, h, x_next)
        x[1 : self.hi] += h * v[1 : self.hi]
        if x_next is not None:
            v[-1] = (x_next - x[-1]) / h
            x[-1] = x_next

    def _implicit_dv(
        self, x: np.ndarray, v: np.ndarray, ev: _Eval, f: np.ndarray, h: float, x_next: np.ndarray | None
    ) -> None:
        """Linearly implicit Euler in the axial springs, drag, added mass and contact.

        x₁ = x̃ + h·Δv about the predictor x̃ = x + h·v: (M̃ + Gᵀ S G)·Δv = h·f̃, with f̃
        the forces at x (the axial ones at x̃), M̃ block diagonal (mass, added mass,
        secant drag, contact), G the (N, 3n) axial difference operator at x̃ (row s:
        t_sᵀ(e_{s+1} − e_s)) and S = h·BA/l0 + h²·EA/l0 on the segments whose linear
        force at x̃ or at x is above the floor (0, or −π²EI/l0² with bending). Woodbury: with y = M̃⁻¹ r and P = G M̃⁻¹ Gᵀ (tridiagonal),
        (I + S^½ P S^½)·μ = S^½ G y, Δv = y − M̃⁻¹ Gᵀ S^½ μ.
        """
        ts, t_new, s_diag = self._axial_at_predictor(x, v, ev, h, x_next)
        # swap the axial force at x for the one at x̃
        old = ev.tension[:, None] * ev.tangent_seg
        new = t_new[:, None] * ts
        f = f.copy()
        f[:-1] += new - old
        f[1:] -= new - old
        minv = self._block_inverse(ev, h)
        # right-hand side h·f − h²·K_c·v (contact is linearised about x)
        r = h * f
        c = ev.contact
        if c is not None:
            kc = (h * h * c.stiffness_n_m * _dot(v[c.nodes], c.normals))[:, None] * c.normals
            np.add.at(r, c.nodes, -kc)
        dv = self._woodbury_dv(minv, r, ts, s_diag, v)
        v[1 : self.hi] += dv[1 : self.hi]

    def _axial_at_predictor(
        self, x: np.ndarray, v: np.ndarray, ev: _Eval, h: float, x_next: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Axial springs linearised at x̃: ts (N, 3) unit tangents, t_new (N,) tensions (N), s_diag (N,) S (kg)."""
        tp = self.model.config.tether
        l0 = self.model.rest_length_m
        # Linearise the axial springs about the explicit predictor x̃ = x + h·v (one Newton
        # step of backward Euler from it): a segment rotating during the step keeps its
        # length to second order, and one snapping taut is caught within the step.
        v_pred = v.copy()
        if x_next is not None:
            v_pred[-1] = (x_next - x[-1]) / h
        v_pred[0] = 0.0
        seg = (x[1:] - x[:-1]) + h * (v_pred[1:] - v_pred[:-1])
        ell = np.sqrt(_dot(seg, seg))
        ts = seg / ell[:, None]
        elastic = tp.axial_stiffness_n * (ell / l0 - 1.0)
        damping = tp.axial_damping_n_s * _dot(v_pred[1:] - v_pred[:-1], ts) / l0
        active, t_new, c_vec = _implicit_axial_law(self.model, ev, elastic, damping)
        k_mat = np.where(active, tp.axial_stiffness_n / l0, 0.0)
        s_diag = h * c_vec + h * h * k_mat
        return ts, t_new, s_diag

    def _block_inverse(self, ev: _Eval, h: float) -> Callable[[np.ndarray], np.ndarray]:
        """M̃⁻¹ as a function of (..., n, 3) arrays: block-diagonal mass, added mass, secant drag, contact."""
        model = self.model
        # block-diagonal M̃ = s_I·I + s_q·qqᵀ (+ contact blocks), inverted analytically
        q = ev.tangent_node
        s_i = self.alpha + h * (
            model.drag_normal_kg_m * ev.speed_normal + model.drag_isotropic_kg_m * ev.speed + model.linear_damping_n_s_m
        )
        s_q = self.beta + h * (model.drag_tangential_kg_m * ev.speed_tangential - model.drag_normal_kg_m * ev.speed_normal)
        gamma = s_q / (s_i + s_q)
        free = self.free
        inv_si = free / s_i  # prescribed nodes: M̃⁻¹ = 0
        c = ev.contact
        if c is None:

            def minv(w: np.ndarray) -> np.ndarray:
                return inv_si[:, None] * (w - (gamma * _dot(q, w))[..., None] * q)

            return minv
        nodes = np.unique(c.nodes)
        blk = s_q[nodes, None, None] * (q[nodes, :, None] * q[nodes, None, :])
        blk[:, [0, 1, 2], [0, 1, 2]] += s_i[nodes, None]
        nn = c.normals[:, :, None] * c.normals[:, None, :]
        cblk = (h * h * c.stiffness_n_m + h * (c.normal_damping_n_s_m - c.friction_damping_n_s_m))[:, None, None] * nn
        cblk[:, [0, 1, 2], [0, 1, 2]] += (h * c.friction_damping_n_s_m)[:, None]
        np.add.at(blk, np.searchsorted(nodes, c.nodes), cblk)
        blk_inv = np.linalg.inv(blk) * free[nodes, None, None]

        def minv_contact(w: np.ndarray) -> np.ndarray:
            out = inv_si[:, None] * (w - (gamma * _dot(q, w))[..., None] * q)
            out[..., nodes, :] = np.einsum("kij,...kj->...ki", blk_inv, w[..., nodes, :])
            return out

        return minv_contact

    def _woodbury_dv(
        self, minv: Callable[[np.ndarray], np.ndarray], r: np.ndarray, ts: np.ndarray, s_diag: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """(n, 3) Δv (m/s) from (M̃ + Gᵀ S G)·Δv = r by Woodbury; r (n, 3) (N s), ts (N, 3), s_diag (N,)."""
        # one batched M̃⁻¹ product: r, t_i at node i, t_{i−1} at node i (end rows unused)
        stacked = np.empty((3,) + r.shape)
        stacked[0] = r
        stacked[1, :-1], stacked[1, -1] = ts, ts[-1]
        stacked[2, 1:], stacked[2, 0] = ts, ts[0]
        y, m_t_lo, m_t_hi = minv(stacked)
        # P = G M̃⁻¹ Gᵀ: P_ss = t_s·(M̃⁻¹_{s+1} + M̃⁻¹_s)·t_s, P_{s,s+1} = −t_s·M̃⁻¹_{s+1}·t_{s+1}
        p_diag = _dot(ts, m_t_hi[1:] + m_t_lo[:-1])
        p_off = -_dot(ts[:-1], m_t_lo[1:-1])
        root = np.sqrt(s_diag)
        d = 1.0 + s_diag * p_diag
        e = root[:-1] * root[1:] * p_off
        gy = _dot(y[1:] - y[:-1], ts)
        _, _, mu, info = self.ptsv(d, e, root * gy, overwrite_d=1, overwrite_e=1, overwrite_b=1)
        if info != 0:
            raise TetherModelError(f"implicit step failed (LAPACK ptsv info={info}); the model diverged")
        lam = root * mu
        gt_lam = np.zeros_like(v)
        gt_lam[1:] += lam[:, None] * ts
        gt_lam[:-1] -= lam[:, None] * ts
        return y - minv(gt_lam)


@dataclass
class SimulationResult:
    """Recorded states of a run.

    Parameters
    ----------
    times_s : (K,) record times
    positions_m : (K, n, 3) node positions, world frame
    velocities_m_s : (K, n, 3)
    tensions_n : (K, N) segment tensions
    dt_s : integration step used
    steps : number of steps taken
    wall_time_s : wall-clock time of the integration
    scheme : "implicit" or "explicit"
    """

    times_s: np.ndarray
    positions_m: np.ndarray
    velocities_m_s: np.ndarray
    tensions_n: np.ndarray
    dt_s: float
    steps: int
    wall_time_s: float
    scheme: str
    model: TetherModel = field(repr=False)

    @property
    def realtime_factor(self) -> float:
        """Simulated time / wall time."""
        span = float(self.times_s[-1] - self.times_s[0])
        return span / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def shape(self, k: int = -1, scenario: str = "dynamic") -> TetherShape:
        """The k-th recorded state as a `TetherShape` (with the model's obstacles)."""
        return to_tether_shape(
            self.positions_m[k],
            scenario=scenario,
            pillars=self.model.pillars,
            vessel=self.model.vessel,
            material_arc_m=self.model.rest_length_m * np.arange(self.model.n_nodes),
        )


def _initial_state(
    model: TetherModel, positions_m: np.ndarray, velocities_m_s: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Checked copies of the initial state, x and v (n, 3) in m and m/s (the base at rest)."""
    n = model.n_nodes
    x = np.array(positions_m, dtype=float)
    if x.shape != (n, 3) or not np.all(np.isfinite(x)):
        raise TetherModelError(f"initial positions must be a finite ({n}, 3) array, got shape {x.shape}")
    v = np.zeros_like(x) if velocities_m_s is None else np.array(velocities_m_s, dtype=float)
    if v.shape != (n, 3) or not np.all(np.isfinite(v)):
        raise TetherModelError(f"initial velocities must be a finite ({n}, 3) array, got shape {v.shape}")
    v[0] = 0.0
    return x, v


def _step_schedule(
    model: TetherModel, end: EndCondition, duration_s: float, record_s: float | None, dt_s: float | None, scheme: str
) -> tuple[float, int, int]:
    """Check the run's arguments; the step dt (s), whole steps per record and records after the first."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise TetherModelError(f"duration must be positive, got {duration_s}")
    if scheme not in ("implicit", "explicit"):
        raise TetherModelError(f"unknown scheme {scheme!r}; choose implicit or explicit")
    if not isinstance(end, (EndPath, EndForce)):
        raise TetherModelError("end must be an EndPath or an EndForce")
    record = duration_s / 100.0 if record_s is None else float(record_s)
    if not (math.isfinite(record) and record > 0):
        raise TetherModelError(f"record interval must be positive, got {record_s}")
    if scheme == "explicit":
        limit = explicit_stable_dt(model)
        dt = limit if dt_s is None else min(float(dt_s), limit)
    else:
        dt = DEFAULT_IMPLICIT_DT_S if dt_s is None else float(dt_s)
    if not (math.isfinite(dt) and dt > 0):
        raise TetherModelError(f"time step must be positive, got {dt_s}")
    # whole steps per record interval (sub-stepping); the step may shrink a little
    dt = min(dt, record)
    substeps = int(math.ceil(record / dt - 1e-9))
    dt = record / substeps
    n_records = int(math.floor(duration_s / record + 1e-9))
    if n_records < 1:
        raise TetherModelError(f"record interval {record} s is longer than the run ({duration_s} s)")
    return dt, substeps, n_records


def _check_not_diverged(model: TetherModel, x: np.ndarray, t: float, scheme: str, dt: float) -> None:
    """Raise if the (n, 3) positions ``x`` (m) at time ``t`` (s) are not finite or a segment overstretched."""
    seg = np.sqrt((np.diff(x, axis=0) ** 2).sum(axis=1))
    if not (np.all(np.isfinite(x)) and np.max(seg) < (1.0 + MAX_STRAIN) * model.rest_length_m):
        raise TetherModelError(
            f"tether model diverged at t={t:.3f} s (scheme {scheme}, dt {dt:.2e} s); use a smaller dt"
        )


def simulate(
    model: TetherModel,
    initial_positions_m: np.ndarray,
    end: EndCondition,
    duration_s: float,
    *,
    initial_velocities_m_s: np.ndarray | None = None,
    record_interval_s: float | None = None,
    dt_s: float | None = None,
    scheme: str = "implicit",
    start_time_s: float = 0.0,
) -> SimulationResult:
    """Integrate the tether from an initial state for ``duration_s``.

    Parameters
    ----------
    model : from `build_model`
    initial_positions_m : (n, 3) node positions, world frame; node 0 is the fixed base
    end : `EndPath` (robot end follows a path) or `EndForce` (pulled / free end)
    duration_s : simulated time, s
    initial_velocities_m_s : (n, 3), default at rest
    record_interval_s : spacing of the recorded states (default: 100 records)
    dt_s : step; implicit default 5 ms; explicit default and cap: `explicit_stable_dt`
    scheme : "implicit" or "explicit"
    start_time_s : time of the initial state (the path and force are functions of it)

    Returns
    -------
    SimulationResult, the initial state included as record 0.
    """
    x, v = _initial_state(model, initial_positions_m, initial_velocities_m_s)
    dt, substeps, n_records = _step_schedule(model, end, duration_s, record_interval_s, dt_s, scheme)
    if isinstance(end, EndPath):
        x[-1] = np.asarray(end.position_m(start_time_s), dtype=float)
    stepper = Stepper(model, end, scheme, dt)
    times = [start_time_s]
    pos, vel = [x.copy()], [v.copy()]
    tens = [_evaluate(model, x, v).tension]
    t = start_time_s
    steps = 0
    wall0 = time.perf_counter()
    for k in range(n_records):
        for _ in range(substeps):
            stepper.step(x, v, t)
            steps += 1
            t = start_time_s + steps * dt
        _check_not_diverged(model, x, t, scheme, dt)
        times.append(t)
        pos.append(x.copy())
        vel.append(v.copy())
        tens.append(_evaluate(model, x, v).tension)
    wall = time.perf_counter() - wall0
    log.debug("simulated %.2f s in %d steps of %.2e s (%.2f s wall)", t - start_time_s, steps, dt, wall)
    return SimulationResult(
        times_s=np.asarray(times),
        positions_m=np.asarray(pos),
        velocities_m_s=np.asarray(vel),
        tensions_n=np.asarray(tens),
        dt_s=dt,
        steps=steps,
        wall_time_s=wall,
        scheme=scheme,
        model=model,
    )


# --- shapes -----------------------------------------------------------------------------
def straight_positions(start_m: np.ndarray, end_m: np.ndarray, segments: int) -> np.ndarray:
    """(segments+1, 3) nodes evenly spaced on the segment from ``start_m`` to ``end_m``."""
    s = np.linspace(0.0, 1.0, int(segments) + 1)[:, None]
    return (1.0 - s) * np.asarray(start_m, dtype=float) + s * np.asarray(end_m, dtype=float)


def positions_from_shape(shape: TetherShape, segments: int) -> np.ndarray:
    """(segments+1, 3) nodes at equal arc-length steps along a kinematic shape."""
    return shape.positions(np.linspace(0.0, shape.length_m, int(segments) + 1))


def to_tether_shape(
    positions_m: np.ndarray,
    *,
    scenario: str = "dynamic",
    pillars: tuple[Pillar, ...] = (),
    vessel: Vessel | None = None,
    material_arc_m: np.ndarray | None = None,
) -> TetherShape:
    """Model nodes -> a dense `TetherShape` (cubic spline through the nodes by chord
    length, resampled every `SAMPLE_STEP_M`), ready for the renderer and node poses.

    Its ``arc_m`` is the tether's material arc length (the model nodes' rest arc
    lengths, interpolated), so a camera node clamped at s metres is drawn at s: the
    spline through a bent polyline is a little longer than the tether (0.3 % with
    0.2 m segments), and the stretch is ~T/EA.

    Parameters
    ----------
    positions_m : (n, 3) node positions, world frame, base first
    material_arc_m : (n,) rest arc length of each node (default: the polyline's
        cumulative chord length)
    """
    x = np.asarray(positions_m, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) < 2:
        raise TetherModelError(f"positions must have shape (n >= 2, 3), got {x.shape}")
    chord = np.concatenate([[0.0], np.cumsum(np.sqrt((np.diff(x, axis=0) ** 2).sum(axis=1)))])
    if material_arc_m is None:
        material = chord
    else:
        material = np.asarray(material_arc_m, dtype=float)
        if material.shape != chord.shape or np.any(np.diff(material) <= 0):
            raise TetherModelError("material_arc_m must be increasing, one per node")
    spline = CubicSpline(chord, x, axis=0)
    u = np.linspace(0.0, chord[-1], max(2, int(math.ceil(chord[-1] / SAMPLE_STEP_M)) + 1))
    return TetherShape(scenario, spline(u), np.interp(u, chord, material), tuple(pillars), vessel)
