"""render.scene: the process's one renderer serves one thread at a time, so two threads
rendering at once (a Dask worker with two threads runs two trials) get the frames one
thread gets, where its GL context used to fail with EGL_BAD_ACCESS."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from camchain.camera import rpi_v2_camera
from camchain.spec import ChainSpec
from render.shapes import make_shape
from render.simulate import simulate_chain
from render.water import WaterModel


def test_two_threads_render_what_one_does():
    chain = ChainSpec(length_m=3.0, camera=rpi_v2_camera((160, 120)))
    shape = make_shape("s-curve", chain.length_m)

    def frames(seed):  # type: ignore[no-untyped-def]
        sim = simulate_chain(chain, shape, WaterModel(0.3), np.random.default_rng(seed), progress=False)
        return [f.image_rgb for f in sim.frames]

    alone = [frames(seed) for seed in (1, 2)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        together = [f.result(timeout=300) for f in [pool.submit(frames, seed) for seed in (1, 2)]]
    for one, other in zip(alone, together):
        assert len(one) == len(other) == len(chain.camera_ids())
        for a, b in zip(one, other):
            np.testing.assert_array_equal(a, b)
