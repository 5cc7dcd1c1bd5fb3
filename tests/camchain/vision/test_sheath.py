"""Yellow-sheath fallback: place the next node round a pillar from the tether's shape."""

import numpy as np

from camchain.geometry import invert_pose
from camchain.pipeline import localise
from camchain.vision.sheath import arc_points, fit_sheath, sheath_mask
from camchain.spec import ChainSpec
from render.shapes import make_shape
from render.simulate import simulate_chain
from render.water import WaterModel


def test_arc_points_lie_on_a_circle_of_the_given_curvature():
    pts, tangents = arc_points(2.0, np.pi / 2, np.linspace(0, 1.0, 11))
    centre = np.array([0.0, 0.0, 0.5])  # bending towards +z, radius 1/κ
    np.testing.assert_allclose(np.linalg.norm(pts - centre, axis=1), 0.5, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(tangents, axis=1), 1.0, atol=1e-12)


def test_corner_chain_continues_past_the_pillar():
    # 12 m: straight 4.8 m, then the wrap; camera 5 is on the wrap and sees no LEDs ahead.
    chain = ChainSpec(length_m=12.0)
    shape = make_shape("corner", chain.length_m)
    sim = simulate_chain(chain, shape, WaterModel(0.3), np.random.default_rng(2), progress=False)
    truth = sim.truth.world_from_node
    loc = localise(sim.frames, chain)
    sheath = [r for r in loc.links if r.reason.startswith("sheath")]
    assert sheath, "no camera fell back on the sheath"
    i = sheath[0].from_id
    frame = next(f for f in sim.frames if f.node_id == i)
    assert sheath_mask(frame.image_rgb).sum() > 400
    fit = fit_sheath(frame.image_rgb, frame.camera, chain.nodes[i].node_from_cam, chain.spacing_m)
    true_rel = invert_pose(truth[i]) @ truth[i + 1]
    assert np.linalg.norm(fit.node_i_from_node_j[:3, 3] - true_rel[:3, 3]) < 0.3
    # The chain reaches the robot; its stated σ is large (approximate), and honest.
    est = loc.estimate
    assert est.status[i + 1] == "localised (sheath)"
    robot = chain.robot_id
    err = np.linalg.norm(est.world_from_node[robot][:3, 3] - truth[robot][:3, 3])
    sigma = np.sqrt(np.trace(est.position_cov_world[robot]))
    assert err < 3.0 * sigma
