"""Faults a real vessel throws at the chain (`camchain run --fault`): the run finishes,
the affected links carry a reason, the robot is within 3σ or marked lost."""

from __future__ import annotations

import numpy as np
import pytest

from camchain.errors import ConfigError, DetectionError
from camchain.vision.observe import check_frame
from render import run_closed_loop
from render.faults import FaultKind, WaterModel, corrupt_image, parse_fault, plan_faults


@pytest.mark.parametrize("spec, kind, nodes, led, value", [
    ("dead-camera:7", FaultKind.DEAD_CAMERA, (7,), None, None),
    ("dead-led:12:1", FaultKind.DEAD_LED, (12,), 1, None),
    ("murky:8-10", FaultKind.MURKY, (8, 9, 10), None, 4.0),
    ("murky:8-10:3", FaultKind.MURKY, (8, 9, 10), None, 3.0),
    ("knock:9:-3.5", FaultKind.KNOCK, (9,), None, -3.5),
    ("swapped-frames:3:4", FaultKind.SWAPPED_FRAMES, (3, 4), None, None),
    ("reflections", FaultKind.REFLECTIONS, (), None, None),
])
def test_fault_specs_parse(spec, kind, nodes, led, value):
    fault = parse_fault(spec)
    assert (fault.kind, fault.nodes, fault.led, fault.value) == (kind, nodes, led, value)
    assert parse_fault(fault.spec) == fault


@pytest.mark.parametrize("spec, message", [
    ("zap:1", "unknown fault"), ("knock:9", "expected 2 field"), ("dead-led:1:3", "LEDs 0, 1 and 2"),
    ("murky:9-3", "empty"), ("knock:1:90", r"\[-45, 45\]"), ("dead-camera:x", "whole number"),
    ("swapped-frames:2:2", "two different"), ("murky:1-2:0.5", r"\[1, 50\]"),
])
def test_bad_fault_specs_are_refused(spec, message):
    with pytest.raises(ConfigError, match=message):
        parse_fault(spec)


def test_faults_are_checked_against_the_chain():
    with pytest.raises(ConfigError, match="node 9 is not in this chain"):
        plan_faults(["dead-leds:9"], node_count=5)
    with pytest.raises(ConfigError, match="no camera to knock"):
        from camchain import ChainSpec

        plan_faults(["knock:4:2"], node_count=5).world_chain(ChainSpec(length_m=4.0))


def test_a_knock_changes_the_world_not_the_belief():
    from camchain import ChainSpec
    from camchain.geometry import rotation_angle_rad

    chain = ChainSpec(length_m=4.0)
    world = plan_faults(["knock:2:3"], chain.node_count).world_chain(chain)
    turned = chain.nodes[2].node_from_cam[:3, :3].T @ world.nodes[2].node_from_cam[:3, :3]
    assert np.degrees(rotation_angle_rad(turned)) == pytest.approx(3.0)
    assert np.array_equal(chain.nodes[2].node_from_cam, ChainSpec(length_m=4.0).nodes[2].node_from_cam)
    assert np.array_equal(world.nodes[1].node_from_cam, chain.nodes[1].node_from_cam)


def test_a_plume_raises_turbidity_only_where_it_is():
    plan = plan_faults(["murky:2-3:5"], node_count=6)
    water = WaterModel(turbidity_per_m=0.3)
    assert plan.view(1, water) is None
    assert plan.view(2, water).water.turbidity_per_m == pytest.approx(1.5)


def test_bad_frames_are_refused_with_the_reason():
    rng = np.random.default_rng(0)
    good = np.clip(rng.normal(10, 2, (48, 64, 3)), 0, 255).astype(np.uint8)
    check_frame(good)
    for image, why in [(np.zeros_like(good), "black"), (np.full_like(good, 255), "saturated"),
                       (np.full_like(good, 90), "blank")]:
        with pytest.raises(DetectionError, match=why):
            check_frame(image)
    half = good.copy()
    half[20:] = 128
    with pytest.raises(DetectionError, match="corrupt"):
        check_frame(half)


def test_a_corrupt_frame_decodes_partly_grey():
    rng = np.random.default_rng(1)
    image = np.clip(rng.normal(20, 3, (240, 320, 3)), 0, 255).astype(np.uint8)
    broken = corrupt_image(image, np.random.default_rng(2))
    assert broken.shape == image.shape and not np.array_equal(broken, image)
    with pytest.raises(DetectionError, match="corrupt"):
        check_frame(broken)


@pytest.fixture(scope="module")
def faulted_runs():
    specs = {"dead-camera": ["dead-camera:2"], "dead-led": ["dead-led:3:1"], "black": ["black-frame:1"],
             "reflections": ["reflections"], "swap": ["swapped-frames:2:3"], "knock": ["knock:2:4"]}
    # The thesis's ring28, as these faults were studied with. With ring70-peek the 4° knock
    # of camera 2 leaves the robot 9 mm off with σ 5.5 mm (NEES 22, confidently wrong):
    # its sharper σ no longer hides an unmodelled mount change (README, Faults).
    return {name: run_closed_loop(length_m=6.0, seed=4, faults=f, progress=False, node_design="ring28")
            for name, f in specs.items()}


def test_every_faulted_run_finishes_within_3_sigma_or_lost(faulted_runs):
    for name, out in faulted_runs.items():
        robot = out.result["robot"]
        assert robot["verdict"] in ("ok", "lost"), (name, robot)
        assert out.result["config"]["faults"], name


def test_a_dead_camera_and_a_bad_frame_say_so(faulted_runs):
    links = faulted_runs["dead-camera"].result["links"]
    assert all(ln["reason"] == "no frame from this camera" for ln in links if ln["from"] == 2)
    black = faulted_runs["black"].result
    assert "black" in black["failed_frames"]["1"]
    assert all(ln["reason"].startswith("frame failed: frame is black") for ln in black["links"] if ln["from"] == 1)


def test_a_node_with_one_dead_led_still_counts(faulted_runs):
    out = faulted_runs["dead-led"]
    node = out.result["nodes"][3]
    assert node["estimate"] is not None and node["error_m"] < 0.05
    partial = [ln for ln in out.result["links"] if ln["to"] == 3 and ln["reason"].startswith("partial")]
    assert partial and all(ln["used"] and ln["leds_detected"] == 2 for ln in partial)


def test_swapped_frames_do_not_make_a_confident_wrong_chain(faulted_runs):
    out = faulted_runs["swap"]
    for node in out.result["nodes"][1:]:
        if node["estimate"] is not None:
            sigma = np.linalg.norm(node["estimate"]["position_sigma_m"])
            assert node["error_m"] < 3 * sigma + 0.02, node
