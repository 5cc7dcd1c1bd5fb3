"""Calibration uncertainty in the factors: a camera mount known only to a stated σ is a
variable of the joint refinement, so the chain's stated σ covers what a real node's
mount error does to it; with the mount taken as exact the same errors are
overconfident."""

import dataclasses

import numpy as np
from gtsam.symbol_shorthand import C

from camchain.evaluate import position_nees
from camchain.geometry import make_pose, rotation_from_rotvec
from camchain.graph.bundle import LedObservation, build_led_graph, refine_with_leds
from camchain.graph.solve import ChainEstimate
from helpers import axial_chain, true_pixels
from render.shapes import make_shape

MOUNT_RAD, MOUNT_M, PIXEL = np.deg2rad(0.2), 5e-4, 0.2


def _with_sigma(chain, rad, m):  # type: ignore[no-untyped-def]
    return dataclasses.replace(chain, nodes=tuple(
        dataclasses.replace(n, mount_sigma_rad=rad, mount_sigma_m=m, led_sigma_m=1e-6) for n in chain.nodes))


def test_a_stated_mount_sigma_makes_the_mount_a_variable():
    chain = axial_chain(3.0)
    poses = make_shape("arc", chain.length_m).node_poses(chain.arc_lengths_m)
    truth = {k: poses[k] for k in range(chain.node_count)}
    obs = true_pixels(chain, poses)
    exact = build_led_graph(chain, truth, obs, chain.camera, robust=False, bend_sigma_rad=None, pose_links=[])
    assert not any(k == C(0) for k in exact.keys)
    stated = build_led_graph(_with_sigma(chain, MOUNT_RAD, MOUNT_M), truth, obs, chain.camera, robust=False,
                             bend_sigma_rad=None, pose_links=[])
    assert C(0) in stated.keys and C(1) in stated.keys


def test_mount_error_is_covered_by_its_stated_sigma():
    nominal = axial_chain(4.0)
    poses = make_shape("arc", nominal.length_m).node_poses(nominal.arc_lengths_m)
    truth = {k: poses[k] for k in range(nominal.node_count)}
    robot = nominal.robot_id
    rng = np.random.default_rng(21)
    nees = {"stated": [], "exact": []}
    for _ in range(60):
        mounts = {c: nominal.nodes[c].node_from_cam @ make_pose(rotation_from_rotvec(rng.normal(0, MOUNT_RAD, 3)),
                                                                 rng.normal(0, MOUNT_M, 3))
                  for c in nominal.camera_ids()}
        seen = true_pixels(nominal, poses, mounts=mounts, sigma_px=PIXEL)
        noisy = [LedObservation(o.cam_id, o.node_id, o.led_index, o.uv_px + rng.normal(0, PIXEL, 2), PIXEL)
                 for o in seen]
        for name, chain in (("stated", _with_sigma(nominal, MOUNT_RAD, MOUNT_M)), ("exact", _with_sigma(nominal, 0, 0))):
            start = ChainEstimate(world_from_node=dict(truth), status={k: "localised" for k in truth})
            est, _ = refine_with_leds(chain, start, noisy, chain.camera, robust=False, max_rounds=1)
            e = est.world_from_node[robot][:3, 3] - poses[robot][:3, 3]
            nees[name].append(position_nees(e, est.position_cov_world[robot]))
    # 60 trials: an honest mean NEES is 3 within about ±0.9 (2σ).
    assert 1.8 < np.mean(nees["stated"]) < 4.2, np.mean(nees["stated"])
    assert np.mean(nees["exact"]) > 3 * np.mean(nees["stated"]), (np.mean(nees["exact"]), np.mean(nees["stated"]))
