"""In-water simulation end to end, the node bench procedure, and the node-spec file."""

from __future__ import annotations

import io

import numpy as np
import pytest

from calib.node import compare_with_truth, identify_leds, node_frame_from_leds, triangulate_rays
from calib.simulate import TOLERANCE_FX_REL, TOLERANCE_PROJECTION_PX, simulate_calibration
from camchain.camera import rpi_v2_camera
from camchain.errors import CalibrationError, ConfigError
from camchain.geometry import make_pose, rotation_from_rotvec, transform_points
from camchain.io.node_yaml import load_node_spec, parse_node_spec, roundtrip, save_node_spec
from camchain.spec import B, G, default_node_spec


def test_simulate_recovers_flat_port_intrinsics_and_degrades_with_turbidity():
    # 10 views only (speed): estimate the flat port's radial k1, k2 alone, as its physics has
    truth = rpi_v2_camera()
    result = simulate_calibration([0.0, 3.5], truth=truth, views=10, supersample=2, seed=2, dist_model="k1k2")
    clear, murky = result.rows
    assert clear.views_used >= 9 and clear.camera is not None  # one steep view may be missed
    assert abs(clear.fx_error_rel) < TOLERANCE_FX_REL and abs(clear.fy_error_rel) < TOLERANCE_FX_REL
    assert abs(clear.cx_error_px) < 1.0 and abs(clear.cy_error_px) < 1.0
    assert clear.projection_mean_px < TOLERANCE_PROJECTION_PX
    assert abs(clear.k1_error) < 0.05  # pincushion recovered (truth k1 ≈ +0.376)
    assert murky.views_used < clear.views_used or murky.projection_mean_px > clear.projection_mean_px
    assert murky.board_contrast_dn < 0.2 * clear.board_contrast_dn
    assert "| 0 |" in result.table()


def test_triangulate_and_identify():
    point = np.array([0.1, -0.2, 0.5])
    origins = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]])
    assert np.allclose(triangulate_rays(origins, point - origins), point)
    uv = np.array([[10.0, 0.0], [-5.0, 8.0], [-5.0, -8.0]])  # angles 0, +122°, -122°
    ordered = identify_leds(uv, [G, B, G], (G, G, B))  # image order: [2] G, [0] G, [1] B
    assert np.allclose(ordered, uv[[2, 0, 1]])
    assert identify_leds(uv, [B, B, G], (G, G, B)) is None
    assert identify_leds(uv[:2], [G, B], (G, G, B)) is None


def test_node_frame_fit_recovers_a_rigid_motion():
    nominal = default_node_spec(0)
    cam_from_node = make_pose(rotation_from_rotvec([0.3, -0.2, 1.0]), [0.01, 0.02, -0.1])
    leds_in_cam = transform_points(cam_from_node, nominal.led_positions_in_node)
    node_from_cam = node_frame_from_leds(leds_in_cam, nominal.led_positions_in_node)
    assert np.allclose(node_from_cam @ cam_from_node, np.eye(4), atol=1e-9)


@pytest.fixture(scope="module")
def bench_result():
    from calib.node import calibrate_node
    from calib.node_bench import synthesise_bench

    bench = synthesise_bench(5, seed=3)
    result = calibrate_node(
        bench.shots, node_camera=bench.node_camera, reference_camera=bench.reference_camera,
        board=bench.board, nominal=default_node_spec(0),
    )
    return bench, result


def test_node_bench_recovers_leds_within_half_a_millimetre(bench_result):
    bench, result = bench_result
    errors = compare_with_truth(result, bench.truth, default_node_spec(0))
    assert errors["leds_in_cam_mm_max"] < 0.5
    assert errors["leds_in_node_mm_max"] < 0.5
    assert errors["camera_position_mm"] < 1.0 and errors["camera_rotation_deg"] < 0.3
    # the truth really differs from the design by more than the tolerance
    nominal_in_cam = np.linalg.inv(default_node_spec(0).node_from_cam)
    design = transform_points(nominal_in_cam, default_node_spec(0).led_positions_in_node)
    assert np.abs(design - result.leds_in_cam_m).max() > 1e-3
    assert result.leds_in_cam_sigma_m.max() < 1e-3 and result.rms_px["leds"] < 0.3


def test_node_calibration_needs_usable_shots(bench_result):
    from calib.boards import BoardSpec
    from calib.node import BenchShot, calibrate_node

    bench, _ = bench_result
    dark = [BenchShot(f"dark{k}", np.zeros_like(s.node_image), s.reference_image) for k, s in enumerate(bench.shots)]
    with pytest.raises(CalibrationError, match="dark0.*not found in the node image"):
        calibrate_node(dark, node_camera=bench.node_camera, reference_camera=bench.reference_camera,
                       board=BoardSpec.parse("chessboard:9x6:0.04"), nominal=default_node_spec(0))


def test_node_spec_round_trip_yaml_json(tmp_path, bench_result):
    _, result = bench_result
    spec = result.spec
    for fmt in ("yaml", "json"):
        back = roundtrip(spec, fmt)
        assert np.array_equal(back.led_positions_in_node, spec.led_positions_in_node)
        assert np.array_equal(back.node_from_cam, spec.node_from_cam)
        assert back.led_colours == spec.led_colours and back.led_intensity == spec.led_intensity
    path = tmp_path / "node.yaml"
    save_node_spec(spec, path, calibration={"shots": 5})
    assert np.array_equal(load_node_spec(path).node_from_cam, spec.node_from_cam)
    robot = default_node_spec(3, is_robot=True)
    assert roundtrip(robot, "json").node_from_cam is None


def test_node_spec_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="missing.yaml"):
        load_node_spec(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.json"
    bad.write_text('{"led_positions_in_node_m": [[0, 0, 0]], "led_colours": ["GREEN", "GREEN", "BLUE"]}')
    with pytest.raises(ConfigError, match="bad.json.*3, 3"):
        load_node_spec(bad)
    with pytest.raises(ConfigError, match="PURPLE"):
        parse_node_spec('{"led_positions_in_node_m": [[0,0,0],[0,1,0],[0,0,1]], "led_colours": ["PURPLE","G","B"]}')
    text = io.StringIO()
    save_node_spec(default_node_spec(0), text)
    skewed = text.getvalue().replace("node_from_cam:\n- [0.0", "node_from_cam:\n- [2.0", 1)
    with pytest.raises(ConfigError, match="rotation"):
        parse_node_spec(skewed)


def test_cli_node_on_rendered_bench_images(tmp_path, capsys, bench_result):
    """Real-mode CLI (image files + camera files) on the synthetic bench's shots."""
    import cv2

    from camchain.io.camera_yaml import save_camera_model
    from camchain.cli.main import main
    from camchain.io.node_yaml import load_node_spec

    bench, _ = bench_result
    save_camera_model(bench.node_camera, tmp_path / "node_cam.yaml")
    save_camera_model(bench.reference_camera, tmp_path / "ref_camera_info.yaml")
    node_images, ref_images = [], []
    for shot in bench.shots:
        node_images.append(str(tmp_path / f"{shot.name}_node.png"))
        ref_images.append(str(tmp_path / f"{shot.name}_ref.png"))
        cv2.imwrite(node_images[-1], shot.node_image[..., ::-1])
        cv2.imwrite(ref_images[-1], shot.reference_image[..., ::-1])
    out = tmp_path / "node0.yaml"
    code = main(["-q", "calib", "node", "--node-camera", str(tmp_path / "node_cam.yaml"),
                 "--reference-camera", str(tmp_path / "ref_camera_info.yaml"),
                 "--node-images", *node_images, "--reference-images", *ref_images, "--out", str(out)])
    assert code == 0
    assert "camera in node frame" in capsys.readouterr().out
    spec = load_node_spec(out)
    truth_cam = np.linalg.inv(bench.truth.node_from_cam)
    truth_leds = bench.truth.led_positions_in_node @ truth_cam[:3, :3].T + truth_cam[:3, 3]
    measured_cam = np.linalg.inv(spec.node_from_cam)
    measured = spec.led_positions_in_node @ measured_cam[:3, :3].T + measured_cam[:3, 3]
    assert np.abs(measured - truth_leds).max() < 0.5e-3
