"""Speed of the lumped-mass tether model (issue 5's target: ≥ 10× faster than real time).

The case: a 30 m tether in 300 segments, underwater (the default 16 mm neutrally
buoyant umbilical, a camera node body every metre, a pillar and the vessel walls for
contact), its robot end driving the dynamic scenario's path at 0.2 m/s (about 57 s).

Printed, in the same run so that the shared machine's load affects all alike:
- the default integrator (axially implicit, 5 ms): simulated / wall time, best and
  median of ``--repeat`` runs, and its cost per step;
- the same at 2 ms and 10 ms, and how far the 5 ms and 10 ms runs' nodes are from
  the 2 ms run's (the step is chosen for accuracy, not stability);
- the baseline: the explicit symplectic Euler on the same model at its stability
  limit, timed over ``--explicit-steps`` steps, as simulated / wall time.

One core: BLAS threads are limited to one and the process is pinned to one CPU.

    python3 benchmarks/bench_tether.py [--repeat 3]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from render.dynamics import EndPath, Stepper, explicit_stable_dt, run_dynamic  # noqa: E402

LENGTH_M, SEGMENTS, SPEED_M_S = 30.0, 300, 0.2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--explicit-steps", type=int, default=3000)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        print(f"pinned to CPU {cpu}; BLAS threads 1")
    print(f"case: {LENGTH_M:g} m tether, {SEGMENTS} segments, underwater, robot at {SPEED_M_S} m/s")

    rows = []
    finals = {}
    for dt in (5e-3, 2e-3, 1e-2):
        ratios, per_step = [], []
        for _ in range(args.repeat if dt == 5e-3 else 1):
            run = run_dynamic(LENGTH_M, 11, segments=SEGMENTS, speed_m_s=SPEED_M_S, dt_s=dt)
            sim = run.simulation
            ratios.append(sim.realtime_factor)
            per_step.append(sim.wall_time_s / sim.steps * 1e6)
        finals[dt] = sim.positions_m
        simulated = float(sim.times_s[-1] - sim.times_s[0])
        rows.append((f"implicit, dt {dt * 1e3:.0f} ms", simulated, max(ratios), statistics.median(ratios), min(per_step)))

    # baseline: explicit symplectic Euler on the same model and state, at its stability limit
    model = sim.model
    dt_explicit = explicit_stable_dt(model)
    stepper = Stepper(model, EndPath(run.path.position_m), "explicit", dt_explicit)
    x = sim.positions_m[0].copy()
    v = sim.velocities_m_s[0].copy()
    t0 = time.perf_counter()
    for k in range(args.explicit_steps):
        stepper.step(x, v, k * dt_explicit)
    wall = time.perf_counter() - t0
    if not np.all(np.isfinite(x)):  # pragma: no cover - a diagnostic, not expected
        print("explicit baseline diverged")
    cost_us = wall / args.explicit_steps * 1e6
    rows.append(
        (f"explicit, dt {dt_explicit * 1e6:.1f} us (limit)", args.explicit_steps * dt_explicit, dt_explicit / (cost_us * 1e-6), None, cost_us)
    )

    print(f"{'integrator':34s} {'simulated s':>11s} {'sim/wall best':>14s} {'median':>8s} {'us/step':>8s}")
    for name, simulated, best, median, cost in rows:
        med = f"{median:8.1f}" if median is not None else f"{'-':>8s}"
        print(f"{name:34s} {simulated:11.2f} {best:13.1f}x {med} {cost:8.0f}")
    for dt in (5e-3, 1e-2):  # accuracy against the 2 ms run, over the 11 frames
        gap = np.linalg.norm(finals[dt] - finals[2e-3], axis=2).max()
        print(f"max node distance, dt {dt * 1e3:.0f} ms vs 2 ms, over all frames: {gap * 1e3:.1f} mm")
    best = rows[0][2]
    print(f"target >= 10x real time: {'met' if best >= 10 else 'NOT met'} ({best:.1f}x best, {rows[0][3]:.1f}x median)")


if __name__ == "__main__":
    main()
