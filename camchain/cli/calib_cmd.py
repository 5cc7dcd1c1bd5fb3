"""`camchain calib`: calibrate node cameras (in air and in water) and the LED geometry.

Sub-commands: ``intrinsics`` (real images -> camera model files), ``board`` (a
printable board), ``simulate`` (rendered in-water boards -> recovered vs true
intrinsics, by turbidity), ``node`` (LED positions and camera pose in the node frame).
The CLI only parses, calls the `calib` library, prints and saves.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from camchain.cli.common import (
    bounded_int,
    non_negative_int,
    out_path,
    plot_file,
    positive_float,
    prepare_out_dir,
    resolution,
    write_atomic,
    write_json_atomic,
)
from camchain.spec import DEFAULT_DESIGN, NODE_DESIGNS

log = logging.getLogger(__name__)

CAMERA_FILES = {"opencv": "camera_opencv.yaml", "ros": "camera_info.yaml", "kalibr": "camchain.yaml"}
BOARD_HELP = (
    "chessboard:COLSxROWS[:SQUARE_M] (inner corners; a 10x7-square board is 9x6) or "
    "charuco:COLSxROWS:SQUARE_M:MARKER_M[:DICT] (squares)"
)


def register(subparsers) -> None:  # type: ignore[no-untyped-def]
    from calib.boards import MAX_DPI, MIN_DPI

    parser = subparsers.add_parser(
        "calib", help="calibrate cameras and node geometry",
        description="Calibrate node cameras (intrinsics, in air or in water) and node LED geometry.",
    )
    sub = parser.add_subparsers(dest="calib_command", metavar="SUBCOMMAND")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])

    p = sub.add_parser(
        "intrinsics", help="calibrate a camera from board images",
        description=(
            "Detect the board (sub-pixel), calibrate pinhole + OpenCV distortion, report RMS, "
            "per-image errors, dropped images, standard deviations and a split-half "
            "cross-validation. With --out DIR writes DIR/camera_opencv.yaml (OpenCV "
            "FileStorage), DIR/camera_info.yaml (ROS), DIR/camchain.yaml (Kalibr), "
            "DIR/calibration.json (all figures) and DIR/calibration.png (coverage + residuals)."
        ),
    )
    p.add_argument("images", nargs="+", help="board images (any format OpenCV reads)")
    p.add_argument("--board", required=True, help=BOARD_HELP)
    p.add_argument("--out", metavar="DIR", type=out_path, help="output directory for the model files, JSON and plot")
    p.add_argument("--plot", metavar="FILE.png", type=plot_file, help="write the coverage/residual picture here")
    p.add_argument(
        "--dist-model", default="auto", choices=("auto", "k1k2p1p2k3", "k1k2p1p2", "k1k2", "none"),
        help="distortion terms to estimate (others held at 0); default auto: the model that best predicts "
             "views it was not fitted to (5-fold cross-validation; a simpler one within 5 %% of the best wins)",
    )
    p.add_argument(
        "--max-view-rms", type=positive_float, metavar="PX",
        help="drop views whose RMS error exceeds PX pixels and calibrate again",
    )
    p.add_argument(
        "--split", default="alternate", choices=("alternate", "first-second", "none"),
        help="cross-validation split of the used views (default %(default)s: even/odd)",
    )
    p.add_argument(
        "--allow-implausible", action="store_true",
        help="save the model even when the fit is implausible (a poorly determined focal length, "
             "the principal point off the image): by default that is an error, exit 2",
    )
    p.set_defaults(func=cmd_intrinsics)

    p = sub.add_parser(
        "board", help="write a printable board (PNG + PDF)",
        description="Write STEM.png and STEM.pdf: the board at its true physical size on a page.",
    )
    p.add_argument("--board", required=True, help=BOARD_HELP + "; SQUARE_M is required here")
    p.add_argument("--output", required=True, type=out_path, metavar="STEM", help="output path without extension")
    p.add_argument("--page", default="a4", help="a4, a3, letter or fit (default %(default)s)")
    p.add_argument("--dpi", type=_dpi, default=300.0,
                   help=f"raster resolution, {MIN_DPI:g}..{MAX_DPI:g} (default %(default)s)")
    p.set_defaults(func=cmd_board)

    _register_later_commands(sub)


def _dpi(text: str) -> float:
    from calib.boards import MAX_DPI, MIN_DPI

    value = positive_float(text)
    if not MIN_DPI <= value <= MAX_DPI:
        raise argparse.ArgumentTypeError(f"must be in {MIN_DPI:g}..{MAX_DPI:g}, got {text}")
    return value


def _turbidity_list(text: str) -> list[float]:
    try:
        values = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"turbidities must be comma-separated numbers, got {text!r}") from None
    if not values or any(not (v >= 0 and v < 1e3) for v in values):
        raise argparse.ArgumentTypeError(f"turbidities must be >= 0 (1/m), got {text!r}")
    return values


def _register_later_commands(sub) -> None:  # type: ignore[no-untyped-def]
    """simulate and node (kept apart so each stays readable)."""
    p = sub.add_parser(
        "simulate", help="calibrate a flat-port camera from rendered in-water boards",
        description=(
            "Ray-cast board images through the true in-water RPi v2 camera (flat port), "
            "render/'s water model and sensor noise, calibrate them like real images, and "
            "print recovered vs true focal length and distortion per turbidity (a Markdown "
            "table). --out DIR also writes simulate.json and one example image per turbidity."
        ),
    )
    p.add_argument("--turbidity", type=_turbidity_list, default=[0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0],
                   metavar="C1,C2,...", help="beam attenuation at green, 1/m (default 0,0.5,...,3)")
    p.add_argument("--water-type", default="3C", help="Jerlov type for the R:G:B spectrum (default %(default)s)")
    p.add_argument("--board", default="chessboard:9x6:0.03", help=BOARD_HELP + " (default %(default)s)")
    p.add_argument("--views", type=bounded_int(1, 500), default=20,
                   help="views per turbidity, at most 500 (default %(default)s)")
    p.add_argument("--optics", choices=("snell", "model"), default="snell",
                   help="snell: physical flat port; model: the CameraModel polynomial (default %(default)s)")
    p.add_argument("--supersample", type=bounded_int(1, 8), default=3,
                   help="sub-pixels per side, 1..8 (default %(default)s)")
    p.add_argument("--resolution", type=resolution, default=(640, 480), help="WxH (default 640x480)")
    p.add_argument("--dist-model", default="k1k2p1p2k3", choices=("k1k2p1p2k3", "k1k2p1p2", "k1k2"),
                   help="distortion terms to estimate (default %(default)s)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed, >= 0 (default %(default)s)")
    p.add_argument("--out", metavar="DIR", type=out_path, help="write simulate.json, table.md and example images here")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "node", help="measure a node's LED positions and camera pose (bench procedure)",
        description=(
            "Bench calibration of one node (procedure: see calib/node.py): a reference camera "
            "sees the node's lit LEDs and the board, the node's camera sees the board, in K >= 3 "
            "shots with the node turned between shots. Writes the node spec (YAML/JSON) the "
            "localiser reads. --simulate renders a bench with a known, perturbed node instead "
            "and prints the errors against the truth."
        ),
    )
    p.add_argument("--node-camera", metavar="FILE", help="the node camera's model (OpenCV/ROS/Kalibr)")
    p.add_argument("--reference-camera", metavar="FILE", help="the reference camera's model")
    p.add_argument("--board", default="chessboard:9x6:0.04", help=BOARD_HELP + " (default %(default)s)")
    p.add_argument("--node-images", nargs="+", default=[], metavar="IMG", help="node camera images, one per shot")
    p.add_argument("--reference-images", nargs="+", default=[], metavar="IMG",
                   help="reference camera images, same order")
    p.add_argument("--node-id", type=non_negative_int, default=0,
                   help="node id (sets its LED colour code; default 0)")
    p.add_argument("--node-design", choices=list(NODE_DESIGNS), default=DEFAULT_DESIGN, metavar="NAME",
                   help="the node's nominal LED layout, the start of the fit (default %(default)s; the thesis's "
                        "node is ring28): " + ", ".join(NODE_DESIGNS))
    p.add_argument("--reference-moved", action="store_true",
                   help="the reference camera moved between shots (default: it stayed put)")
    p.add_argument("--simulate", action="store_true", help="run on a rendered bench with known truth")
    p.add_argument("--shots", type=bounded_int(1, 100), default=8, help="--simulate: shots, at most 100 (default %(default)s)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="--simulate: seed, >= 0")
    p.add_argument("--out", metavar="FILE", type=out_path, help="write the node spec here (.yaml/.yml or .json)")
    p.set_defaults(func=cmd_node)


def _print_intrinsics(result, crossval) -> None:  # type: ignore[no-untyped-def]
    cam, std = result.camera, result.std
    print(f"board {result.board}; image {cam.width}x{cam.height}; "
          f"{len(result.views)} views, {result.corner_count} corners used; dist model {result.dist_model}")
    choice = result.extra.get("model_choice")
    if choice:
        scores = choice.get("held_out_rms_px", {})
        print(f"distortion model {choice['chosen']}: {choice['reason']}"
              + ("" if not scores else "; held-out RMS " + ", ".join(f"{m} {e:.3f}" for m, e in scores.items()) + " px"))
    print(f"RMS reprojection error: {result.rms_px:.4f} px")
    for key in ("fx", "fy", "cx", "cy"):
        print(f"  {key:2s} = {getattr(cam, key):10.4f} ± {std[key]:.4f} px")
    for k, key in enumerate(("k1", "k2", "p1", "p2", "k3")):
        print(f"  {key:2s} = {cam.dist[k]:+10.6f} ± {std[key]:.6f}")
    print("per-image RMS (px): " + ", ".join(f"{Path(v.name).name} {v.rms_px:.3f}" for v in result.views))
    if result.dropped:
        print(f"dropped {len(result.dropped)} images:")
        for d in result.dropped:
            print(f"  {d.name}: {d.reason}")
    else:
        print("dropped images: none")
    if crossval is not None:
        s = crossval.summary()
        print(
            f"cross-validation ({s['split']}, {s['views'][0]}+{s['views'][1]} views): the two half-models "
            f"project {s['disagreement_mean_px']:.3f} px apart on average, {s['disagreement_max_px']:.3f} px "
            f"at worst, over a 16-px grid covering the image; inside the area the corners cover "
            f"{s['covered_mean_px']:.3f} / {s['covered_max_px']:.3f} px; after the best common rotation "
            f"{s['rotation_compensated_mean_px']:.3f} / {s['rotation_compensated_max_px']:.3f} px "
            f"(half fx {s['fx'][0]:.2f} / {s['fx'][1]:.2f})"
        )


def cmd_intrinsics(args: argparse.Namespace) -> int:
    from calib.boards import BoardSpec
    from calib.crossval import cross_validate
    from calib.intrinsics import calibrate_intrinsics, implausible, view_rms_outliers
    from calib.model_choice import uncovered_corners
    from camchain.errors import CalibrationError

    board = BoardSpec.parse(args.board)
    out = prepare_out_dir(args.out) if args.out is not None else None
    result = calibrate_intrinsics(
        args.images, board, dist_model=args.dist_model, max_view_rms_px=args.max_view_rms
    )
    crossval = None
    if args.split != "none":
        detections = [(v.name, v.detection) for v in result.views]
        if len(detections) >= 6:
            crossval = cross_validate(
                detections, result.camera.size, board, dist_model=result.dist_model, split=args.split
            )
        else:
            log.warning("only %d views: no cross-validation (needs 6)", len(detections))
    _print_intrinsics(result, crossval)
    outliers = view_rms_outliers(result)
    if outliers:
        log.warning("views with an outlying RMS (a wrong or blurred detection? --max-view-rms drops them): %s",
                    ", ".join(f"{Path(n).name} {e:.3f} px" for n, e in outliers.items()))
    uncovered = uncovered_corners(result)
    if uncovered:
        log.warning("no board corner in the image's %s (of a 3x3 grid): the distortion there is extrapolated; "
                    "add views with the board in those corners", ", ".join(uncovered))
    problems = implausible(result)
    if problems and not args.allow_implausible:
        raise CalibrationError("implausible calibration, nothing saved: " + "; ".join(problems)
                               + " — check --board and the images (or --allow-implausible)")
    for problem in problems:
        log.warning("implausible calibration: %s", problem)
    summary = result.summary()
    summary["view_rms_outliers_px"] = outliers
    summary["implausible"] = problems
    summary["uncovered_image_corners"] = uncovered
    if crossval is not None:
        summary["crossval"] = crossval.summary()
    _save_intrinsics(result, summary, crossval, out, args.plot)
    return 0


def _save_intrinsics(result, summary, crossval, out: Path | None, plot: str | None) -> None:  # type: ignore[no-untyped-def]
    from calib.plots import plot_calibration
    from camchain.io.camera_yaml import save_camera_model

    plot_path = Path(plot) if plot else (out / "calibration.png" if out else None)
    if plot_path:
        plot_calibration(result, plot_path, crossval=crossval)
        print(f"wrote {plot_path}")
    if out:
        for fmt, name in CAMERA_FILES.items():
            save_camera_model(result.camera, out / name, fmt, std=result.std)
        write_json_atomic(out / "calibration.json", summary)
        print(f"wrote {', '.join(str(out / n) for n in CAMERA_FILES.values())}, {out / 'calibration.json'}")


def cmd_board(args: argparse.Namespace) -> int:
    from calib.boards import BoardSpec, write_printable_board
    from camchain.errors import ConfigError

    board = BoardSpec.parse(args.board)
    if ":" not in args.board.split(":", 2)[-1] and board.square_m == 1.0:
        raise ConfigError("give the square size in metres for a printable board, e.g. chessboard:9x6:0.025")
    parent = Path(args.output).parent
    prepare_out_dir(parent if str(parent) else ".")
    printed = write_printable_board(board, args.output, page=args.page, dpi=args.dpi)
    pw, ph = printed.page_size_m
    bw, bh = printed.board_size_m
    print(
        f"{board}: board {bw * 1e3:.1f} x {bh * 1e3:.1f} mm (square {board.square_m * 1e3:.2f} mm) "
        f"on a {pw * 1e3:.0f} x {ph * 1e3:.0f} mm page at {printed.dpi:g} dpi; print at 100 % scale"
    )
    print("wrote " + ", ".join(printed.paths))
    return 0



def cmd_simulate(args: argparse.Namespace) -> int:
    from calib.boards import BoardSpec
    from calib.simulate import TOLERANCE_FX_REL, TOLERANCE_PROJECTION_PX, simulate_calibration
    from camchain.camera import rpi_v2_camera

    out = prepare_out_dir(args.out) if args.out is not None else None
    result = simulate_calibration(
        args.turbidity, truth=rpi_v2_camera(args.resolution), board=BoardSpec.parse(args.board),
        water_type=args.water_type, views=args.views, seed=args.seed, supersample=args.supersample,
        optics=args.optics, keep_images=out is not None, dist_model=args.dist_model,
    )
    table = result.table()
    print(table)
    print(
        f"stated tolerance in clear water: |fx error| < {100 * TOLERANCE_FX_REL:.1f} %, "
        f"projection error vs truth < {TOLERANCE_PROJECTION_PX:g} px mean over the image"
    )
    if out:
        import cv2
        import numpy as np

        write_atomic(out / "table.md", table + "\n")
        write_json_atomic(out / "simulate.json", {
            "optics": result.optics, "board": str(result.board),
            "truth": {"fx": result.truth.fx, "fy": result.truth.fy, "cx": result.truth.cx,
                      "cy": result.truth.cy, "dist": [float(d) for d in result.truth.dist]},
            "rows": [r.summary() for r in result.rows],
        })
        for turbidity, image in result.example_images.items():
            ok, png = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
            if ok:
                write_atomic(out / f"view_c{turbidity:g}.png", png.tobytes())
        print(f"wrote {out / 'table.md'}, {out / 'simulate.json'} and example images")
    return 0


def _read_rgb(path: str):  # type: ignore[no-untyped-def]
    import cv2

    from camchain.errors import CalibrationError

    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise CalibrationError(f"cannot read image {path!r}")
    return image[..., ::-1].copy()


def cmd_node(args: argparse.Namespace) -> int:
    from calib.boards import BoardSpec
    from calib.node import BenchShot, calibrate_node, compare_with_truth
    from camchain.io.camera_yaml import load_camera_model
    from camchain.errors import ConfigError
    from camchain.io.node_yaml import save_node_spec
    from camchain.spec import default_node_spec

    nominal = default_node_spec(args.node_id, design=args.node_design)
    truth = None
    if args.simulate:
        from calib.node_bench import synthesise_bench

        bench = synthesise_bench(args.shots, args.seed, board=BoardSpec.parse(args.board), node_id=args.node_id,
                                 design=args.node_design)
        shots, node_cam, ref_cam, truth = bench.shots, bench.node_camera, bench.reference_camera, bench.truth
    else:
        if not (args.node_camera and args.reference_camera):
            raise ConfigError("give --node-camera and --reference-camera (or --simulate)")
        if len(args.node_images) != len(args.reference_images) or not args.node_images:
            raise ConfigError(
                f"need one reference image per node image, got {len(args.node_images)} node and "
                f"{len(args.reference_images)} reference images"
            )
        node_cam, ref_cam = load_camera_model(args.node_camera), load_camera_model(args.reference_camera)
        shots = [
            BenchShot(Path(n).name, _read_rgb(n), _read_rgb(r))
            for n, r in zip(args.node_images, args.reference_images)
        ]
    result = calibrate_node(
        shots, node_camera=node_cam, reference_camera=ref_cam, board=BoardSpec.parse(args.board),
        nominal=nominal, reference_fixed=not args.reference_moved,
    )
    spec = result.spec
    print(f"node {args.node_id} ({spec.code_letters}): {len(result.shots_used)} shots used; RMS "
          + ", ".join(f"{k} {v:.3f} px" for k, v in result.rms_px.items()))
    for name, reason in result.dropped.items():
        print(f"  dropped {name}: {reason}")
    sigma_mm = 1e3 * result.leds_in_cam_sigma_m
    for j, (p, s) in enumerate(zip(spec.led_positions_in_node, sigma_mm)):
        print(f"  LED {j} ({spec.led_colours[j].name.lower()}): node frame "
              f"({1e3 * p[0]:+8.2f}, {1e3 * p[1]:+8.2f}, {1e3 * p[2]:+8.2f}) mm, σ ≤ {s.max():.2f} mm")
    assert spec.node_from_cam is not None
    t = 1e3 * spec.node_from_cam[:3, 3]
    print(f"  camera in node frame: ({t[0]:+.2f}, {t[1]:+.2f}, {t[2]:+.2f}) mm")
    summary = result.summary()
    if truth is not None:
        errors = compare_with_truth(result, truth, nominal)
        summary["errors_vs_truth"] = errors
        print(
            f"vs truth: LED positions max {errors['leds_in_node_mm_max']:.3f} mm in the node frame, "
            f"max {errors['leds_in_cam_mm_max']:.3f} mm (RMS {errors['leds_in_cam_mm_rms']:.3f}) in the camera "
            f"frame; camera position {errors['camera_position_mm']:.3f} mm, rotation "
            f"{errors['camera_rotation_deg']:.4f} deg"
        )
    if args.out is not None:
        parent = Path(args.out).parent
        prepare_out_dir(parent if str(parent) else ".")
        save_node_spec(spec, args.out, calibration={k: v for k, v in summary.items() if k not in (
            "led_positions_in_node_m", "node_from_cam")} | {"procedure": "camchain calib node"})
        print(f"wrote {args.out}")
    return 0
