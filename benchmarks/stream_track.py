"""The streaming smoother's per-update cost and accuracy, today's path against the
real-time one, on the same rendered frames of the dynamic scenario.

Today's path (the baseline, in the same run) is what `render.run_closed_loop` runs:
every epoch the batch localiser on the new frames (the snapshot), then iSAM2
relinearising and marginalising every update, every node's covariance. The real-time
path replays the same frames through
``Localiser(tracking=True, relinearize_skip=10, marginalise_every=10, covariances="robot",
hold_calibration=True, smoothed_covariances=False)``:
each camera's LEDs tracked from the last epoch (a snapshot only at the start, every
``--check-epochs``, or when a track is lost or ambiguous); ``split`` replays them through
the same real-time path with the static calibration on its own loop
(``calibrate_every=10``, `camchain.stream_calib`). Prints per seed and over
the seeds: the robot's RMS error frame by frame (each snapshot on its own), filtered
(the estimate when the set arrived) and smoothed (after the sequence), their mean
robot NEES, and per update the front end (snapshot or tracking), iSAM2 and marginals,
median / mean / max.

    python3 benchmarks/stream_track.py [--seeds 3] [--first-seed 1] [--length 10] [--frames 20]
        [--capture-period 0.1] [--capture-jitter 0.02] [--hardware-error default] [--check-epochs 5]
        [--calibrate-every 10] [--no-split]

Public API only (`render.run_closed_loop`, `camchain.Localiser`).
"""

from __future__ import annotations

import argparse

import numpy as np

from camchain import Localiser, LocaliserConfig
from render import run_closed_loop

NAMES = ("snapshot", "filtered", "smoothed")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--length", type=float, default=10.0)
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--capture-period", type=float, default=0.1)
    p.add_argument("--capture-jitter", type=float, default=0.02)
    p.add_argument("--hardware-error", default="default")
    p.add_argument("--check-epochs", type=int, default=5)
    p.add_argument("--calibrate-every", type=int, default=10, help="the split row's block of epochs")
    p.add_argument("--no-split", action="store_true", help="leave the split row out")
    args = p.parse_args()
    rows = {"today": [], "realtime": [], **({} if args.no_split else {"split": []})}  # type: ignore[var-annotated]
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        sets = []
        out = run_closed_loop(scenario="dynamic", length_m=args.length, frames=args.frames, seed=seed,
                              hardware_error=None if args.hardware_error == "0" else args.hardware_error,
                              progress=False, capture_period_s=args.capture_period,
                              capture_jitter_s=args.capture_jitter,
                              on_frame=lambda i, o: sets.append((o.time_s, o.frames, o.truth)))
        stream = out.result["stream"]
        today = {"errors": {name: [e[name]["error_m"] for e in stream["epochs"]] for name in NAMES},
                 "nees": {name: [e[name]["nees"] for e in stream["epochs"]] for name in NAMES},
                 "timings": [e["timings_s"] for e in stream["epochs"]], "snapshots": len(sets)}
        replays = {"realtime": replay(out.chain, sets, args.check_epochs)}
        if not args.no_split:
            replays["split"] = replay(out.chain, sets, args.check_epochs, calibrate_every=args.calibrate_every)
        for row in replays.values():
            row["errors"]["snapshot"] = today["errors"]["snapshot"]  # frame by frame is frame by frame
            row["nees"]["snapshot"] = today["nees"]["snapshot"]
        for name, row in (("today", today), *replays.items()):
            rows[name].append(row)
            print(f"seed {seed}, {name:8s}: {summary(row)}", flush=True)
    print(f"\n{args.seeds} seeds from {args.first_seed}, {args.length:g} m, {args.frames} frame sets at "
          f"{1 / args.capture_period:g} Hz ±{args.capture_jitter * 1e3:g} ms, hardware error {args.hardware_error}:")
    for name in rows:
        print(f"  {name:8s}: {summary(merge(rows[name]))}")


def replay(chain, sets, check_epochs: int, calibrate_every: int | None = None) -> dict:  # type: ignore[no-untyped-def, type-arg]
    """The frame sets through the real-time path (``calibrate_every``: with the static
    calibration on its own loop); its robot errors, NEES and timings."""
    robot = chain.node_count - 1
    stream = Localiser(chain, LocaliserConfig(bend_sigma_rad="physics"), tracking=True, check_epochs=check_epochs,
                       relinearize_skip=10, marginalise_every=10, covariances="robot", hold_calibration=True,
                       smoothed_covariances=False, calibrate_every=calibrate_every)
    filtered, timings = [], []
    for time_s, frames, _ in sets:
        for frame in frames:
            stream.add_frame(frame)
        filtered.append(stream.update(time_s))
        timings.append(filtered[-1].timings_s)
    smoothed = [stream.estimate(k) for k in range(len(sets))]
    errors, nees = {}, {}
    for name, ests in (("filtered", filtered), ("smoothed", smoothed)):
        scored = [_score(est, truth, robot) for est, (_, _, truth) in zip(ests, sets)]
        errors[name], nees[name] = [s[0] for s in scored], [s[1] for s in scored]
    return {"errors": errors, "nees": nees, "timings": timings,
            "snapshots": sum("snapshot" in t for t in timings)}


def _score(est, truth, robot: int) -> tuple[float | None, float | None]:  # type: ignore[no-untyped-def]
    if robot not in est.world_from_node:
        return None, None
    err = est.world_from_node[robot][:3, 3] - truth.world_from_node[robot][:3, 3]
    cov = est.position_cov_world(robot)
    return float(np.linalg.norm(err)), float(err @ np.linalg.solve(cov, err)) if np.all(np.isfinite(cov)) else None


def merge(rows: list[dict]) -> dict:  # type: ignore[type-arg]
    return {"errors": {n: sum((r["errors"][n] for r in rows), []) for n in NAMES},
            "nees": {n: sum((r["nees"][n] for r in rows), []) for n in NAMES},
            "timings": sum((r["timings"] for r in rows), []), "snapshots": sum(r["snapshots"] for r in rows)}


def summary(row: dict) -> str:  # type: ignore[type-arg]
    """Robot RMS over the epochs none loses, mean NEES, and the update's parts (ms)."""
    common = [all(row["errors"][n][k] is not None for n in NAMES) for k in range(len(row["errors"]["snapshot"]))]
    rms = {n: np.sqrt(np.mean([e ** 2 for e, c in zip(row["errors"][n], common) if c])) for n in NAMES}
    nees = {n: np.mean([v for v in row["nees"][n] if v is not None]) for n in NAMES}
    times = row["timings"]
    parts = []
    for part in ("front end", "isam2", "marginals", "calibration", "total"):
        values = np.array([_part(t, part) for t in times]) * 1e3
        parts.append(f"{part} {np.median(values):.0f} / {np.mean(values):.0f} / {np.max(values):.0f}")
    return (f"robot RMS frame by frame {rms['snapshot']:.3f}, filtered {rms['filtered']:.3f}, smoothed "
            f"{rms['smoothed']:.3f} m (NEES {nees['snapshot']:.1f} / {nees['filtered']:.1f} / {nees['smoothed']:.1f}); "
            f"{row['snapshots']} of {len(times)} updates ran the snapshot; per update (median / mean / max ms): "
            + ", ".join(parts))


def _part(timings: dict[str, float], part: str) -> float:
    front = timings.get("snapshot", timings.get("track", 0.0))
    if part == "front end":
        return front
    if part == "total":
        return front + timings.get("smoother", 0.0)
    return timings.get(part, np.nan)


if __name__ == "__main__":
    main()
