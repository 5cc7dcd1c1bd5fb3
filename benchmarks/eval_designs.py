"""Robot error, stated σ and links used for every node design (issue 10, item 8).

    python3 benchmarks/eval_designs.py [--designs ring28,axial] [--shapes 100-102] [--no-s-curve] [--markdown]

Each design is rendered and localised with the same spec (`camchain run --node-design D`)
on the default s-curve and on the held-out random shapes given (c = 0.3 /m, seed 1).
"""

from __future__ import annotations

import argparse
import logging

from camchain import NODE_DESIGNS
from render import run_closed_loop


def _range(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--designs", default=",".join(NODE_DESIGNS), help="comma-separated design names")
    parser.add_argument("--shapes", default="100-102", help="random shape seeds, A-B")
    parser.add_argument("--no-s-curve", action="store_true", help="random shapes only")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    cases = [] if args.no_s_curve else [("s-curve", 0)]
    cases += [("random", k) for k in _range(args.shapes)]
    print("| design | shape | robot error m | stated σ m | NEES | links used |" if args.markdown else
          "design        shape        error m   σ m     NEES   links")
    if args.markdown:
        print("|---|---|---|---|---|---|")
    for design in args.designs.split(","):
        for scenario, shape_seed in cases:
            out = run_closed_loop(scenario=scenario, shape_seed=shape_seed, node_design=design, progress=False)
            robot = out.result["robot"]
            used = sum(1 for link in out.result["links"] if link["used"])
            total = len(out.result["links"])
            err = robot["error_m"]
            cells = [design, scenario if scenario != "random" else f"random {shape_seed}",
                     "lost" if err is None else f"{err:.3f}", f"{robot.get('sigma_m') or float('nan'):.3f}",
                     f"{robot.get('nees') or float('nan'):.1f}", f"{used}/{total}"]
            if robot.get("verdict") and robot["verdict"] != "ok":
                cells[2] += f" ({robot['verdict']})"
            print("| " + " | ".join(cells) + " |" if args.markdown else
                  f"{cells[0]:13s} {cells[1]:12s} {cells[2]:>9s} {cells[3]:>7s} {cells[4]:>6s} {cells[5]:>7s}", flush=True)


if __name__ == "__main__":
    main()
