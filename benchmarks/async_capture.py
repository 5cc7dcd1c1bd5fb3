"""What asynchronous capture costs the batch localiser: the robot's error on the dynamic
scenario with every camera triggered together (a shared trigger at each frame set's
reference time) against free-running cameras at the same period with a capture jitter,
the same seeds, shapes and times.

The batch localiser solves each frame set as one snapshot and ignores the timestamps,
so the difference is the asynchrony's error (render.capture), the one a streaming
localiser that uses each frame's time can remove.

    python3 benchmarks/async_capture.py [--length 10] [--frames 10] [--seeds 1,2,3]
        [--period 0.1] [--jitter 0.02]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from render import run_closed_loop


def robot_errors(length_m: float, frames: int, seed: int, period_s: float, jitter_s: float, free_running: bool
                 ) -> tuple[list[float | None], float]:
    """Every frame set's robot error, m (None: not localised), and the robot's largest
    motion between two cameras' captures of one set, m (truth at their capture times)."""
    out = run_closed_loop(scenario="dynamic", length_m=length_m, frames=frames, seed=seed, progress=False,
                          capture_period_s=period_s, capture_jitter_s=jitter_s, capture_free_running=free_running)
    errors = [f["robot"]["error_m"] for f in out.result["frames"]]
    robot = [t.world_from_node[-1][:3, 3] for t in out.camera_truth.values()]  # the last frame set
    spread = max(float(np.linalg.norm(a - b)) for a in robot for b in robot)
    return errors, spread


def rms(values: list[float | None]) -> str:
    good = np.array([v for v in values if v is not None], dtype=float)
    lost = len(values) - len(good)
    return (f"{np.sqrt(np.mean(good**2)):.4f} m" if len(good) else "-") + (f" ({lost} not localised)" if lost else "")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--length", type=float, default=10.0)
    p.add_argument("--frames", type=int, default=10)
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--period", type=float, default=0.1)
    p.add_argument("--jitter", type=float, default=0.02)
    args = p.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"dynamic scenario, {args.length:g} m, {args.frames} frame sets at {1 / args.period:g} Hz, seeds {seeds}")
    pooled: dict[str, list[float | None]] = {"shared trigger": [], "free-running": []}
    for seed in seeds:
        for label, free, jitter in (("shared trigger", False, 0.0), ("free-running", True, args.jitter)):
            t0 = time.perf_counter()
            errors, spread = robot_errors(args.length, args.frames, seed, args.period, jitter, free)
            pooled[label] += errors
            print(f"seed {seed} {label:<15} (jitter ±{jitter * 1e3:.0f} ms): robot RMS {rms(errors)}, "
                  f"robot moves {spread * 1e3:.1f} mm across the last set's captures ({time.perf_counter() - t0:.0f} s)")
    for label, errors in pooled.items():
        print(f"all seeds, {label:<15}: robot RMS {rms(errors)} over {len(errors)} frame sets")


if __name__ == "__main__":
    main()
