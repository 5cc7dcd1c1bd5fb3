"""Named node designs (issue 10, item 8): the registry, the 70 mm rule, ring28 kept
exactly, and the geometry the localiser derives from each layout."""

import numpy as np
import pytest

from camchain import NODE_DESIGNS, ChainSpec, ConfigError, NodeDesign, NodeSpec, default_node_spec, node_design
from camchain.camera import rpi_v2_camera
from camchain.geometry import make_pose, rotation_from_rotvec, transform_points
from camchain.spec import LEGACY_DESIGN, code_for_node, default_led_positions, default_node_from_cam, led_axis_distance_m
from camchain.vision.pnp import hidden_by_own_body, near_double_roots, p3p_solutions, solve_triplet
from camchain.vision.triplets import image_order_signs

CAM = rpi_v2_camera()


def test_the_designs_the_issue_asks_for():
    assert {"ring28", "ring70", "axial", "ring70-axial"} <= set(NODE_DESIGNS)
    for design in NODE_DESIGNS.values():
        assert design.description
        assert np.all(led_axis_distance_m(design.led_positions_in_node) <= 0.070 + 1e-9)


def test_ring28_is_the_thesis_node_exactly_and_the_legacy_design():
    assert np.array_equal(node_design("ring28").led_positions_in_node, default_led_positions())
    assert LEGACY_DESIGN == "ring28"
    # The default is ring70-up30 (README, "Node designs": the evaluation that chose it).
    assert ChainSpec(length_m=5.0).design == "ring70-up30"
    chain = ChainSpec(length_m=5.0, design="ring28")
    for k, node in enumerate(chain.nodes):
        assert np.array_equal(node.led_positions_in_node, default_led_positions())
        assert node.led_colours == code_for_node(k)


def test_a_chain_is_built_to_its_design():
    chain = ChainSpec(length_m=5.0, design="axial")
    leds = node_design("axial").led_positions_in_node
    assert all(np.array_equal(node.led_positions_in_node, leds) for node in chain.nodes)
    assert not chain.nodes[-1].has_camera and chain.nodes[0].has_camera
    # The middle LED is ~10 cm forward of the others, on top, ~45 mm off the axis.
    assert leds[1, 0] - leds[0, 0] == pytest.approx(0.10)
    assert led_axis_distance_m(leds)[1] == pytest.approx(0.045)
    assert np.array_equal(default_node_spec(3, design="axial").led_positions_in_node, leds)


def test_the_70_mm_rule_is_a_clear_error():
    leds = default_led_positions(0.072)
    with pytest.raises(ConfigError, match=r"72\.0 mm from the tether axis.*within 70 mm.*150 mm port"):
        NodeDesign("too-wide", leds)
    NodeDesign("just-fits", default_led_positions(0.070))
    # A node as built may stray off its design by millimetres, but must fit the port.
    NodeSpec(leds, code_for_node(0))
    with pytest.raises(ConfigError, match="150 mm port"):
        NodeSpec(default_led_positions(0.080), code_for_node(0))


def test_unknown_design_names_the_choices():
    with pytest.raises(ConfigError, match="ring28, ring70"):
        node_design("ring99")
    with pytest.raises(ConfigError, match="unknown node design"):
        ChainSpec(length_m=3.0, design="ring99")


def test_image_order_is_fixed_only_for_a_face_on_triangle():
    for name in NODE_DESIGNS:
        chain = ChainSpec(length_m=3.0, design=name)
        leds = chain.nodes[1].led_positions_in_node
        face_on = np.ptp(leds[:, 0]) < 1e-9
        assert len(image_order_signs(chain, 1)) == (1 if face_on else 2), name


def _cam_from_node(position_in_node):
    """A camera at ``position_in_node`` looking along the node's +x (optical z)."""
    node_from_cam = default_node_from_cam()
    node_from_cam[:3, 3] = position_in_node
    return np.linalg.inv(node_from_cam)


def test_own_body_hides_a_forward_led_from_below_only():
    leds = node_design("axial").led_positions_in_node
    assert not hidden_by_own_body(_cam_from_node([-1.0, 0.0, 0.02]), leds, 0.03, 0.12)
    assert not hidden_by_own_body(_cam_from_node([-1.0, 0.0, 0.30]), leds, 0.03, 0.12)
    # From 0.3 m below the axis the top LED, 10 cm forward, is behind the body.
    assert hidden_by_own_body(_cam_from_node([-1.0, 0.0, -0.30]), leds, 0.03, 0.12)
    # A face-on ring on the back face is never behind its own body from behind.
    ring = default_led_positions()
    assert not hidden_by_own_body(_cam_from_node([-1.0, 0.4, -0.4]), ring, 0.03, 0.12)


def test_a_noisy_face_on_view_keeps_its_true_pose():
    """Near a double root 0.1 px of noise can make P3P drop the true pose (measured on
    a rendered ring70 view); the recovered roots bring it back."""
    leds = node_design("ring70").led_positions_in_node
    node_from_cam = default_node_from_cam()
    truth = np.linalg.inv(node_from_cam) @ make_pose(rotation_from_rotvec([0.0, 0.0, 0.07]), [1.0, 0.04, 0.0])
    clean = CAM.project(transform_points(truth, leds))
    sigma = np.full(3, 0.2)
    rng = np.random.default_rng(3)
    def best_deg(poses):
        return min(np.degrees(np.arccos(np.clip(p[:3, 0] @ truth[:3, 0], -1, 1))) for p in poses)

    lost = 0
    for _ in range(20):
        pixels = clean + rng.normal(0.0, 0.1, clean.shape)
        found = p3p_solutions(leds, pixels, CAM)
        lost += best_deg(found) > 6.0
        # Within the view's tilt σ (a few degrees): measured 0.6–5° over these draws.
        assert best_deg(found + near_double_roots(leds, pixels, CAM, sigma, found)) < 6.0
        sol, why = solve_triplet(leds, pixels, sigma, CAM, node_from_cam, 1.3, 0.5, body_m=(0.03, 0.12))
        assert sol is not None, why
    assert lost >= 5  # the defect is real: P3P alone misses the true pose by 7–10° here


def test_a_dataset_keeps_its_design(tmp_path):
    import json

    from camchain.io.camera_yaml import save_camera_model
    from camchain.io.dataset import dataset_record, load_dataset

    chain = ChainSpec(length_m=3.0, design="ring70-axial")
    save_camera_model(chain.camera, tmp_path / "camera.yaml", fmt="ros")
    (tmp_path / "images").mkdir()
    import cv2

    cv2.imwrite(str(tmp_path / "images" / "node_000.png"), np.zeros((chain.camera.height, chain.camera.width, 3), np.uint8))
    (tmp_path / "dataset.json").write_text(json.dumps(dataset_record(chain)))
    loaded = load_dataset(tmp_path).chain
    assert loaded.design == "ring70-axial"
    assert all(np.array_equal(a.led_positions_in_node, b.led_positions_in_node)
               for a, b in zip(loaded.nodes, chain.nodes))
    (tmp_path / "dataset.json").write_text(json.dumps({**dataset_record(chain), "node_design": "ring99"}))
    with pytest.raises(ConfigError, match="unknown node design"):
        load_dataset(tmp_path)
