"""`camchain run`: render a simulated chain, localise it from its pixels, report.

Parse, call `render.closed_loop.run_closed_loop` (where the simulator and the localiser
meet), print, save.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from camchain import constants
from camchain.cli.common import (
    non_negative_float,
    positive_float,
    positive_int,
    prepare_out_dir,
    resolution,
)
from camchain.evaluate import format_table
from camchain.io.results import save_run
from render.closed_loop import SCENARIOS, WATER_TYPES, run_closed_loop
from render.faults import FAULT_HELP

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
localiser saw; they look dark), estimate.tum / truth.tum (TUM: id x y z qx qy qz qw)
and chain.png (top view with 2-σ ellipses).
"""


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
    p.add_argument("--frames", type=positive_int, default=None, metavar="N",
                   help="localise N frames, each on its own (default 1; 6 for --scenario dynamic, "
                        "where the robot drives through the vessel at 0.2 m/s and the tether "
                        "follows the lumped-mass model)")
    p.add_argument("--seed", type=int, default=1, help="random seed of the sensor noise (default 1)")
    p.add_argument("--resolution", type=resolution, default=None,
                   metavar="WxH", help="node camera resolution (default 640x480, or the --camera file's own)")
    p.add_argument("--camera", metavar="FILE",
                   help="calibrated camera model (OpenCV, ROS camera_info or Kalibr YAML) "
                        "used both to render and to localise; default: RPi camera v2 behind a flat port")
    p.add_argument("--bend-sigma-deg", type=non_negative_float, default=1.0, metavar="DEG",
                   help="σ of the tether's smooth-bend prior per node span, degrees "
                        "(default 1; 0 turns the prior off)")
    p.add_argument("--node-spec", action="append", default=[], metavar="ID=FILE",
                   help="a calibrated node spec (camchain calib node) for node ID; repeatable. "
                        "The simulator builds that node to it and the localiser uses it")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="simulate a hardware or scene fault; repeatable. " + FAULT_HELP)
    p.add_argument("--out", metavar="DIR",
                   help="write DIR/result.json, the rendered images, TUM trajectories and a plot")
    p.add_argument("--json", action="store_true", help="print result.json to stdout instead of the table")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_main)


def build_config(args: argparse.Namespace) -> dict[str, Any]:
    """Every parameter of the run, as recorded in result.json."""
    return {
        "turbidity_per_m": args.turbidity,
        "water_type": args.water,
        "scenario": args.scenario,
        "length_m": args.length,
        "spacing_m": args.spacing,
        "seed": args.seed,
        "frames": args.frames or (6 if args.scenario == "dynamic" else 1),
        "resolution": list(args.resolution) if args.resolution else None,
        "camera_file": args.camera,
        "node_specs": list(args.node_spec),
        "views_ahead": constants.VIEWS_AHEAD,
        "bend_sigma_deg": args.bend_sigma_deg,
        "faults": list(args.fault),
    }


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


def _main(args: argparse.Namespace) -> int:
    out_dir = prepare_out_dir(args.out) if args.out else None
    config = build_config(args)
    t0 = time.perf_counter()
    output = run_closed_loop(
        turbidity_per_m=args.turbidity, water_type=args.water, scenario=args.scenario,
        length_m=args.length, spacing_m=args.spacing, seed=args.seed,
        resolution_px=args.resolution, camera_file=args.camera,
        node_spec_files=parse_node_specs(args.node_spec), bend_sigma_deg=args.bend_sigma_deg,
        frames=config["frames"], faults=args.fault,
        progress=not args.no_progress, config=config,
    )
    output.result["timings_s"]["total"] = time.perf_counter() - t0
    if out_dir is not None:
        save_run(
            out_dir, result=output.result, frames=output.frames, chain=output.chain,
            frame_sequence=output.frame_images, tether_points_m=output.shape.points_m,
            pillars=getattr(output.shape, "pillars", ()),
            position_cov_world=output.localisation.estimate.position_cov_world,
        )
    if args.json:
        import json

        print(json.dumps(output.result, indent=2))
    else:
        print(format_table(output.result))
        for frame in output.result.get("frames", []):
            err = frame["robot"]["error_m"]
            print(f"frame {frame['index']}: robot error {'not localised' if err is None else f'{err:.3f} m'}, "
                  f"{frame['nodes_localised']} nodes localised, {frame['links_used']} links used")
        if "flex" in output.result and output.result["flex"].get("error_m") is not None:
            print(f"flex-sensor chain on the same tether: end-point error {output.result['flex']['error_m']:.3f} m")
        if out_dir is not None:
            print(f"wrote {out_dir / 'result.json'}")
    return 0
