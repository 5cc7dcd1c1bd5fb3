"""How evenly real tether shapes bend: the smooth-bend residual (camchain.graph.tether_prior)
between consecutive true node poses, per axis RMS and largest, in degrees.

The figures behind the prior's physics σ (κ_rms·s²/(6ℓ), 0.33° at 1 m): random tuning
shapes 0–39 at three spacings (the s² law), the named scenarios, and the lumped-mass
model's dynamic shapes (which bend far less evenly: the variance-component rescaling's
reason).

    python3 benchmarks/bend_residuals.py
"""

from __future__ import annotations

import numpy as np

from camchain.graph import bend_residual
from render import make_shape
from render.dynamics import dynamic_shapes


def residuals(shape, spacing_m: float, length_m: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    poses = shape.node_poses(np.arange(0.0, length_m + 1e-9, spacing_m))
    return np.array([bend_residual(a[:3, :3], a[:3, 3], b[:3, :3], b[:3, 3])[0] for a, b in zip(poses[:-1], poses[1:])])


def line(label: str, r: np.ndarray) -> str:
    rms = np.degrees(np.sqrt(np.mean(np.sum(r**2, axis=1)) / 2))  # two bending axes
    return f"{label:<34} RMS per axis {rms:6.3f}°, largest {np.degrees(np.linalg.norm(r, axis=1).max()):6.2f}°"


def main() -> None:
    for spacing in (0.5, 1.0, 2.0):
        r = np.concatenate([residuals(make_shape("random", 30.0, shape_seed=k), spacing, 30.0) for k in range(40)])
        print(line(f"random 0-39, spacing {spacing:g} m", r))
    for name in ("s-curve", "arc", "helix", "straight", "corner"):
        print(line(f"{name}, spacing 1 m", residuals(make_shape(name, 30.0), 1.0, 30.0)))
    shapes = dynamic_shapes(30.0, 6, rng=np.random.default_rng([1, 5]), spacing_m=1.0)
    for i, shape in enumerate(shapes):
        print(line(f"dynamic 30 m, frame {i}", residuals(shape, 1.0, 30.0)))


if __name__ == "__main__":
    main()
