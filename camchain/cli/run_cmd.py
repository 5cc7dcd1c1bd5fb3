"""`camchain run`: render a simulated chain, localise it from its pixels, report.

The only place where the simulator (render/) and the localiser (camchain/) meet.
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from camchain import constants
from camchain.cli.common import (
    non_negative_float,
    positive_float,
    positive_int,
    prepare_out_dir,
    resolution,
    write_atomic,
    write_json_atomic,
)
from camchain.evaluate import build_result, format_table
from camchain.localise import Localisation, LocaliserConfig, localise

log = logging.getLogger(__name__)

SCENARIOS = ("s-curve", "straight", "arc", "helix", "corner", "dynamic")
WATER_TYPES = ("I", "1C", "3C", "7C", "9C")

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


@dataclass
class RunOutput:
    """The last frame's localisation (and, for --frames > 1, every frame's images)."""

    result: dict[str, Any]
    localisation: Localisation
    frames: list[Any]
    truth: Any
    shape: Any
    frame_images: list[list[Any]] | None = None
    chain: Any = None  # the ChainSpec the localiser was given (with the known base pose)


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
    }


def run_simulation(
    *,
    turbidity_per_m: float = 0.3,
    water_type: str = "3C",
    scenario: str = "s-curve",
    length_m: float = constants.DEFAULT_TETHER_LENGTH_M,
    spacing_m: float = constants.DEFAULT_SPACING_M,
    seed: int = 1,
    resolution_px: tuple[int, int] | None = None,
    camera_file: str | None = None,
    node_spec_files: dict[int, str] | None = None,
    bend_sigma_deg: float = 1.0,
    frames: int = 1,
    progress: bool = True,
    config: dict[str, Any] | None = None,
) -> RunOutput:
    """Render → detect → PnP → solve → score, for one simulated chain per frame.

    The top-level record is the last frame's; with frames > 1 ``result["frames"]``
    holds every frame's robot error, status and timings.
    """
    from camchain.camera import rpi_v2_camera
    from camchain.spec import ChainSpec
    from render.shapes import make_shape
    from render.simulate import simulate_chain
    from render.water import WaterModel

    if camera_file:
        from camchain.camera_io import load_camera_model

        camera = load_camera_model(camera_file)
        if resolution_px and camera.size != tuple(resolution_px):
            camera = camera.scaled(*resolution_px)
    else:
        camera = rpi_v2_camera(tuple(resolution_px or constants.DEFAULT_RESOLUTION))
    chain = ChainSpec(length_m=length_m, spacing_m=spacing_m, camera=camera)
    if node_spec_files:
        chain = _with_node_specs(chain, node_spec_files)
    water = WaterModel(turbidity_per_m=turbidity_per_m, water_type=water_type)
    config = dict(config or {})
    config["camera_model"] = {
        "name": camera.name, "width": camera.width, "height": camera.height,
        "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy,
        "dist_k1_k2_p1_p2_k3": [float(v) for v in camera.dist[:5]],
    }
    if scenario == "dynamic":
        from render.dynamic_scenario import dynamic_shapes

        shapes = dynamic_shapes(length_m, frames, rng=np.random.default_rng([seed, 5]), spacing_m=spacing_m)
    else:
        shapes = [make_shape(scenario, length_m)] * frames
    rng = np.random.default_rng(seed)
    localiser = LocaliserConfig(bend_sigma_rad=float(np.deg2rad(bend_sigma_deg)) if bend_sigma_deg > 0 else None)
    per_frame: list[dict[str, Any]] = []
    images: list[list[Any]] = []
    output: RunOutput | None = None
    for index, shape in enumerate(shapes):
        sim = simulate_chain(chain, shape, water, rng, progress=progress)
        # The base's pose is known at deployment (surveyed): in simulation, node 0's.
        known_base = replace(chain, world_from_base=sim.truth.world_from_node[0])
        loc = localise(sim.frames, known_base, localiser, progress=progress)
        timings = {"render": float(sim.timings_s.get("render", 0.0)), **loc.timings_s}
        extra: dict[str, Any] = {}
        flex = _flex_comparison(shape, seed)
        if flex is not None:
            extra["flex"] = flex
        result = build_result(config, loc, sim.truth, timings, truth_reasons=_truth_reasons(sim), extra=extra)
        per_frame.append({
            "index": index,
            "robot": result["robot"],
            "nodes_localised": sum(1 for n in result["nodes"] if n["estimate"] is not None),
            "links_used": sum(1 for ln in result["links"] if ln["used"]),
            "flex_error_m": (result.get("flex") or {}).get("error_m"),
            "timings_s": result["timings_s"],
        })
        images.append(sim.frames)
        output = RunOutput(result, loc, sim.frames, sim.truth, shape, chain=known_base)
        if len(shapes) > 1:
            err = result["robot"]["error_m"]
            log.info("frame %d/%d: robot error %s", index + 1, len(shapes), "lost" if err is None else f"{err:.3f} m")
    assert output is not None
    if len(shapes) > 1:
        output.result["frames"] = per_frame
        output.frame_images = images
    return output


def _with_node_specs(chain: Any, files: dict[int, str]) -> Any:
    """The chain with calibrated node specs replacing the design ones."""
    from camchain.errors import ConfigError
    from camchain.node_io import load_node_spec
    from camchain.spec import ChainSpec

    nodes = list(chain.nodes)
    for node_id, path in files.items():
        if not 0 <= node_id < len(nodes):
            raise ConfigError(f"--node-spec: node {node_id} is not in this chain (0..{len(nodes) - 1})")
        spec = load_node_spec(path)
        if node_id == len(nodes) - 1 and spec.has_camera:
            log.info("node %d is the robot: its camera in %s is ignored", node_id, path)
        nodes[node_id] = spec
    return ChainSpec(chain.length_m, chain.spacing_m, chain.camera, chain.world_from_base, tuple(nodes))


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


def _truth_reasons(sim: Any) -> dict[tuple[int, int], str] | None:
    """The simulator's own account of why a link could not be seen (for scoring only)."""
    reasons = getattr(sim, "link_truth", None)
    return dict(reasons) if reasons else None


def _flex_comparison(shape: Any, seed: int) -> dict[str, Any] | None:
    """The thesis's flex-sensor chain on the same tether (issue 3), when available."""
    from camchain.errors import FlexError
    from camchain.flex_readings import compare_flex

    rng = np.random.default_rng([seed, 4])  # a stream of its own: adding it changes nothing else
    try:
        return compare_flex(shape.points_m, shape.arc_m, rng=rng)
    except FlexError as exc:  # e.g. a tether too short for one sensor
        log.warning("no flex comparison: %s", exc)
        return {"error_m": None, "reason": str(exc)}


def _main(args: argparse.Namespace) -> int:
    out_dir = prepare_out_dir(args.out) if args.out else None
    config = build_config(args)
    t0 = time.perf_counter()
    output = run_simulation(
        turbidity_per_m=args.turbidity, water_type=args.water, scenario=args.scenario,
        length_m=args.length, spacing_m=args.spacing, seed=args.seed,
        resolution_px=args.resolution, camera_file=args.camera,
        node_spec_files=parse_node_specs(args.node_spec), bend_sigma_deg=args.bend_sigma_deg,
        frames=config["frames"],
        progress=not args.no_progress, config=config,
    )
    output.result["timings_s"]["total"] = time.perf_counter() - t0
    if out_dir is not None:
        save_outputs(out_dir, output)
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


def save_outputs(out_dir: Path, output: RunOutput) -> None:
    """result.json, one PNG per node camera, TUM trajectories (x y z qx qy qz qw), a plot."""
    import cv2

    images = out_dir / "images"
    images.mkdir(exist_ok=True)
    sets = [(images, output.frames)] if not output.frame_images else [
        (images / f"frame_{k:03d}", frames) for k, frames in enumerate(output.frame_images)
    ]
    for folder, frames in sets:
        folder.mkdir(exist_ok=True)
        for frame in frames:
            ok, png = cv2.imencode(".png", cv2.cvtColor(frame.image_rgb, cv2.COLOR_RGB2BGR))
            if ok:
                write_atomic(folder / f"node_{frame.node_id:03d}.png", png.tobytes())
    from camchain.camera_io import save_camera_model
    from camchain.dataset import dataset_record

    # The output folder is also a dataset (camchain.dataset/1) for `camchain localise`.
    save_camera_model(output.frames[0].camera, out_dir / "camera.yaml", fmt="ros")
    last = f"images/frame_{len(output.frame_images) - 1:03d}" if output.frame_images else "images"
    write_json_atomic(out_dir / "dataset.json", dataset_record(output.chain, images=last))
    write_atomic(out_dir / "estimate.tum", _tum(output.result, "estimate"))
    write_atomic(out_dir / "truth.tum", _tum(output.result, "truth"))
    try:
        plot_chain(output, out_dir / "chain.png")
    except ImportError:
        log.warning("matplotlib missing: no chain.png (pip install matplotlib)")
    write_json_atomic(out_dir / "result.json", output.result)


def _tum(result: dict[str, Any], key: str) -> str:
    """TUM trajectory: one line per node, the node index as the timestamp."""
    lines = ["# timestamp=node_id x y z qx qy qz qw"]
    for node in result["nodes"]:
        pose = node.get(key)
        if not pose:
            continue
        w, x, y, z = pose["quat_wxyz"]
        t = pose["t_m"]
        lines.append(f"{node['id']} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} {x:.9f} {y:.9f} {z:.9f} {w:.9f}")
    return "\n".join(lines) + "\n"


def plot_chain(output: RunOutput, path: Path) -> None:
    """Top view: the true tether, true and estimated nodes, 2-σ ellipses, unused nodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse, Circle

    result = output.result
    fig, ax = plt.subplots(figsize=(9, 7))
    pts = output.shape.points_m
    ax.plot(pts[:, 0], pts[:, 1], color="#d4b000", lw=2, label="tether (truth)")
    for pillar in getattr(output.shape, "pillars", ()):
        ax.add_patch(Circle(pillar.centre_xy_m, pillar.radius_m, color="0.6", alpha=0.6))
    truth = np.array([n["truth"]["t_m"] for n in result["nodes"]])
    ax.plot(truth[:, 0], truth[:, 1], "o", mfc="none", mec="k", ms=6, label="nodes (truth)")
    est_nodes = [n for n in result["nodes"] if n["estimate"]]
    if est_nodes:
        e = np.array([n["estimate"]["t_m"] for n in est_nodes])
        ax.plot(e[:, 0], e[:, 1], "x", color="tab:blue", ms=6, label="nodes (estimate)")
        for node in est_nodes:
            k = node["id"]
            cov = output.localisation.estimate.position_cov_world[k][:2, :2]
            vals, vecs = np.linalg.eigh(cov)
            angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
            ax.add_patch(Ellipse(node["estimate"]["t_m"][:2], 4 * np.sqrt(max(vals[1], 0)),
                                 4 * np.sqrt(max(vals[0], 0)), angle=angle, fill=False,
                                 color="tab:blue", alpha=0.5))
    lost = [n for n in result["nodes"] if not n["estimate"]]
    if lost:
        lo = np.array([n["truth"]["t_m"] for n in lost])
        ax.plot(lo[:, 0], lo[:, 1], "s", color="tab:red", ms=7, mfc="none", label="not localised")
    r = result["robot"]
    title = f"{result['config'].get('scenario')} · turbidity {result['config'].get('turbidity_per_m')} /m · "
    title += f"robot error {r['error_m']:.3f} m" if r["error_m"] is not None else "robot not localised"
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.axis("equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
