"""Random tether shapes nobody tuned to: ``--scenario random --shape-seed N``.

The centreline is integrated in a rotation-minimising (Bishop) frame (Bishop, "There
is more than one way to frame a curve", Amer. Math. Monthly 82, 1975):
t' = k1·n1 + k2·n2, n1' = −k1·t, n2' = −k2·t. The two normal curvatures k1(s), k2(s)
are independent smooth Gaussian processes (white noise on a 0.25 m grid, smoothed by a
Gaussian of σ = `CORRELATION_LENGTH_M`), so curvature |k| and torsion (the turning of
the curvature vector) both vary smoothly and randomly, and a straight stretch is simply
k ≈ 0 (no Frenet degeneracy). Then:

- straight stretches: the curvature is gated to zero, with 1 m ramps, over one to
  three random stretches of 2–6 m;
- the RMS curvature is drawn in [0.10, 0.18] /m before the straight stretches (the
  s-curve has 0.12 /m; a random shape ends up at about 0.08–0.13) and the bend
  radius never goes below 1 / `MAX_CURVATURE_PER_M` (2 m: what a cable with node
  bodies on it takes without kinking, well inside the localiser's 0.6 /m bound);
- a plausible sag: the tether descends gently towards the middle of its length, a
  parabola of depth 0–4 % of the length, added before the curve is cut to length.

Same seed, same shape; `--seed` still only changes the sensor noise.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from camchain.errors import ConfigError

GRID_M = 0.25
CORRELATION_LENGTH_M = 2.5
RMS_CURVATURE_PER_M = (0.10, 0.18)
MAX_CURVATURE_PER_M = 0.5
STRAIGHT_STRETCHES = (1, 3)
STRAIGHT_LENGTH_M = (2.0, 6.0)
RAMP_M = 1.0
SAG_FRACTION = (0.0, 0.04)


def _smooth_process(rng: np.random.Generator, s_m: np.ndarray, length_m: float) -> np.ndarray:
    """(N,) a zero-mean, unit-RMS smooth random process sampled at arc lengths ``s_m``."""
    grid = np.arange(0.0, length_m + 4 * CORRELATION_LENGTH_M, GRID_M)
    noise = gaussian_filter1d(rng.standard_normal(grid.size), CORRELATION_LENGTH_M / GRID_M, mode="wrap")
    noise /= np.sqrt(np.mean(noise**2))
    return np.interp(s_m, grid, noise)


def _straight_gate(rng: np.random.Generator, s_m: np.ndarray, length_m: float) -> np.ndarray:
    """(N,) 1 where the tether may bend, 0 on the straight stretches (1 m cosine ramps)."""
    gate = np.ones_like(s_m)
    for _ in range(rng.integers(STRAIGHT_STRETCHES[0], STRAIGHT_STRETCHES[1] + 1)):
        span = rng.uniform(*STRAIGHT_LENGTH_M)
        start = rng.uniform(0.0, max(length_m - span, 0.0))
        dist = np.maximum(start - s_m, s_m - (start + span))  # < 0 inside the stretch
        ramp = np.clip(dist / RAMP_M, 0.0, 1.0)
        gate = np.minimum(gate, 0.5 - 0.5 * np.cos(np.pi * ramp))
    return gate


def random_centreline(length_m: float, shape_seed: int, step_m: float) -> np.ndarray:
    """(N, 3) a dense random centreline a little longer than ``length_m``, starting at the
    origin along +x, sampled every ``step_m`` of arc length (before the sag)."""
    if not (isinstance(shape_seed, (int, np.integer)) and shape_seed >= 0):
        raise ConfigError(f"--shape-seed must be a whole number >= 0, got {shape_seed!r}")
    rng = np.random.default_rng([int(shape_seed), 11])
    total = 1.1 * length_m
    s = np.arange(0.0, total + step_m, step_m)
    rms = rng.uniform(*RMS_CURVATURE_PER_M)
    k = np.stack([_smooth_process(rng, s, total), _smooth_process(rng, s, total)], axis=1) * (rms / np.sqrt(2))
    k *= _straight_gate(rng, s, total)[:, None]
    magnitude = np.linalg.norm(k, axis=1)
    k *= np.minimum(1.0, MAX_CURVATURE_PER_M / np.maximum(magnitude, 1e-12))[:, None]
    t, n1, n2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    points = np.zeros((s.size, 3))
    for i in range(1, s.size):  # Bishop-frame ODE, one small rotation per step
        k1, k2 = k[i - 1]
        dt = step_m * (k1 * n1 + k2 * n2)
        t_new = t + dt
        t_new /= np.linalg.norm(t_new)
        n1 = n1 - step_m * k1 * t
        n1 -= (n1 @ t_new) * t_new
        n1 /= np.linalg.norm(n1)
        n2 = np.cross(t_new, n1)
        t = t_new
        points[i] = points[i - 1] + step_m * t
    sag = rng.uniform(*SAG_FRACTION) * length_m
    u = s / s[-1]  # over the whole generated curve: smooth up to the cut at length_m
    points[:, 2] -= 4.0 * sag * u * (1.0 - u)
    return points
