"""Imperfect hardware reaches the renderer, never the localiser."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from camchain import ChainSpec, default_node_spec
from camchain.errors import ConfigError
from render import WaterModel, make_shape, run_closed_loop, simulate_chain
from render.hardware import HardwareError, built_chain, clamp_errors


def test_built_nodes_differ_from_their_spec_by_about_the_stated_sigma():
    chain = ChainSpec(length_m=30.0)
    built = built_chain(chain, HardwareError(0.5, 0.2, 0.5), np.random.default_rng(0))
    led_dev = np.array([b.led_positions_in_node - n.led_positions_in_node for b, n in zip(built.nodes, chain.nodes)])
    assert np.std(led_dev) == pytest.approx(0.5e-3, rel=0.25)
    mount_dev = np.array([b.node_from_cam[:3, 3] - n.node_from_cam[:3, 3]
                          for b, n in zip(built.nodes, chain.nodes) if n.has_camera])
    assert np.std(mount_dev) == pytest.approx(0.5e-3, rel=0.25)
    assert built_chain(chain, HardwareError(0, 0, 0), np.random.default_rng(0)) is chain
    again = built_chain(chain, HardwareError(), np.random.default_rng(0))
    assert np.array_equal(again.nodes[5].led_positions_in_node, built.nodes[5].led_positions_in_node)


def test_the_renderer_sees_the_built_nodes_and_the_localiser_the_spec():
    chain = ChainSpec(length_m=3.0)
    shape = make_shape("s-curve", 3.0)
    built = built_chain(chain, HardwareError(2.0, 0.0, 0.0), np.random.default_rng(1))
    water = WaterModel(turbidity_per_m=0.0)
    nominal = simulate_chain(chain, shape, water, np.random.default_rng(2), progress=False).led_truth[0]
    real = simulate_chain(built, shape, water, np.random.default_rng(2), progress=False).led_truth[0]
    moved = np.linalg.norm(real.pixels_uv - nominal.pixels_uv, axis=1)
    assert moved.max() > 0.3  # 2 mm LEDs at 1-3 m move by a pixel or so
    out = run_closed_loop(length_m=3.0, hardware_error="2,0.5,1", progress=False)
    for k, spec in enumerate(out.chain.nodes):  # what the localiser was given
        assert np.array_equal(spec.led_positions_in_node,
                              default_node_spec(k, is_robot=(k == out.chain.node_count - 1)).led_positions_in_node)
    assert out.result["config"]["hardware_error"] == {"led_mm": 2.0, "mount_deg": 0.5, "mount_mm": 1.0,
                                                      "clamp_mm": 0.0, "roll_deg": 0.0, "focal_pct": 0.0,
                                                      "principal_px": 0.0}


@pytest.mark.parametrize("text, message", [("1,2", "LED_MM,MOUNT_DEG,MOUNT_MM"), ("a,b,c", "not numbers"),
                                           ("-1,0,0", r"\[0, 20\]"), ("0,45,0", r"\[0, 10\]"),
                                           ("0,0,0,0,0,9,0", r"focal length σ must be in \[0, 5\]"),
                                           ("0,0,0,0,0,0.3", "PRINCIPAL_PX")])
def test_bad_hardware_error_is_refused(text, message):
    with pytest.raises(ConfigError, match=message):
        HardwareError.parse(text)


def test_clamp_errors_move_and_roll_the_true_nodes_but_not_the_base():
    from camchain.geometry import rotation_angle_rad

    chain = ChainSpec(length_m=6.0)
    shape = make_shape("arc", 6.0)
    offsets, roll = clamp_errors(chain.node_count, HardwareError(0, 0, 0, 5.0, 1.0), np.random.default_rng(3))
    assert offsets[0] == 0 and roll[0] == 0 and np.any(offsets != 0) and np.any(roll != 0)
    water = WaterModel(turbidity_per_m=0.0)
    nominal = simulate_chain(chain, shape, water, np.random.default_rng(2), progress=False, camera_ids=[0]).truth
    real = simulate_chain(chain, shape, water, np.random.default_rng(2), progress=False, camera_ids=[0],
                          clamp_errors=(offsets, roll)).truth
    np.testing.assert_allclose(real.world_from_node[0], nominal.world_from_node[0])
    for k in range(1, chain.node_count):
        moved = np.linalg.norm(real.world_from_node[k][:3, 3] - nominal.world_from_node[k][:3, 3])
        assert moved == pytest.approx(abs(offsets[k]), rel=0.05, abs=1e-5)  # along the tether
        turned = nominal.world_from_node[k][:3, :3].T @ real.world_from_node[k][:3, :3]
        assert np.degrees(rotation_angle_rad(turned)) == pytest.approx(np.degrees(abs(roll[k])), abs=0.05)


def test_each_camera_is_built_off_its_calibration_and_rendered_through_its_own():
    from render.hardware import built_cameras

    chain = ChainSpec(length_m=30.0)
    cameras = built_cameras(chain, HardwareError(), np.random.default_rng(0))
    assert sorted(cameras) == chain.camera_ids()
    scale = np.array([c.fx / chain.camera.fx - 1.0 for c in cameras.values()])
    shift = np.array([[c.cx - chain.camera.cx, c.cy - chain.camera.cy] for c in cameras.values()])
    assert np.std(scale) == pytest.approx(0.003, rel=0.35) and np.std(shift) == pytest.approx(1.0, rel=0.3)
    assert all(c.fx / c.fy == pytest.approx(chain.camera.fx / chain.camera.fy) for c in cameras.values())
    assert built_cameras(chain, HardwareError(0.5, 0.2, 0.5, 5, 1, 0, 0), np.random.default_rng(0)) == {}
    # Node 0's camera 3 px right and 2 px down of its calibration: its LEDs and its image move so.
    short = ChainSpec(length_m=3.0)
    shape = make_shape("s-curve", 3.0)
    water = WaterModel(turbidity_per_m=0.0)
    moved_camera = dataclasses.replace(short.camera, cx=short.camera.cx + 3.0, cy=short.camera.cy + 2.0)
    nominal = simulate_chain(short, shape, water, np.random.default_rng(2), progress=False, camera_ids=[0])
    built = simulate_chain(short, shape, water, np.random.default_rng(2), progress=False, camera_ids=[0],
                           node_cameras={0: moved_camera})
    seen = nominal.led_truth[0].visible & built.led_truth[0].visible
    np.testing.assert_allclose(built.led_truth[0].pixels_uv[seen] - nominal.led_truth[0].pixels_uv[seen], [[3.0, 2.0]] * int(seen.sum()), atol=1e-6)
    assert built.frames[0].camera == short.camera  # the frame claims the calibration
    from render.scene import ChainScene

    poses = short.world_from_base @ shape.node_poses(short.arc_lengths_m)
    with ChainScene(short, shape, poses, cameras={0: moved_camera}) as scene:
        b = scene.render(0)[0].sum(axis=2)
    with ChainScene(short, shape, poses) as scene:
        a = scene.render(0)[0].sum(axis=2)
    # Noise-free renders: the built camera's image is the calibrated one moved by (3, 2) px.
    assert np.abs(b[2:-10, 3:-10] - a[:-12, :-13]).mean() < 0.05 * np.abs(b - a).mean()
