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


#: run_closed_loop's node_design keyword, set from --node-design before the workers fork
NODE_DESIGN: dict = {}


def robot_errors(length_m: float, frames: int, seed: int, period_s: float, jitter_s: float, free_running: bool
                 ) -> tuple[list[float | None], float]:
    """Every frame set's robot error, m (None: not localised), and the RMS distance, m,
    between the robot where the truth is taken (the set's reference time) and where it
    was when each camera that can see it (the last four) captured: the asynchrony's size."""
    moved: list[float] = []

    def on_frame(index: int, output) -> None:  # type: ignore[no-untyped-def]
        robot = len(output.truth.world_from_node) - 1
        at_reference = output.truth.world_from_node[robot][:3, 3]
        for cam, truth in output.camera_truth.items():
            if cam >= robot - 4:
                moved.append(float(np.linalg.norm(truth.world_from_node[robot][:3, 3] - at_reference)))

    out = run_closed_loop(scenario="dynamic", length_m=length_m, frames=frames, seed=seed, progress=False,
                          capture_period_s=period_s, capture_jitter_s=jitter_s, capture_free_running=free_running,
                          on_frame=on_frame, **NODE_DESIGN)
    errors = [f["robot"]["error_m"] for f in out.result["frames"]]
    return errors, float(np.sqrt(np.mean(np.square(moved)))) if moved else 0.0


def rms(values: list[float | None]) -> str:
    good = np.array([v for v in values if v is not None], dtype=float)
    lost = len(values) - len(good)
    text = f"RMS {np.sqrt(np.mean(good**2)):.4f} m, median {np.median(good):.4f} m" if len(good) else "-"
    return text + (f" ({lost} not localised)" if lost else "")


def paired(free: list[float | None], shared: list[float | None]) -> str:
    """The free-running error minus the shared trigger's, frame set by frame set."""
    d = np.array([a - b for a, b in zip(free, shared) if a is not None and b is not None], dtype=float)
    if len(d) < 2:
        return "-"
    return (f"free-running − shared trigger per frame set: mean {d.mean() * 1e3:+.1f} mm "
            f"(± {d.std(ddof=1) / np.sqrt(len(d)) * 1e3:.1f} mm s.e.), median {np.median(d) * 1e3:+.1f} mm, "
            f"worse in {int(np.sum(d > 0))} of {len(d)}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--length", type=float, default=10.0)
    p.add_argument("--frames", type=int, default=10)
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--period", type=float, default=0.1)
    p.add_argument("--jitter", type=float, default=0.02)
    p.add_argument("--node-design", default=None, help="the nodes' LED layout (default: camchain's)")
    args = p.parse_args()
    if args.node_design is not None:
        NODE_DESIGN["node_design"] = args.node_design
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"dynamic scenario, {args.length:g} m, {args.frames} frame sets at {1 / args.period:g} Hz, seeds {seeds}")
    pooled: dict[str, list[float | None]] = {"shared trigger": [], "free-running": []}
    for seed in seeds:
        mine: dict[str, list[float | None]] = {}
        for label, free, jitter in (("shared trigger", False, 0.0), ("free-running", True, args.jitter)):
            t0 = time.perf_counter()
            errors, spread = robot_errors(args.length, args.frames, seed, args.period, jitter, free)
            pooled[label] += errors
            mine[label] = errors
            print(f"seed {seed} {label:<15} (jitter ±{jitter * 1e3:.0f} ms): robot {rms(errors)}, "
                  f"robot {spread * 1e3:.1f} mm RMS from its reference-time place at its cameras' captures "
                  f"({time.perf_counter() - t0:.0f} s)")
            print("    per frame set, mm: " + " ".join("lost" if e is None else f"{e * 1e3:.0f}" for e in errors))
        print(f"seed {seed} " + paired(mine["free-running"], mine["shared trigger"]))
    for label, errors in pooled.items():
        print(f"all seeds, {label:<15}: robot {rms(errors)} over {len(errors)} frame sets")
    print("all seeds, " + paired(pooled["free-running"], pooled["shared trigger"]))


if __name__ == "__main__":
    main()
