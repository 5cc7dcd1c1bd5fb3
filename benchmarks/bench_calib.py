"""Figures of the calibration tool (issue 4), printed as Markdown.

    python3 benchmarks/bench_calib.py [--quick] [--part real|water|node]

real: the 25 + 25 real chessboard photographs (../shared/data/chessboard-9x6*), each
distortion model, with split-half cross-validation. water: the in-water turbidity
sweep (`camchain calib simulate`). node: the bench node calibration over several
seeds (`camchain calib node --simulate`). Takes a few minutes in full.
"""

from __future__ import annotations

import argparse
import glob
import time
from pathlib import Path


DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def real(quick: bool) -> None:
    from calib import BoardSpec
    from calib import cross_validate
    from calib import calibrate_intrinsics

    board = BoardSpec.parse("chessboard:9x6")
    print("| camera | dist model | views | RMS px | fx | fy | cx | cy | CV mean / max px | CV covered mean / max px |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for side in ("chessboard-9x6", "chessboard-9x6-right"):
        images = sorted(glob.glob(str(DATA / side / "*.jpg")))
        for dist_model in ("k1k2p1p2k3",) if quick else ("k1k2p1p2k3", "k1k2p1p2", "k1k2"):
            r = calibrate_intrinsics(images, board, dist_model=dist_model)
            cv = cross_validate([(v.name, v.detection) for v in r.views], r.camera.size, board, dist_model=dist_model)
            s, c = cv.summary(), r.camera
            print(f"| {side} | {dist_model} | {len(r.views)} | {r.rms_px:.4f} | {c.fx:.2f}±{r.std['fx']:.2f} | "
                  f"{c.fy:.2f}±{r.std['fy']:.2f} | {c.cx:.2f}±{r.std['cx']:.2f} | {c.cy:.2f}±{r.std['cy']:.2f} | "
                  f"{s['disagreement_mean_px']:.3f} / {s['disagreement_max_px']:.3f} | "
                  f"{s['covered_mean_px']:.3f} / {s['covered_max_px']:.3f} |")


def water(quick: bool) -> None:
    from calib import simulate_calibration

    start = time.perf_counter()
    turbidities = [0.0, 1.0, 2.0, 3.0] if quick else [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    result = simulate_calibration(turbidities, views=10 if quick else 20, supersample=2 if quick else 3)
    print(result.table())
    print(f"\n({time.perf_counter() - start:.0f} s)")


def node(quick: bool) -> None:
    from calib import calibrate_node, compare_with_truth
    from calib import synthesise_bench
    from camchain import default_node_spec

    nominal = default_node_spec(0)
    rows = []
    print("| seed | shots used | LED max err, cam frame (mm) | LED max err, node frame (mm) | camera pos err (mm) | "
          "camera rot err (deg) | LED σ max (mm) |")
    print("|---|---|---|---|---|---|---|")
    for seed in range(2 if quick else 5):
        bench = synthesise_bench(8, seed)
        result = calibrate_node(bench.shots, node_camera=bench.node_camera, reference_camera=bench.reference_camera,
                                board=bench.board, nominal=nominal)
        e = compare_with_truth(result, bench.truth, nominal)
        rows.append(e)
        print(f"| {seed} | {len(result.shots_used)} | {e['leds_in_cam_mm_max']:.3f} | {e['leds_in_node_mm_max']:.3f} | "
              f"{e['camera_position_mm']:.3f} | {e['camera_rotation_deg']:.4f} | {e['leds_in_cam_sigma_mm_max']:.3f} |")
    worst = {k: max(r[k] for r in rows) for k in rows[0]}
    print(f"\nworst over seeds: LED {worst['leds_in_cam_mm_max']:.3f} mm (camera frame), "
          f"camera {worst['camera_position_mm']:.3f} mm / {worst['camera_rotation_deg']:.4f} deg")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--part", choices=("real", "water", "node"), action="append")
    args = parser.parse_args()
    for part in args.part or ("real", "water", "node"):
        print(f"\n## {part}\n")
        {"real": real, "water": water, "node": node}[part](args.quick)


if __name__ == "__main__":
    main()
