"""`camchain run`: render a simulated chain, localise it from its pixels, report.

Parse, call `render.closed_loop.run_closed_loop` (where the simulator and the localiser
meet), print, save.
"""

from __future__ import annotations

import argparse
import logging
import time
from typing import Any

from camchain import constants
from camchain.aiding import AIDING_HELP, parse_aiding
from camchain.cli.common import (
    bounded_int,
    non_negative_float,
    non_negative_int,
    out_path,
    positive_float,
    prepare_out_dir,
    resolution,
    staged_output,
)
from camchain.cli.recordings import add_recording_options, check_recording_options, open_recordings, run_frame_recorder
from camchain.errors import ConfigError
from camchain.evaluate import format_table
from camchain.io.dataset import MAX_NODES, MAX_TETHER_LENGTH_M, check_chain_size
from camchain.io.results import save_run
from camchain.spec import DEFAULT_DESIGN, NODE_DESIGNS
from render.closed_loop import SCENARIOS, WATER_TYPES, run_closed_loop
from render.capture import check_capture
from render.faults import FAULT_HELP

log = logging.getLogger(__name__)

MAX_FRAMES = 1000
MAX_HELD_IMAGE_BYTES = 8 << 30  # the frames a run keeps for --out and the table
# Measured: about 0.25 s to render and localise one node camera's 640x480 frame.
SECONDS_PER_MEGAPIXEL_FRAME = 0.8

HELP = """\
Render a simulated tether with camera + LED nodes in turbid water, detect the LED
triplets in every node camera's image, solve the chain with gtsam, and report each
node's pose error and the robot's.

Turbidity: --turbidity is the beam attenuation coefficient c at green, in 1/m
(c = absorption + scattering). Red and blue scale with the water type's spectrum
(--water, Jerlov types from DOMAIN.md; default 3C, coastal: c_R = 1.26·c, c_B = 1.51·c).
0 is ideally clear water (no attenuation, no backscatter, no halo); 0.3 is clear
coastal water; 1 is murky; 3 is a turbid harbour (only the nearest LEDs remain).

Output: a table per node (who saw it, position error against the simulator's truth,
stated 1-σ), why unused links were unused, the robot's error, and the thesis's
flex-sensor chain on the same tether for comparison. With --out DIR: result.json
(schema camchain.result/1), images/node_NNN.png (the linear 8-bit frames the
localiser saw; they look dark), estimate.tum / truth.tum (TUM: id x y z qx qy qz qw),
chain.png (top view with 2-σ ellipses) and report.html (the run at a glance: `camchain
report --help`); node_specs/node_NNN.yaml for the nodes
given --node-spec, so the folder is a dataset for `camchain localise`. The set is
written into a temporary folder beside DIR and moved in at the end; a DIR that holds
another run is refused unless --force (which replaces that run's files).
With --rerun FILE.rrd and/or --mcap FILE.mcap: every frame as a recording for the
rerun viewer and for Foxglove (pip install 'camchain[viz]'; see the README's "Viewers
and recordings").

Limits: at most {nodes} nodes and {length:g} m of tether, {frames} frames, and {gib} GiB
of frames held in memory; a big run logs its estimated memory and time first.
""".format(nodes=MAX_NODES, length=MAX_TETHER_LENGTH_M, frames=MAX_FRAMES, gib=MAX_HELD_IMAGE_BYTES >> 30)


def register(subparsers: argparse._SubParsersAction) -> None:  # noqa: SLF001
    p = subparsers.add_parser(
        "run", help="simulate a chain in turbid water and localise the robot",
        description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--turbidity", type=non_negative_float, default=0.3, metavar="C",
                   help="beam attenuation at green, 1/m (default 0.3; 0 = clear water)")
    p.add_argument("--water", choices=WATER_TYPES, default="3C",
                   help="water type whose spectrum scales red and blue (default 3C)")
    p.add_argument("--scenario", choices=SCENARIOS, default="s-curve",
                   help="tether shape (default s-curve)")
    p.add_argument("--length", type=positive_float, default=constants.DEFAULT_TETHER_LENGTH_M,
                   metavar="M", help="tether length in metres (default 30)")
    p.add_argument("--spacing", type=positive_float, default=constants.DEFAULT_SPACING_M,
                   metavar="M", help="arc length between nodes in metres (default 1)")
    p.add_argument("--frames", type=bounded_int(1, MAX_FRAMES), default=None, metavar="N",
                   help="localise N frames, each on its own (default 1; 6 for --scenario dynamic, "
                        "where the robot drives through the vessel at 0.2 m/s and the tether "
                        "follows the lumped-mass model)")
    p.add_argument("--capture-period", type=positive_float, default=None, metavar="S",
                   help="asynchronous capture, --scenario dynamic only: from when the robot reaches cruising "
                        "speed (2 s), every node camera captures every S seconds (0.1 = 10 Hz) on its own "
                        "free-running clock (a phase drawn in [0, S) per node), while the tether moves; each "
                        "view is rendered at its own capture time and its frame carries that time. The batch "
                        "localiser solves each frame set as one snapshot (the asynchrony is an error it does "
                        "not model), scored against the truth at the set's mean capture time. Default: every "
                        "camera at once, the frames spread over the whole drive")
    p.add_argument("--capture-jitter", type=non_negative_float, default=0.0, metavar="S",
                   help="with --capture-period: each capture is off its clock's tick by up to ±S seconds "
                        "(uniform, drawn per node per frame; below half the period, e.g. 0.02; default 0)")
    p.add_argument("--capture-sync", action="store_true",
                   help="with --capture-period: one shared trigger instead of free-running clocks (every "
                        "camera at the frame set's reference time, up to its jitter): the synchronous "
                        "baseline at the same times")
    p.add_argument("--seed", type=non_negative_int, default=1,
                   help="random seed of the sensor noise, an integer >= 0 (default 1)")
    p.add_argument("--hardware-error", default=None,
                   metavar="LED_MM,MOUNT_DEG,MOUNT_MM[,CLAMP_MM,ROLL_DEG[,FOCAL_PCT,PRINCIPAL_PX]]",
                   help="build each simulated node off its spec by these 1-σ errors (LEDs and mount per axis, "
                        "clamp along and roll about the tether, the camera's focal length and principal point; "
                        "'default' = 0.5,0.2,0.5,5,1,0.3,1; default: perfect nodes); the localiser keeps the "
                        "nominal specs and is told these tolerances")
    p.add_argument("--aiding", default=None, metavar="SENSOR[,SENSOR...]",
                   help=AIDING_HELP)
    p.add_argument("--shape-seed", type=non_negative_int, default=0, metavar="N",
                   help="which random tether shape, for --scenario random (an integer >= 0, default 0): "
                        "smooth random 3D curvature and torsion, straight stretches, a sag")
    p.add_argument("--resolution", type=resolution, default=None,
                   metavar="WxH", help="node camera resolution (default 640x480, or the --camera file's own)")
    p.add_argument("--camera", metavar="FILE",
                   help="calibrated camera model (OpenCV, ROS camera_info or Kalibr YAML) "
                        "used both to render and to localise; default: RPi camera v2 behind a flat port")
    p.add_argument("--node-design", choices=list(NODE_DESIGNS), default=DEFAULT_DESIGN, metavar="NAME",
                   help="the nodes' LED layout, in the simulator and the localiser (default %(default)s): "
                        + "; ".join(f"{d.name}: {d.description}" for d in NODE_DESIGNS.values()))
    p.add_argument("--bend-sigma-deg", type=non_negative_float, default=None, metavar="DEG",
                   help="σ of the tether's smooth-bend prior per node span, degrees (default: from the "
                        "tether's physics, κ_rms·s²/(6ℓ) with κ_rms 0.12 /m and ℓ 3.5 m: 0.33° at 1 m "
                        "spacing; 0 turns the prior off)")
    p.add_argument("--sheath-spans", action="store_true",
                   help="also measure every span's bend from its camera's view of the yellow sheath "
                        "(default off: it changed nothing measurable on the tuning shapes; see the README)")
    p.add_argument("--node-spec", action="append", default=[], metavar="ID=FILE",
                   help="a calibrated node spec (camchain calib node) for node ID; repeatable. "
                        "The simulator builds that node to it and the localiser uses it")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="simulate a hardware or scene fault; repeatable. " + FAULT_HELP)
    p.add_argument("--out", metavar="DIR", type=out_path,
                   help="write DIR/result.json, the rendered images, TUM trajectories, a plot and report.html")
    p.add_argument("--force", action="store_true", help="--out may replace the run already in DIR")
    add_recording_options(p)
    p.add_argument("--json", action="store_true", help="print result.json to stdout instead of the table")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_main)


def build_config(args: argparse.Namespace) -> dict[str, Any]:
    """The run's parameters as given, for result.json (`run_closed_loop` adds the camera
    model, the parsed faults and the hardware error)."""
    return {
        "turbidity_per_m": args.turbidity,
        "water_type": args.water,
        "scenario": args.scenario,
        "length_m": args.length,
        "spacing_m": args.spacing,
        "seed": args.seed,
        "shape_seed": args.shape_seed,
        "frames": args.frames or (6 if args.scenario == "dynamic" else 1),
        "resolution": list(args.resolution) if args.resolution else None,
        "camera_file": args.camera,
        "node_specs": list(args.node_spec),
        "views_ahead": constants.VIEWS_AHEAD,
        "bend_sigma_deg": args.bend_sigma_deg,
        "sheath_spans": args.sheath_spans,
        "capture_period_s": args.capture_period,
        "capture_jitter_s": args.capture_jitter,
        "capture_free_running": not args.capture_sync,
    }


def check_capture_options(args: argparse.Namespace) -> None:
    """Refuse capture options that cannot apply, before any rendering (`ConfigError`)."""
    if args.capture_period is None and (args.capture_jitter or args.capture_sync):
        raise ConfigError("--capture-jitter and --capture-sync need --capture-period S (e.g. 0.1 for 10 Hz)")
    if args.capture_period is not None and args.scenario != "dynamic":
        raise ConfigError(f"--capture-period needs a moving tether (--scenario dynamic), not --scenario {args.scenario}")
    try:
        check_capture(args.capture_period, args.capture_jitter)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("the capture jitter", "--capture-jitter")) from None


def parse_node_specs(items: list[str]) -> dict[int, str]:
    """["3=node3.yaml", ...] -> {3: "node3.yaml"}; ConfigError on a malformed item."""
    from camchain.errors import ConfigError

    out: dict[int, str] = {}
    for item in items:
        node, sep, path = item.partition("=")
        if not sep or not node.strip().isdigit() or not path:
            raise ConfigError(f"--node-spec must look like ID=FILE, got {item!r}")
        out[int(node)] = path
    return out


def check_run_size(args: argparse.Namespace, frames: int) -> None:
    """Refuse a run that cannot fit (limits stated); log the estimated memory and time of
    a big one."""
    nodes = check_chain_size(args.length, args.spacing)
    width, height = args.resolution or _camera_size(args.camera) or constants.DEFAULT_RESOLUTION
    held = nodes * frames * width * height * 3
    if held > MAX_HELD_IMAGE_BYTES:
        raise ConfigError(f"{nodes} nodes x {frames} frames at {width}x{height} hold {held / 2**30:.1f} GiB of "
                          f"frames; the limit is {MAX_HELD_IMAGE_BYTES >> 30} GiB (fewer frames, nodes or pixels)")
    seconds = nodes * frames * width * height * 1e-6 * SECONDS_PER_MEGAPIXEL_FRAME
    if seconds > 120 or held > 1 << 30:
        log.info("a big run: %d nodes x %d frames at %dx%d, about %.1f GiB of frames and roughly %.0f min",
                 nodes, frames, width, height, held / 2**30, seconds / 60)


def _camera_size(camera_file: str | None) -> tuple[int, int] | None:
    if not camera_file:
        return None
    from camchain.io.camera_yaml import load_camera_model

    return load_camera_model(camera_file).size


def _main(args: argparse.Namespace) -> int:
    config = build_config(args)
    aiding = parse_aiding(args.aiding)  # a bad sensor name fails before any rendering
    check_capture_options(args)
    check_run_size(args, config["frames"])
    check_recording_options(args)
    out_dir = prepare_out_dir(args.out, force=args.force) if args.out is not None else None
    t0 = time.perf_counter()
    with open_recordings(args, f"camchain run --scenario {args.scenario}") as record:
        output = _run(args, config, aiding, run_frame_recorder(record))
    output.result["timings_s"]["total"] = time.perf_counter() - t0
    _print(args, output)
    _report_recordings(args)
    if out_dir is not None:  # after the table: a write error must not lose the result
        with staged_output(out_dir) as stage:
            save_run(
                stage, result=output.result, frames=output.frames, chain=output.chain,
                frame_sequence=output.frame_images, tether_points_m=output.shape.points_m,
                pillars=getattr(output.shape, "pillars", ()),
                position_cov_world=output.localisation.estimate.position_cov_world, aiding=output.aiding,
            )
        if not args.json:
            print(f"wrote {out_dir / 'result.json'} and the run's images, trajectories, plot and report.html "
                  f"in {out_dir}")
    return 0


def _report_recordings(args: argparse.Namespace) -> None:
    if not args.json:
        for option, viewer in (("rerun", "rerun"), ("mcap", "Foxglove")):
            if getattr(args, option, None):
                print(f"wrote {getattr(args, option)} (open it in {viewer})")


def _run(args: argparse.Namespace, config: dict[str, Any], aiding: Any, on_frame: Any) -> Any:
    return run_closed_loop(
        turbidity_per_m=args.turbidity, water_type=args.water, scenario=args.scenario,
        length_m=args.length, spacing_m=args.spacing, seed=args.seed, shape_seed=args.shape_seed,
        hardware_error=args.hardware_error, node_design=args.node_design,
        resolution_px=args.resolution, camera_file=args.camera,
        node_spec_files=parse_node_specs(args.node_spec), bend_sigma_deg=args.bend_sigma_deg,
        sheath_spans=args.sheath_spans, frames=config["frames"], faults=args.fault,
        progress=not args.no_progress, config=config, aiding=[k.value for k in aiding], on_frame=on_frame,
        capture_period_s=args.capture_period, capture_jitter_s=args.capture_jitter,
        capture_free_running=not args.capture_sync,
    )


def _print(args: argparse.Namespace, output: Any) -> None:
    """The result: JSON, or the table and the per-frame and flex lines."""
    if args.json:
        import json

        print(json.dumps(output.result, indent=2))
    else:
        print(format_table(output.result))
        aiding = output.result["config"].get("aiding") or {}
        if aiding.get("sensors"):
            print(f"aiding: {', '.join(aiding['sensors'])} (stated σ: see result.json config.aiding; --help)")
        for frame in output.result.get("frames", []):
            err = frame["robot"]["error_m"]
            robot = frame["robot"]
            detail = "not localised" if err is None else (
                f"{err:.3f} m (σ {robot['sigma_m']:.3f} m, {robot.get('verdict') or '-'})")
            stamps = list((frame.get("capture") or {}).get("capture_times_s", {}).values())
            when = f", captured {min(stamps):.3f}–{max(stamps):.3f} s" if stamps else ""
            print(f"frame {frame['index']}: robot error {detail}, "
                  f"{frame['nodes_localised']} nodes localised, {frame['links_used']} links used{when}")
        _print_stream(output.result.get("stream"))


def _print_stream(stream: dict[str, Any] | None) -> None:
    """A sequence's smoother against frame by frame: the robot's RMS and mean NEES, and
    the self-calibrated mounts."""
    if not stream:
        return

    def fmt(value: float | None, unit: str = " m") -> str:
        return "-" if value is None else f"{value:.3f}{unit}"

    rms, nees, lost = stream["robot_rms_common_m"], stream["robot_mean_nees"], stream["robot_lost"]
    print(f"streaming smoother (window {stream['window_epochs']} epochs): robot RMS where none is lost — frame by "
          f"frame {fmt(rms['snapshot'])}, filtered {fmt(rms['filtered'])}, smoothed {fmt(rms['smoothed'])}; "
          f"mean NEES {fmt(nees['snapshot'], '')} / {fmt(nees['filtered'], '')} / {fmt(nees['smoothed'], '')}; "
          f"lost {lost['snapshot']} / {lost['filtered']} / {lost['smoothed']} frame sets")
    mounts = stream["mounts"]
    if mounts["per_camera"]:
        print(f"self-calibrated mounts: rotation error RMS {fmt(mounts['rms_calibrated_deg'], '°')} as calibrated, "
              f"{fmt(mounts['rms_self_calibrated_deg'], '°')} self-calibrated ({len(mounts['per_camera'])} cameras)")
