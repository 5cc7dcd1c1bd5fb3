"""Print node-views rendered per second for a 31-node and a 121-node chain (640×480).

A view is one node camera's frame: GL raster + distortion warp, water model, LEDs and
sensor noise. A camera should not pay for nodes it cannot see, so views/s should be
about the same for both chains.

    python3 benchmarks/bench_render.py [--views N] [--scenario s-curve] [--turbidity 0.3]

``--views N`` renders N evenly spaced cameras of each chain (default: every camera).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from camchain import ChainSpec
from render import ChainScene, WaterModel, make_shape, render_view


def bench(length_m: float, scenario: str, turbidity: float, views: int | None) -> dict[str, float]:
    chain = ChainSpec(length_m=length_m, spacing_m=1.0)
    shape = make_shape(scenario, length_m)
    world_from_node = chain.world_from_base @ shape.node_poses(chain.arc_lengths_m)
    cameras = chain.camera_ids()
    if views is not None and views < len(cameras):
        cameras = [cameras[int(i)] for i in np.linspace(0, len(cameras) - 1, views)]
    water = WaterModel(turbidity)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    with ChainScene(chain, shape, world_from_node) as scene:
        t_build = time.perf_counter() - t0
        render_view(scene, cameras[0], water, rng)  # warm-up: GL context, shader compile
        raster = water_s = 0.0
        visible = []
        t1 = time.perf_counter()
        for k in cameras:
            _, _, times = render_view(scene, k, water, rng)
            raster += times["raster"]
            water_s += times["water"]
            visible.append(scene.last_visible_count)
        total = time.perf_counter() - t1
    return {
        "nodes": chain.node_count,
        "views": len(cameras),
        "build_s": t_build,
        "views_per_s": len(cameras) / total,
        "raster_ms": 1e3 * raster / len(cameras),
        "water_ms": 1e3 * water_s / len(cameras),
        "meshes_in_scene": float(np.mean(visible)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--views", type=int, default=None, help="cameras per chain (default: all)")
    parser.add_argument("--scenario", default="s-curve")
    parser.add_argument("--turbidity", type=float, default=0.3)
    args = parser.parse_args()
    print(f"scenario {args.scenario}, turbidity {args.turbidity} /m, 640x480, 1 m spacing")
    print(f"{'nodes':>6} {'views':>6} {'build s':>8} {'views/s':>8} {'raster ms':>10} {'water ms':>9} {'meshes':>7}")
    for length in (30.0, 120.0):
        r = bench(length, args.scenario, args.turbidity, args.views)
        print(
            f"{r['nodes']:>6d} {r['views']:>6d} {r['build_s']:>8.2f} {r['views_per_s']:>8.1f} "
            f"{r['raster_ms']:>10.1f} {r['water_ms']:>9.1f} {r['meshes_in_scene']:>7.1f}"
        )
    print("raster = GL render + distortion warp; water = water model + LEDs + sensor noise;")
    print("meshes = node bodies + tether segments in the scene per view (after culling).")


if __name__ == "__main__":
    main()
