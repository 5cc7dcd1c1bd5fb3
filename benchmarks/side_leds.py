"""What hides ring70-peek's side LEDs, and a node whose side LEDs sit above the axis.

1. On the s-curve (30 m, c = 0.3, seed 1, perfect nodes), for every link where the
   simulator sees 2 of node j's 3 LEDs from camera i, the clearance (mm) of the ray from
   camera i to each LED past the tether between the nodes (a tube of radius
   8 mm round its centreline) and past each intermediate node's body
   (a cylinder round its axis): a negative clearance is what hides the LED.
2. The robot's error, σ, verdict and links used for ring28, ring70-peek and
   ring70-up30 (the 70 mm ring with its side LEDs at +30° and 150°: 35 mm above the
   axis, above the camera's 20 mm, so the rays rise away from the tether), on the
   s-curve and tuning shapes 1..N (shape seed = noise seed).

    python3 benchmarks/side_leds.py [--shapes 6] [--hardware-error default]
"""

from __future__ import annotations

import argparse

import numpy as np

from render import make_shape, run_closed_loop

VARIANT = "ring70-up30"
#: the rendered tether's radius (camchain.constants.TETHER_RADIUS_M, the 16 mm umbilical:
#: benchmarks use the public API only)
TETHER_RADIUS_M = 0.008


def _clearance_m(a: np.ndarray, b: np.ndarray, points: np.ndarray) -> float:
    """Least distance from the segment a→b to ``points`` (N, 3)."""
    d = b - a
    t = np.clip((points - a) @ d / (d @ d), 0.0, 1.0)
    return float(np.min(np.linalg.norm(points - (a + t[:, None] * d), axis=1)))


def occlusion_table() -> None:
    out = run_closed_loop(node_design="ring70-peek", seed=1, progress=False)
    chain, poses = out.chain, out.truth.world_from_node
    s = np.linspace(0.0, chain.length_m, 6001)
    tether = make_shape("s-curve", chain.length_m).positions(s)
    print("camera → node: per LED, clearance past the tether mm / past each node body between, mm")
    for ln in out.result["links"]:
        if ln["truth_leds_visible"] != 2:
            continue
        i, j = ln["from"], ln["to"]
        cam = (poses[i] @ chain.nodes[i].node_from_cam)[:3, 3]
        between = (s > chain.arc_lengths_m[i] + 0.05) & (s < chain.arc_lengths_m[j] - 0.02)
        cells = []
        for p in chain.nodes[j].led_positions_in_node:
            led = poses[j][:3, :3] @ p + poses[j][:3, 3]
            tube = _clearance_m(cam, led, tether[between]) - TETHER_RADIUS_M
            bodies = []
            for m in range(i + 1, j):
                half = chain.nodes[m].body_length_m / 2
                axis = poses[m][:3, 3] + np.linspace(-half, half, 41)[:, None] * poses[m][:3, 0]
                bodies.append(f"{(_clearance_m(cam, led, axis) - chain.nodes[m].body_radius_m) * 1e3:+.1f}")
            cells.append(f"{tube * 1e3:+.1f} / {','.join(bodies) or '-'}")
        print(f"{i:3d} → {j:3d}  " + "  |  ".join(cells) + f"   ({ln['reason'][:40] or 'used'})")


def design_table(shapes: int, hardware_error: str | None) -> None:
    designs = ("ring28", "ring70-peek", VARIANT)
    print("shape       " + "".join(f"{d:>36s}" for d in designs))
    for scenario, shape, seed in [("s-curve", 0, 1)] + [("random", k, k) for k in range(1, shapes + 1)]:
        row = []
        for design in designs:
            r = run_closed_loop(scenario=scenario, shape_seed=shape, seed=seed, node_design=design, progress=False,
                                hardware_error=hardware_error)
            robot, used = r.result["robot"], sum(ln["used"] for ln in r.result["links"])
            row.append(f"{robot['error_m']:7.3f} m σ {robot['sigma_m']:6.3f} {robot['verdict'][:7]:>7s} L{used:3d}")
        print(f"{scenario:7s} {shape:3d} " + "".join(f"{c:>36s}" for c in row), flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shapes", type=int, default=6, help="tuning shapes 1..N (default 6)")
    p.add_argument("--hardware-error", default=None, help="as camchain run (default: perfect nodes)")
    args = p.parse_args()
    occlusion_table()
    design_table(args.shapes, args.hardware_error)


if __name__ == "__main__":
    main()
