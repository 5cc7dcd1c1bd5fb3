"""The streaming smoother against the frame-by-frame (batch) localiser on the dynamic
scenario, over several seeds: the robot's RMS error frame by frame (each frame set's own
solve, today's code path: the baseline, in the same run), filtered (the smoother's
estimate when the frame set arrived) and smoothed (after the sequence, fixed lag), the
mean robot NEES of each, the mounts' error before and after self-calibration, and the
time per update (snapshot = the batch solve; smoother = the iSAM2 part).

    python3 benchmarks/stream_vs_batch.py [--seeds 10] [--length 10] [--frames 8]
        [--hardware-error default] [--capture-period S [--capture-jitter S] [--capture-sync]]

Public API only (`render.run_closed_loop`).
"""

from __future__ import annotations

import argparse

import numpy as np

from render import run_closed_loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--length", type=float, default=10.0)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--hardware-error", default="default")
    parser.add_argument("--capture-period", type=float, default=None,
                        help="s between frame sets (default: spread over the drive)")
    parser.add_argument("--capture-jitter", type=float, default=0.0, help="± s per capture")
    parser.add_argument("--node-design", default=None, help="the nodes' LED layout (default: camchain's)")
    parser.add_argument("--capture-sync", action="store_true", help="one shared trigger instead of free-running clocks")
    args = parser.parse_args()
    extra = {}
    if args.capture_period is not None:
        extra = {"capture_period_s": args.capture_period, "capture_jitter_s": args.capture_jitter,
                 "capture_free_running": not args.capture_sync}
    design = {} if args.node_design is None else {"node_design": args.node_design}
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        out = run_closed_loop(scenario="dynamic", length_m=args.length, frames=args.frames, seed=seed,
                              hardware_error=None if args.hardware_error == "0" else args.hardware_error,
                              progress=False, **extra, **design)
        s = out.result["stream"]
        times = [e["timings_s"] for e in s["epochs"]]
        rows.append((seed, s["robot_rms_common_m"], s["robot_mean_nees"], s["nodes_mean_nees_smoothed"], s["mounts"],
                     float(np.median([t.get("snapshot", np.nan) for t in times])),
                     float(np.median([t.get("smoother", np.nan) for t in times]))))
        rms, nees, lost = s["robot_rms_common_m"], s["robot_mean_nees"], s["robot_lost"]
        print(f"seed {seed}: lost {lost['snapshot']} / {lost['filtered']} / {lost['smoothed']} of {args.frames}; "
              f"robot RMS where none is lost: frame-by-frame {_f(rms['snapshot'])} filtered {_f(rms['filtered'])} "
              f"smoothed {_f(rms['smoothed'])} m; NEES {_f(nees['snapshot'], 1)} / {_f(nees['filtered'], 1)} / "
              f"{_f(nees['smoothed'], 1)}; mounts {_f(s['mounts']['rms_calibrated_deg'])}° -> "
              f"{_f(s['mounts']['rms_self_calibrated_deg'])}°; update {rows[-1][5]:.2f} s batch + "
              f"{rows[-1][6] * 1e3:.0f} ms smoother", flush=True)
    print(f"\n{len(rows)} seeds, {args.length:g} m, {args.frames} frames, hardware error {args.hardware_error}:")
    for name in ("snapshot", "filtered", "smoothed"):
        errs = [r[1][name] for r in rows if r[1][name] is not None]
        nees = [r[2][name] for r in rows if r[2][name] is not None]
        print(f"  {name:9s} robot RMS over seeds {np.sqrt(np.mean(np.square(errs))):.3f} m, median {np.median(errs):.3f} m,"
              f" mean NEES {np.mean(nees):.2f}")
    print(f"  all nodes' smoothed NEES (mean over seeds): {np.mean([r[3] for r in rows if r[3] is not None]):.2f}")
    before = [r[4]["rms_calibrated_deg"] for r in rows if r[4]["rms_calibrated_deg"] is not None]
    after = [r[4]["rms_self_calibrated_deg"] for r in rows if r[4]["rms_self_calibrated_deg"] is not None]
    if before:
        print(f"  mount rotation error RMS: calibrated {np.mean(before):.3f}°, self-calibrated {np.mean(after):.3f}°")
    print(f"  per update (median): batch snapshot {np.median([r[5] for r in rows]):.2f} s, "
          f"smoother {np.median([r[6] for r in rows]) * 1e3:.0f} ms")


def _f(value: float | None, digits: int = 3) -> str:
    return "lost" if value is None else f"{value:.{digits}f}"


if __name__ == "__main__":
    main()
