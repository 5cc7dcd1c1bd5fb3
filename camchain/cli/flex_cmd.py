"""`camchain flex`: the thesis's flex-sensor chain (ch. 4) as a comparator.

Sub-commands: ``forward`` (end point of given readings), ``montecarlo`` (reading noise
propagated to the end point), ``compare`` (the flex chain on a simulated tether shape,
as `camchain run` reports it), ``precision`` (reading precision needed for a target
end-point σ, fig. 4.19), ``gamma`` (separation-angle error, eqs. 4.14–4.18) and
``budget`` (sensor count, cost and power, eqs. 4.1, 4.19, 5.1). Each can save a plot
(``--plot FILE.png``) and print JSON (``--json``). Angles are radians unless the option
says degrees; lengths are metres. The CLI only parses, calls `camchain.flex`, prints
and saves.
"""

from __future__ import annotations

import ast
import json
import logging
import math
import operator
import sys
from typing import Any

import numpy as np

from camchain import constants
from camchain.cli.common import bounded_int, finite_float, non_negative_int, plot_file, positive_int, write_atomic
from camchain.errors import FlexError

log = logging.getLogger(__name__)

# Limits (stated in --help and on refusal): beyond them a run takes hours or more memory than a machine has.
MAX_SENSORS = 100_000
MAX_JACOBIAN_SENSORS = 2_000  # precision builds an (N, N) batch for the Jacobian
MAX_ITERATIONS = 100_000_000
MAX_CHAIN_ANGLES = 10**11  # iterations x sensors of one Monte Carlo run: ~2 h at ~1.6e7 angles/s
MAX_CHUNK_ANGLES = 1 << 26  # iterations x sensors held at once: ~0.5 GB per float64 temporary

METHOD_HELP = "separation method: 1 arc, 2 chord, 3 tip-tangent, 4 mean (default %(default)s)"
JUNCTION_HELP = (
    "frame of the next sensor: 'chord' = thesis eq. 4.9 (the previous chord), "
    "'tangent' = the tether's tangent (default %(default)s)"
)

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def parse_angle(text: str) -> float:
    """One angle: a number or a small expression in ``pi`` (``pi/2``, ``-3*pi/4``)."""

    def value(node: ast.AST) -> float:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = value(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](value(node.left), value(node.right))
        raise ValueError

    try:
        result = value(ast.parse(text.strip(), mode="eval").body)
    except (SyntaxError, ValueError, ZeroDivisionError):
        raise FlexError(f"not an angle: {text!r} (use numbers or expressions like pi/2)") from None
    if not math.isfinite(result):
        raise FlexError(f"angle must be finite: {text!r}")
    return result


def parse_angles(text: str | None, *, degrees: bool = False) -> np.ndarray:
    """Comma-separated angles -> (N,) radians; `FlexError` if there are none."""
    items = [t for t in (text or "").split(",") if t.strip()]
    if not items:
        raise FlexError("no sensor angles given (e.g. --angles=0,pi/2,pi/2,-pi)")
    values = np.array([parse_angle(t) for t in items])
    return np.radians(values) if degrees else values


def parse_floats(text: str, what: str) -> list[float]:
    try:
        values = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise FlexError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if not values:
        raise FlexError(f"no {what} given")
    return values


def _add_chain_options(p: Any, *, separation: float, method: str, junction: str, lead_in: float) -> None:
    p.add_argument("--sensor-length", type=finite_float, default=constants.FLEX_SENSOR_LENGTH_M, metavar="L",
                   help="active length of each sensor, m (default %(default)s)")
    p.add_argument("--separation", type=finite_float, default=separation, metavar="S",
                   help="gap after each sensor, m (default %(default)s)")
    p.add_argument("--method", default=method, help=METHOD_HELP)
    p.add_argument("--junction", default=junction, help=JUNCTION_HELP)
    p.add_argument("--lead-in", type=finite_float, default=lead_in, metavar="M",
                   help="straight piece from the base to the first sensor, m (default %(default)s)")


def _add_output_options(p: Any) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--plot", metavar="FILE.png", type=plot_file, help="save a plot of what was computed")


def _save_plot(path: str | None, make_png: Any) -> None:
    if path:
        try:
            write_atomic(path, make_png())
        except OSError as exc:
            raise FlexError(f"cannot write plot {path!r}: {exc.strerror or exc}") from None
        log.info("plot saved to %s", path)


def _add_forward_parser(sub: Any) -> None:
    """`camchain flex forward`: the end point of given readings."""
    p = sub.add_parser(
        "forward", help="end point of a chain of readings",
        description="End point (x across, y along the deployment) of a planar flex chain "
        "(eqs. 4.4-4.11). Negative first angles need '=': --angles=-pi/2,0.",
    )
    p.add_argument("--angles", required=True, help="comma-separated readings, rad (expressions in pi allowed)")
    p.add_argument("--degrees", action="store_true", help="the angles are in degrees")
    _add_chain_options(p, separation=0.0, method="3", junction="chord", lead_in=0.0)
    p.add_argument("--lead-out", type=finite_float, default=0.0, metavar="M",
                   help="straight piece after the last section, m (default %(default)s)")
    _add_output_options(p)
    p.set_defaults(func=cmd_forward)


def _add_montecarlo_parser(sub: Any) -> None:
    """`camchain flex montecarlo`: reading noise propagated to the end point."""
    p = sub.add_parser(
        "montecarlo", help="reading noise propagated to the end point",
        description="Monte Carlo of a straight chain (all readings 0, deployed along y) with "
        "noisy readings (§4.3.2); error = estimate minus the noise-free end point.",
    )
    p.add_argument("--sensors", type=bounded_int(1, MAX_SENSORS), default=541, metavar="N",
                   help=f"number of sensors, at most {MAX_SENSORS} (default %(default)s)")
    _add_chain_options(p, separation=0.0, method="3", junction="chord", lead_in=0.0)
    p.add_argument("--sigma-deg", type=finite_float, default=constants.FLEX_SIGMA_DEG, metavar="S",
                   help="reading noise, degrees: σ (gaussian) or half-width (uniform) (default %(default)s)")
    p.add_argument("--noise", default="gaussian", help="gaussian or uniform (default %(default)s)")
    p.add_argument("--iterations", type=bounded_int(1, MAX_ITERATIONS), default=100_000, metavar="K",
                   help=f"noisy chains drawn, at most {MAX_ITERATIONS:.0e} and {MAX_CHAIN_ANGLES:.0e} "
                        "sensor readings in all (default %(default)s); the expected time is logged after "
                        "the first chunk")
    p.add_argument("--seed", type=non_negative_int, default=0, metavar="Q", help="random seed, >= 0 (default %(default)s)")
    p.add_argument("--chunk", type=positive_int, default=None, metavar="K",
                   help=f"iterations per chunk (default: ~2^20 angles; at most {MAX_CHUNK_ANGLES:.1e} angles)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_output_options(p)
    p.set_defaults(func=cmd_montecarlo)


def _add_precision_parser(sub: Any) -> None:
    """`camchain flex precision`: the reading precision needed for a target end-point σ."""
    p = sub.add_parser(
        "precision", help="reading precision needed for a target end-point σ (fig. 4.19)",
        description="First-order (eq. 4.13) reading σ at which the across-track end-point σ "
        "reaches the target, checked by Monte Carlo, plus a Monte Carlo sweep of σ.",
    )
    p.add_argument("--target-std", type=finite_float, default=0.1, metavar="M", help="target σ across, m (default %(default)s)")
    p.add_argument("--sensors", type=bounded_int(1, MAX_JACOBIAN_SENSORS), default=300, metavar="N",
                   help=f"number of sensors, at most {MAX_JACOBIAN_SENSORS} (default %(default)s)")
    _add_chain_options(p, separation=constants.FLEX_SEPARATION_M, method="3", junction="chord", lead_in=0.0)
    p.add_argument("--noise", default="gaussian", help="gaussian or uniform (default %(default)s)")
    p.add_argument("--sweep-deg", default="0.001,0.003,0.01,0.02,0.03,0.1,0.3,1,3.1",
                   help="σ values for the sweep, degrees (default %(default)s)")
    p.add_argument("--iterations", type=bounded_int(1, MAX_ITERATIONS // 10), default=20_000, metavar="K",
                   help="per σ (default %(default)s)")
    p.add_argument("--seed", type=non_negative_int, default=0, metavar="Q", help="random seed, >= 0 (default %(default)s)")
    _add_output_options(p)
    p.set_defaults(func=cmd_precision)


def _add_compare_parser(sub: Any) -> None:
    """`camchain flex compare`: the flex chain on a simulated tether shape."""
    p = sub.add_parser(
        "compare", help="the flex chain on a simulated tether shape",
        description="Simulate flex readings from a render/ tether shape (projected on its "
        "best-fit plane) and score the flex chain's end point against the true end, as under "
        "the 'flex' key of camchain run's result.json. --trials repeats the noise draw.",
    )
    p.add_argument("--scenario", default="s-curve", help="render/ scenario (default %(default)s)")
    p.add_argument("--length", type=finite_float, default=constants.DEFAULT_TETHER_LENGTH_M, metavar="M",
                   help="tether length, m (default %(default)s)")
    _add_chain_options(p, separation=constants.FLEX_SEPARATION_M, method="3", junction="tangent",
                       lead_in=constants.FLEX_LEAD_IN_M)
    p.add_argument("--sigma-deg", type=finite_float, default=constants.FLEX_SIGMA_DEG, metavar="S",
                   help="reading noise, degrees (default %(default)s)")
    p.add_argument("--noise", default="gaussian", help="gaussian or uniform (default %(default)s)")
    p.add_argument("--trials", type=bounded_int(1, 100_000), default=1, metavar="K",
                   help="noise draws, at most 100000 (default %(default)s)")
    p.add_argument("--seed", type=non_negative_int, default=0, metavar="Q", help="random seed, >= 0 (default %(default)s)")
    _add_output_options(p)
    p.set_defaults(func=cmd_compare)


def _add_gamma_parser(sub: Any) -> None:
    """`camchain flex gamma`: the end-point error from unseen bends γ in the separations."""
    p = sub.add_parser(
        "gamma", help="end-point error from unseen bends γ in the separations",
        description="One section's error against γ (eqs. 4.14-4.17, figs. 4.22-4.23) and the "
        "inward-spiral worst case's MSE (eq. 4.18, figs. 4.26-4.27).",
    )
    p.add_argument("--sensor-length", type=finite_float, default=constants.FLEX_SENSOR_LENGTH_M, metavar="L",
                   help="active length, m (default %(default)s)")
    p.add_argument("--separation", type=finite_float, default=constants.FLEX_SEPARATION_M, metavar="S",
                   help="gap after each sensor, m (default %(default)s)")
    p.add_argument("--sections", type=bounded_int(1, MAX_SENSORS), default=300, metavar="N",
                   help=f"sections in the spiral, at most {MAX_SENSORS} (default %(default)s)")
    p.add_argument("--gamma-max-deg", type=finite_float, default=1.0, metavar="G", help="spiral γ range 0..G (default %(default)s)")
    p.add_argument("--steps", type=bounded_int(1, 10_000), default=11,
                   help="number of γ values in the table, at most 10000 (default %(default)s)")
    p.add_argument("--single-max-deg", type=finite_float, default=90.0, metavar="G",
                   help="one-section γ range 0..G (default %(default)s)")
    _add_output_options(p)
    p.set_defaults(func=cmd_gamma)


def _add_budget_parser(sub: Any) -> None:
    """`camchain flex budget`: sensor count, cost and power against the camera chain."""
    p = sub.add_parser(
        "budget", help="sensor count, cost and power against the camera chain",
        description="Eqs. 4.1 and 4.19 for each sampling interval, beside eq. 5.1 for camera nodes.",
    )
    p.add_argument("--tether-length", type=finite_float, default=constants.DEFAULT_TETHER_LENGTH_M, metavar="M",
                   help="default %(default)s")
    p.add_argument("--intervals", default="0.1,0.2,0.5,1.0", help="sampling intervals L+s, m (default %(default)s)")
    p.add_argument("--sensor-type", default="flex", help="flex or strain-gauge (default %(default)s)")
    p.add_argument("--dimensions", type=int, default=3, help="2 or 3 (default %(default)s)")
    p.add_argument("--camera-spacing", type=finite_float, default=constants.DEFAULT_SPACING_M, metavar="M",
                   help="camera node spacing, m (default %(default)s)")
    _add_output_options(p)
    p.set_defaults(func=cmd_budget)


def register(subparsers) -> None:  # type: ignore[no-untyped-def]
    """Add ``camchain flex`` and its sub-commands (one ``_add_*_parser`` each) to the CLI."""
    parser = subparsers.add_parser(
        "flex", help="the flex-sensor chain comparator (thesis ch. 4)",
        description="The thesis's flex-sensor chain: forward kinematics, Monte Carlo error "
        "propagation, required precision, separation-angle error and budget.",
    )
    sub = parser.add_subparsers(dest="flex_command", metavar="SUBCOMMAND")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])
    _add_forward_parser(sub)
    _add_montecarlo_parser(sub)
    _add_precision_parser(sub)
    _add_compare_parser(sub)
    _add_gamma_parser(sub)
    _add_budget_parser(sub)

def _layout(args: Any, n_sensors: int, lead_out: float = 0.0) -> Any:
    from camchain.flex.model import FlexLayout

    return FlexLayout(n_sensors, args.sensor_length, args.separation, args.lead_in, lead_out)


def cmd_forward(args: Any) -> int:
    from camchain.flex import model as flex

    theta = parse_angles(args.angles, degrees=args.degrees)
    layout = _layout(args, len(theta), args.lead_out)
    method, junction = flex.Method.parse(args.method), flex.Junction.parse(args.junction)
    end = flex.end_point(theta, layout, method=method, junction=junction)
    joints = flex.joint_points(theta, layout, method=method, junction=junction)
    if args.json:
        print(json.dumps({
            "end_m": [float(v) for v in end], "joints_m": joints.tolist(),
            "method": int(method), "junction": junction.value, "layout": layout.to_json(),
        }))
    else:
        print(f"flex chain: {layout.n_sensors} sensors of {layout.sensor_length_m:g} m, separation "
              f"{layout.separation_m:g} m, method {int(method)}, {junction.value} junction")
        print(f"end point: x = {end[0]:.4f} m (across), y = {end[1]:.4f} m (along)")
    _save_plot(args.plot, lambda: _plots().forward_png(theta, layout, method=method, junction=junction))
    return 0


def _plots() -> Any:
    from camchain.flex import plots as flex_plots

    return flex_plots


def cmd_montecarlo(args: Any) -> int:
    from camchain.flex import model as flex
    from camchain.flex import montecarlo as flex_montecarlo

    _check_montecarlo_size(args)
    layout = _layout(args, args.sensors)
    result = flex_montecarlo.monte_carlo(
        np.zeros(args.sensors), layout, sigma_rad=_sigma_rad(args.sigma_deg), iterations=args.iterations,
        rng=np.random.default_rng(args.seed), noise=args.noise, method=args.method, junction=args.junction,
        chunk_iterations=args.chunk, progress=not args.no_progress and sys.stderr.isatty(),
    )
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        noise = f"{result.noise.value} {'σ' if result.noise is flex.NoiseModel.GAUSSIAN else '±'}{args.sigma_deg:g}°"
        print(f"{layout.n_sensors} sensors of {layout.sensor_length_m:g} m, separation {layout.separation_m:g} m, "
              f"method {int(result.method)}, {result.junction.value} junction, {noise}")
        print(f"noise-free end point: ({result.nominal_end_m[0]:.4f}, {result.nominal_end_m[1]:.4f}) m")
        print(f"{'axis':<12}{'mean error':>14}{'mean |error|':>14}{'std':>12}  (m)")
        for name, s in (("x (across)", result.x), ("y (along)", result.y)):
            print(f"{name:<12}{s.mean_error_m:>14.4f}{s.mean_abs_error_m:>14.4f}{s.std_m:>12.4f}")
        print(f"{result.iterations} iterations in {result.seconds:.2f} s")
    _save_plot(args.plot, lambda: _plots().montecarlo_png(result))
    return 0


def _check_montecarlo_size(args: Any) -> None:
    """Refuse a Monte Carlo run too long or too big for one go (the limits stated)."""
    angles = args.iterations * args.sensors
    if angles > MAX_CHAIN_ANGLES:
        raise FlexError(f"{args.iterations} iterations x {args.sensors} sensors is {angles:.2e} readings; the limit "
                        f"is {MAX_CHAIN_ANGLES:.0e} (about 2 hours): fewer iterations or sensors")
    if args.chunk and args.chunk * args.sensors > MAX_CHUNK_ANGLES:
        raise FlexError(f"--chunk {args.chunk} x {args.sensors} sensors holds {args.chunk * args.sensors:.2e} "
                        f"readings at once; the limit is {MAX_CHUNK_ANGLES:.2e}")


def _sigma_rad(sigma_deg: float) -> float:
    if sigma_deg < 0:
        raise FlexError(f"noise sigma must be >= 0 degrees, got {sigma_deg}")
    return math.radians(sigma_deg)


def cmd_precision(args: Any) -> int:
    from camchain.flex import montecarlo as mc

    layout = _layout(args, args.sensors)
    theta0 = np.zeros(args.sensors)
    kw = {"noise": args.noise, "method": args.method, "junction": args.junction}
    required = mc.required_sigma_rad(args.target_std, theta0, layout, **kw)
    rng = np.random.default_rng(args.seed)
    check = mc.monte_carlo(theta0, layout, sigma_rad=required, iterations=args.iterations, rng=rng, keep_samples=0, **kw)
    sweep_deg = parse_floats(args.sweep_deg, "sweep sigmas")
    if any(not (math.isfinite(v) and v > 0) for v in sweep_deg):
        raise FlexError(f"sweep sigmas must be finite and > 0 degrees, got {args.sweep_deg!r}")
    sweep = [mc.monte_carlo(theta0, layout, sigma_rad=math.radians(v), iterations=args.iterations, rng=rng,
                              keep_samples=0, **kw) for v in sweep_deg]
    if args.json:
        print(json.dumps({
            "target_std_m": args.target_std, "required_sigma_deg": math.degrees(required),
            "check": check.to_json(),
            "sweep": [{"sigma_deg": v, "x_std_m": r.x.std_m, "y_std_m": r.y.std_m,
                       "x_mean_error_m": r.x.mean_error_m, "y_mean_error_m": r.y.mean_error_m}
                      for v, r in zip(sweep_deg, sweep)],
        }))
    else:
        print(f"{layout.n_sensors} sensors of {layout.sensor_length_m:g} m, separation {layout.separation_m:g} m "
              f"({layout.length_m:.3f} m), method {int(check.method)}, {check.junction.value} junction, {check.noise.value}")
        print(f"{'sigma (deg)':>12}{'x std (m)':>12}{'y std (m)':>12}{'x mean (m)':>12}{'y mean (m)':>12}")
        for v, r in zip(sweep_deg, sweep):
            print(f"{v:>12.4g}{r.x.std_m:>12.4g}{r.y.std_m:>12.4g}{r.x.mean_error_m:>12.4g}{r.y.mean_error_m:>12.4g}")
        print(f"needed for σ_x = {args.target_std:g} m: σ = {math.degrees(required):.4f}° (first order, eq. 4.13); "
              f"Monte Carlo at that σ: x std {check.x.std_m:.4f} m, x mean {check.x.mean_error_m * 1e3:.2f} mm, "
              f"y mean {check.y.mean_error_m * 1e3:.3f} mm, y std {check.y.std_m * 1e3:.3f} mm")
    _save_plot(args.plot, lambda: _plots().precision_png(
        sweep_deg, [r.x.std_m for r in sweep], target_std_m=args.target_std, required_deg=math.degrees(required)))
    return 0


def cmd_compare(args: Any) -> int:
    from camchain.flex.readings import compare_flex
    from render.shapes import make_shape

    from camchain.io.dataset import MAX_TETHER_LENGTH_M

    if not 0 < args.length <= MAX_TETHER_LENGTH_M:
        raise FlexError(f"--length must be in (0, {MAX_TETHER_LENGTH_M:g}] m, got {args.length:g}")
    pitch = args.sensor_length + args.separation
    if pitch > 0 and args.length / pitch > MAX_SENSORS:
        raise FlexError(f"{args.length:g} m at {pitch:g} m per sensor is over {MAX_SENSORS} sensors")
    shape = make_shape(args.scenario, args.length)
    rng = np.random.default_rng(args.seed)
    runs = [compare_flex(shape.points_m, shape.arc_m, rng=rng, sensor_length_m=args.sensor_length,
                         separation_m=args.separation, method=args.method, sigma_deg=args.sigma_deg,
                         lead_in_m=args.lead_in, noise=args.noise, junction=args.junction)
            for _ in range(args.trials)]
    norms = np.array([r["error_world_norm_m"] for r in runs])
    first = runs[0]
    if args.json:
        out = dict(first)
        if args.trials > 1:
            out["trials"] = {"n": args.trials, "error_world_norm_m": norms.tolist(),
                             "mean_error_world_norm_m": float(norms.mean()),
                             "median_error_world_norm_m": float(np.median(norms))}
        print(json.dumps(out))
    else:
        lay = first["layout"]
        print(f"{args.scenario}, {args.length:g} m: {lay['n_sensors']} sensors of {lay['sensor_length_m']:g} m every "
              f"{lay['sampling_interval_m']:g} m (lead-in {lay['lead_in_m']:g} m, lead-out {lay['lead_out_m']:.3f} m), "
              f"method {first['method']} ({first['method_name']}), {first['junction']} junction, "
              f"{first['noise']['model']} {first['noise']['sigma_deg']:g}°")
        print(f"plane: {first['plane']['rms_out_of_plane_m']:.3f} m RMS out of plane")
        print(f"true end (plane):       ({first['true_end_plane_m'][0]:.3f}, {first['true_end_plane_m'][1]:.3f}) m")
        print(f"noise-free flex end:    ({first['noise_free_end_plane_m'][0]:.3f}, {first['noise_free_end_plane_m'][1]:.3f}) m"
              f"  (model error {np.linalg.norm(first['model_error_plane_m']):.3f} m)")
        print(f"flex estimate (plane):  ({first['estimated_end_plane_m'][0]:.3f}, {first['estimated_end_plane_m'][1]:.3f}) m"
              f"  (error {first['error_plane_norm_m']:.3f} m; 3D {first['error_world_norm_m']:.3f} m)")
        if args.trials > 1:
            print(f"{args.trials} noise draws: 3D end error mean {norms.mean():.3f} m, median {np.median(norms):.3f} m, "
                  f"min {norms.min():.3f} m, max {norms.max():.3f} m")
    _save_plot(args.plot, lambda: _plots().compare_png(shape.points_m, first))
    return 0


def cmd_gamma(args: Any) -> int:
    from camchain.flex import gamma as flex_gamma

    for name, v in (("--gamma-max-deg", args.gamma_max_deg), ("--single-max-deg", args.single_max_deg)):
        if v < 0:
            raise FlexError(f"{name} must be >= 0, got {v}")
    single_g = np.radians(np.linspace(0.0, args.single_max_deg, 91))
    single = flex_gamma.single_section_error_m(single_g, sensor_length_m=args.sensor_length, separation_m=args.separation)
    table_g = np.radians(np.linspace(0.0, args.gamma_max_deg, args.steps))
    spiral = flex_gamma.spiral_mse(table_g, n_sections=args.sections, sensor_length_m=args.sensor_length,
                                   separation_m=args.separation)
    dense = spiral if args.steps >= 51 else flex_gamma.spiral_mse(
        np.radians(np.linspace(0.0, args.gamma_max_deg, 101)), n_sections=args.sections,
        sensor_length_m=args.sensor_length, separation_m=args.separation)
    if args.json:
        print(json.dumps({
            "single": {"gamma_deg": np.degrees(single_g).tolist(), "error_x_m": single[:, 0].tolist(),
                       "error_y_m": single[:, 1].tolist()},
            "spiral": spiral.to_json(),
        }))
    else:
        print(f"one section (sensor {args.sensor_length:g} m straight, separation {args.separation:g} m at γ): "
              f"actual − model at γ = 90°: ({single[-1, 0] * 100:.3f}, {single[-1, 1] * 100:.3f}) cm"
              if args.single_max_deg == 90 else
              f"one section: actual − model at γ = {args.single_max_deg:g}°: "
              f"({single[-1, 0] * 100:.3f}, {single[-1, 1] * 100:.3f}) cm")
        print(f"inward spiral: {spiral.n_sections} sections ({spiral.n_points} points), every separation bent by γ")
        print(f"{'gamma (deg)':>12}{'MSE x (m^2)':>14}{'MSE y (m^2)':>14}{'end err x (m)':>15}{'end err y (m)':>15}")
        for g, mx, my, e in zip(np.degrees(spiral.gamma_rad), spiral.mse_x_m2, spiral.mse_y_m2, spiral.end_error_m):
            print(f"{g:>12.3f}{mx:>14.4f}{my:>14.4f}{e[0]:>15.4f}{e[1]:>15.4f}")
    _save_plot(args.plot, lambda: _plots().gamma_png(single_g, single, dense))
    return 0


def cmd_budget(args: Any) -> int:
    from camchain.flex import budget as flex_budget

    intervals = parse_floats(args.intervals, "intervals")
    flex = [flex_budget.flex_budget(tether_length_m=args.tether_length, interval_m=i, sensor_type=args.sensor_type,
                                    dimensions=args.dimensions) for i in intervals]
    camera = flex_budget.camera_budget(tether_length_m=args.tether_length, spacing_m=args.camera_spacing)
    if args.json:
        print(json.dumps({"flex": [b.to_json() for b in flex], "camera": camera.to_json()}))
    else:
        print(f"{args.tether_length:g} m tether")
        print(f"{'system':<18}{'interval (m)':>13}{'nodes':>7}{'sensors':>9}{'cost (GBP)':>12}{'power (W)':>11}")
        for b in (*flex, camera):
            power = "n/a" if b.power_w is None else f"{b.power_w:.3f}"
            print(f"{b.system:<18}{b.interval_m:>13g}{b.nodes:>7d}{b.sensors:>9d}{b.cost_gbp:>12.2f}{power:>11}")
        print("cost: the sensors alone for the flex chain (eq. 4.1), whole nodes for the camera chain; "
              "power: eq. 4.19 and eq. 5.1")
    _save_plot(args.plot, lambda: _plots().budget_png(flex, camera))
    return 0
