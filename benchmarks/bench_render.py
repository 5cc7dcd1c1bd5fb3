"""Print node-views rendered per second for a 31-node and a 121-node chain (640×480).

A view is one node camera's frame: GL raster + distortion warp, water model, LEDs and
sensor noise. A camera should not pay for nodes it cannot see, so views/s should be
about the same for both chains.

Per chain, in the same run (passes alternate, best of ``--repeat``):

- the default render (pyrender's 4× MSAA: today's images, bit for bit) against the
  raster without MSAA (``msaa_samples=0``: faster, but not the same images: aliased
  silhouettes add and move blobs), with the stages of a view: GL raster + warp, and
  water + LEDs + sensor noise;
- the floor of the sensor model: one float32 standard normal per pixel and channel
  (the noise stream every frame must draw to stay the same frame).

    python3 benchmarks/bench_render.py [--views N] [--scenario s-curve] [--turbidity 0.3] [--repeat 2]

``--views N`` renders N evenly spaced cameras of each chain (default: every camera).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from camchain import ChainSpec
from render import ChainScene, WaterModel, make_shape, render_view


def views_pass(chain, shape, world_from_node, cameras, water, msaa_samples):  # type: ignore[no-untyped-def]
    """One pass over ``cameras``: (views/s, raster ms, water ms, meshes per view, last colour, last range)."""
    rng = np.random.default_rng(0)
    with ChainScene(chain, shape, world_from_node, msaa_samples=msaa_samples) as scene:
        render_view(scene, cameras[0], water, rng)  # warm-up: GL context, shader compile, framebuffer
        raster = water_s = 0.0
        visible = []
        t0 = time.perf_counter()
        for k in cameras:
            _, _, times = render_view(scene, k, water, rng)
            raster += times["raster"]
            water_s += times["water"]
            visible.append(scene.last_visible_count)
        total = time.perf_counter() - t0
        colour, depth = scene.render(cameras[len(cameras) // 2])
        range_m = scene.range_m(depth, cameras[len(cameras) // 2])
    n = len(cameras)
    return n / total, 1e3 * raster / n, 1e3 * water_s / n, float(np.mean(visible)), colour, range_m


def best_ms(run, repeat: int) -> float:  # type: ignore[no-untyped-def]
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def bench(length_m: float, scenario: str, turbidity: float, views: int | None, repeat: int) -> None:
    chain = ChainSpec(length_m=length_m, spacing_m=1.0)
    shape = make_shape(scenario, length_m)
    world_from_node = chain.world_from_base @ shape.node_poses(chain.arc_lengths_m)
    cameras = chain.camera_ids()
    if views is not None and views < len(cameras):
        cameras = [cameras[int(i)] for i in np.linspace(0, len(cameras) - 1, views)]
    water = WaterModel(turbidity)
    t0 = time.perf_counter()
    ChainScene(chain, shape, world_from_node).close()
    build_s = time.perf_counter() - t0
    runs: dict[int, list] = {4: [], 0: []}
    for _ in range(repeat):
        for samples in (4, 0):
            runs[samples].append(views_pass(chain, shape, world_from_node, cameras, water, samples))
    best = {s: max(r, key=lambda v: v[0]) for s, r in runs.items()}
    colour = best[4][4]
    normal_ms = best_ms(lambda: np.random.default_rng(0).standard_normal(colour.shape[:2] + (3,), dtype=np.float32),
                        5 * repeat)
    for samples, label in ((4, "MSAA 4 (default)"), (0, "MSAA 0 (not same)")):
        rate, raster, water_ms, meshes = best[samples][:4]
        print(f"{chain.node_count:>6d} {len(cameras):>6d} {label:>18} {build_s:>8.2f} {rate:>8.1f} {raster:>10.1f} "
              f"{water_ms:>9.1f} {meshes:>7.1f}")
    print(f"{'':>13} sensor-noise floor (one float32 standard normal per pixel and channel) {normal_ms:5.1f} ms/view")

def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--views", type=int, default=None, help="cameras per chain (default: all)")
    parser.add_argument("--scenario", default="s-curve")
    parser.add_argument("--turbidity", type=float, default=0.3)
    parser.add_argument("--repeat", type=int, default=2, help="passes per raster setting (best is printed)")
    parser.add_argument("--lengths", default="30,120")
    args = parser.parse_args()
    print(f"scenario {args.scenario}, turbidity {args.turbidity} /m, 640x480, 1 m spacing")
    print(f"{'nodes':>6} {'views':>6} {'raster':>18} {'build s':>8} {'views/s':>8} {'raster ms':>10} {'water ms':>9} "
          f"{'meshes':>7}")
    for length in (float(v) for v in args.lengths.split(",")):
        bench(length, args.scenario, args.turbidity, args.views, args.repeat)
    print("raster = GL render + distortion warp; water = water model + LEDs + sensor noise;")
    print("meshes = node bodies + tether segments in the scene per view (after culling).")


if __name__ == "__main__":
    main()
