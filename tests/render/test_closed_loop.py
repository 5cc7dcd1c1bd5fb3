"""Closed loop on rendered pixels: render (pyrender, EGL) → detect → PnP → gtsam."""

import numpy as np
import pytest

from camchain.evaluate import score_nodes
from camchain.pipeline import localise
from camchain.spec import ChainSpec
from render.shapes import make_shape
from render.simulate import simulate_chain
from render.water import WaterModel


@pytest.fixture(scope="module")
def short_chain():
    chain = ChainSpec(length_m=6.0)
    sim = simulate_chain(chain, make_shape("s-curve", 6.0), WaterModel(turbidity_per_m=0.3),
                         np.random.default_rng(1), progress=False)
    return chain, sim


def test_short_rendered_chain_is_localised_within_5_cm(short_chain):
    chain, sim = short_chain
    loc = localise(sim.frames, chain)
    scores = score_nodes(loc, sim.truth)
    assert all(s.position_error_m is not None for s in scores)
    # Stated tolerance: 5 cm for every node of a 6 m chain in c = 0.3 /m water.
    assert max(s.position_error_m for s in scores) < 0.05
    # Links the simulator says were visible are mostly used.
    used = {(r.from_id, r.to_id) for r in loc.links if r.used}
    assert len(used) >= chain.node_count
