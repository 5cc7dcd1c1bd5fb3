"""Is the detector's stated centroid σ honest on rendered frames?

Renders a 30 m chain of the default node on random shapes (perfect nodes: the
simulator's projected LED centres are the truth), detects every camera's LEDs, matches
each visible LED to the nearest blob (within ``--match-px``), and prints, per range
band: how many, the blobs' median area, the RMS centroid error per axis, the median
stated σ (`LedBlob.sigma_px`) and the mean of ½·|e|²/σ² — 1 for an honest σ (a
χ²(2) over two), below 1 when the σ is pessimistic, above when it is overconfident.
The near nodes' σ is what sets their NEES (every node's stated σ is its Cramér–Rao
bound under the stated pixel σ), so a band far from 1 is a promise broken there.

    python3 benchmarks/centroid_sigma.py [--shape-seeds 5,7] [--turbidity 0.3] [--resolution 640x480]

Shape seeds < 100 are the tuning shapes; use fresh ones (≥ 500) to judge a change.
"""

from __future__ import annotations

import argparse

import numpy as np

from camchain import ChainSpec, rpi_v2_camera
from camchain.vision import detect_leds
from render import WaterModel, make_shape, simulate_chain

BANDS_M = ((0.0, 1.5), (1.5, 2.5), (2.5, 3.5), (3.5, 5.0))


def matched_leds(shape_seed: int, turbidity: float, size: tuple[int, int], match_px: float) -> np.ndarray:
    """(K, 5) rows: range m, blob area px, centroid error u, v px, stated σ px."""
    chain = ChainSpec(length_m=30.0, spacing_m=1.0, camera=rpi_v2_camera(size))
    sim = simulate_chain(chain, make_shape("random", 30.0, shape_seed=shape_seed), WaterModel(turbidity_per_m=turbidity),
                         np.random.default_rng(shape_seed), progress=False)
    rows = []
    for frame in sim.frames:
        truth = sim.led_truth[frame.node_id]
        blobs = detect_leds(frame.image_rgb, frame.node_id).blobs
        if not blobs:
            continue
        uv = np.array([b.uv_px for b in blobs])
        for k in np.flatnonzero(truth.visible):
            gap = np.linalg.norm(uv - truth.pixels_uv[k], axis=1)
            j = int(np.argmin(gap))
            if gap[j] < match_px:
                rows.append((truth.range_m[k], blobs[j].area_px, *(uv[j] - truth.pixels_uv[k]),
                             float(np.mean(blobs[j].sigma_px))))
    return np.array(rows, float).reshape(-1, 5)


def report(rows: np.ndarray) -> None:
    print(f"{len(rows)} visible LEDs matched to a blob")
    print(f"{'range m':>9} {'LEDs':>5} {'area px':>8} {'RMS error/axis px':>18} {'median σ px':>12} {'½|e|²/σ²':>9}")
    for lo, hi in BANDS_M:
        band = rows[(rows[:, 0] >= lo) & (rows[:, 0] < hi)]
        if not len(band):
            continue
        error, sigma = band[:, 2:4], band[:, 4]
        z2 = 0.5 * (error**2).sum(axis=1) / sigma**2
        print(f"{lo:>4.1f}–{hi:<4.1f} {len(band):>5} {np.median(band[:, 1]):>8.0f} "
              f"{np.sqrt((error**2).mean()):>18.3f} {np.median(sigma):>12.3f} {z2.mean():>9.2f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shape-seeds", default="5,7", help="random shapes to render (default 5,7: tuning shapes)")
    p.add_argument("--turbidity", type=float, default=0.3, help="c at green, 1/m (default 0.3)")
    p.add_argument("--resolution", default="640x480", help="WxH (default 640x480)")
    p.add_argument("--match-px", type=float, default=1.5, help="largest LED-to-blob distance, px (default 1.5)")
    args = p.parse_args()
    size = tuple(int(v) for v in args.resolution.lower().split("x"))
    rows = [matched_leds(int(s), args.turbidity, size, args.match_px) for s in args.shape_seeds.split(",")]  # type: ignore[arg-type]
    report(np.concatenate(rows))


if __name__ == "__main__":
    main()
