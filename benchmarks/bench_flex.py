"""Time the flex-chain Monte Carlo: 10^6 iterations of the thesis's 541-sensor chain.

The study of thesis §4.3.2: 541 sensors of 5.537 cm, no separation, eq. 4.10 (chord
junction), readings 0 plus noise of 3.10°. Prints the seconds, the peak resident
memory and the statistics next to the thesis's figures, for Gaussian noise (what the
thesis's figures match) and, with ``--uniform``, for the text's U(±3.10°).

    python3 benchmarks/bench_flex.py [--iterations 1000000] [--uniform] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import resource

import numpy as np

from camchain.flex import FlexLayout, monte_carlo

THESIS = {"x_std_m": 9.68, "x_mean_error_m": 0.01, "y_mean_abs_error_m": 2.79, "y_std_m": 3.00}


def run(noise: str, iterations: int, seed: int) -> None:
    layout = FlexLayout(541, 0.05537)
    result = monte_carlo(np.zeros(541), layout, sigma_rad=math.radians(3.10), iterations=iterations,
                         rng=np.random.default_rng(seed), noise=noise, junction="chord", keep_samples=0)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    per = result.seconds / (iterations * layout.n_sensors) * 1e9
    print(f"{noise}: {iterations} iterations x {layout.n_sensors} sensors in {result.seconds:.1f} s "
          f"({per:.1f} ns per sensor reading), peak RSS {rss_mb:.0f} MB")
    print(f"  x (across): mean {result.x.mean_error_m:+.3f} m, mean |err| {result.x.mean_abs_error_m:.3f} m, "
          f"std {result.x.std_m:.3f} m   (thesis: mean {THESIS['x_mean_error_m']} m, std {THESIS['x_std_m']} m)")
    print(f"  y (along):  mean {result.y.mean_error_m:+.3f} m, mean |err| {result.y.mean_abs_error_m:.3f} m, "
          f"std {result.y.std_m:.3f} m   (thesis: |mean| {THESIS['y_mean_abs_error_m']} m, std {THESIS['y_std_m']} m)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=1_000_000)
    parser.add_argument("--uniform", action="store_true", help="also run uniform noise in ±3.10°")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    run("gaussian", args.iterations, args.seed)
    if args.uniform:
        run("uniform", args.iterations, args.seed)


if __name__ == "__main__":
    main()
