"""Mirror roots in the joint refinement (camchain.graph.mirror): a face-on LED triangle
seen obliquely has a second P3P root, a mirror image in tilt, that fits its pixels
alike, and the refinement stays in the valley it starts in. Where the data tell the two
apart, the chain follows the right one; where they cannot, the stated σ covers both."""

import dataclasses

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from camchain.evaluate import CHI2_3DOF_3SIGMA, position_nees
from camchain.graph.bundle import refine_with_leds
from camchain.graph.mirror import MirrorRoot, resolve_mirrors, sole_links
from camchain.graph.solve import ChainEstimate
from camchain.graph.tether_prior import bend_sigma_for_span
from camchain.spec import ChainSpec
from camchain.vision.pnp import physical_roots
from helpers import true_pixels
from render.shapes import make_shape

CAM, NODE, ROBOT = 0, 3, 4  # the oblique link: node 3 seen three spans ahead, round a corner


def _angle_deg(a, b):  # type: ignore[no-untyped-def]
    return float(np.degrees(np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1))))


def _scene():  # type: ignore[no-untyped-def]
    """A 6 m corner (the default face-on nodes, exact mounts), seen only through the
    links 0→3 and 3→4, and the refinement started with node 3 (and 4 with it) on the
    link 0→3's mirror root, 146° off the true one."""
    chain = ChainSpec(length_m=6.0)
    chain = dataclasses.replace(chain, nodes=tuple(dataclasses.replace(n, mount_sigma_rad=0.0, mount_sigma_m=0.0)
                                                   for n in chain.nodes))
    poses = make_shape("corner", chain.length_m).node_poses(chain.arc_lengths_m)
    obs = [o for o in true_pixels(chain, poses) if (o.cam_id, o.node_id) in {(CAM, NODE), (NODE, ROBOT)}]
    uv = np.array([o.uv_px for o in obs if (o.cam_id, o.node_id) == (CAM, NODE)])
    roots = physical_roots(chain.nodes[NODE].led_positions_in_node, uv, chain.camera, chain.nodes[CAM].node_from_cam,
                           (0.0, 5.0))
    true_rel = np.linalg.inv(poses[CAM]) @ poses[NODE]
    roots.sort(key=lambda r: _angle_deg(r, true_rel))
    assert len(roots) == 2 and _angle_deg(roots[0], true_rel) < 0.5 and _angle_deg(roots[1], true_rel) > 90.0
    move = poses[CAM] @ roots[1] @ np.linalg.inv(poses[NODE])
    nodes = (CAM, NODE, ROBOT)
    start = ChainEstimate(world_from_node={n: (move @ poses[n] if n >= NODE else poses[n]) for n in nodes},
                          status={n: "localised" for n in nodes})
    return chain, poses, obs, roots[0], start


def _refined(chain, start, obs, extra=None):  # type: ignore[no-untyped-def]
    refined, rejected = refine_with_leds(chain, start, obs, chain.camera, robust=True,
                                         bend_sigma_rad=bend_sigma_for_span(chain.spacing_m), extra_factors=extra)
    assert not rejected
    return refined


def test_the_data_move_a_chain_stuck_in_the_mirror_root_to_the_true_one():
    chain, poses, obs, true_root, start = _scene()

    def depth_like(nodes):  # type: ignore[no-untyped-def]
        """A loose fix of the robot's position (σ 0.5 m), beyond the oblique link."""
        return [gtsam.PoseTranslationPrior3D(X(ROBOT), gtsam.Pose3(poses[ROBOT]), gtsam.noiseModel.Isotropic.Sigma(3, 0.5))]

    refined = _refined(chain, start, obs, depth_like)
    assert np.linalg.norm(refined.world_from_node[ROBOT][:3, 3] - poses[ROBOT][:3, 3]) > 1.0  # stuck in the mirror
    out, verdicts = resolve_mirrors(chain, refined, obs, chain.camera, [MirrorRoot(CAM, NODE, true_root)],
                                    bend_sigma_rad=bend_sigma_for_span(chain.spacing_m), extra_factors=depth_like)
    assert [v.outcome for v in verdicts] == ["switched"], verdicts
    assert verdicts[0].chi2_difference < -9.0
    assert np.linalg.norm(out.world_from_node[ROBOT][:3, 3] - poses[ROBOT][:3, 3]) < 0.05


def test_where_nothing_tells_the_roots_apart_the_sigma_covers_both():
    chain, poses, obs, true_root, start = _scene()
    refined = _refined(chain, start, obs)  # both roots fit every pixel: only the bend prior differs
    stuck = refined.world_from_node[ROBOT][:3, 3]
    assert np.linalg.norm(stuck - poses[ROBOT][:3, 3]) > 1.0
    assert position_nees(poses[ROBOT][:3, 3] - stuck, refined.position_cov_world[ROBOT]) > CHI2_3DOF_3SIGMA
    out, verdicts = resolve_mirrors(chain, refined, obs, chain.camera, [MirrorRoot(CAM, NODE, true_root)],
                                    bend_sigma_rad=bend_sigma_for_span(chain.spacing_m))
    assert [v.outcome for v in verdicts] == ["mixed"], verdicts
    assert abs(verdicts[0].chi2_difference) < 9.0
    here = out.world_from_node[ROBOT][:3, 3]
    assert np.allclose(here, stuck)  # the choice stands; only its σ widens
    for truth in (poses[ROBOT][:3, 3], stuck):  # either root may be the truth: the σ covers both
        assert position_nees(truth - here, out.position_cov_world[ROBOT]) < CHI2_3DOF_3SIGMA


def test_only_a_link_that_alone_crosses_its_cut_is_tested():
    roots = [MirrorRoot(0, 3, np.eye(4)), MirrorRoot(1, 3, np.eye(4)), MirrorRoot(3, 4, np.eye(4))]
    links = {(0, 3), (1, 3), (3, 4), (0, 1)}
    assert [(r.cam_id, r.node_id) for r in sole_links(roots, links)] == [(3, 4)]
    assert [(r.cam_id, r.node_id) for r in sole_links(roots, links - {(1, 3)})] == [(0, 3), (3, 4)]
