"""Intrinsic calibration on the real chessboard photographs, and bad input."""

from __future__ import annotations

import glob
from pathlib import Path

import cv2
import numpy as np
import pytest

from calib.boards import BoardSpec, detect_board
from calib.crossval import cross_validate, model_disagreement
from calib.intrinsics import calibrate_intrinsics, detect_views
from camchain.camera import CameraModel
from camchain.cli.main import main
from camchain.errors import CalibrationError, ConfigError

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "chessboard-9x6"
if not DATA.exists():  # the checkout may live elsewhere: fall back to the shared copy
    DATA = Path("/work/shared/data/chessboard-9x6")
IMAGES = sorted(glob.glob(str(DATA / "left*.jpg")))
needs_data = pytest.mark.skipif(len(IMAGES) < 25, reason="real chessboard images not present")
BOARD = BoardSpec.parse("chessboard:9x6")


@pytest.fixture(scope="module")
def real_result():
    return calibrate_intrinsics(IMAGES[:12], BOARD)


@needs_data
def test_agrees_with_direct_cv2_calibrate_camera(real_result):
    """Same corners into a plain cv2.calibrateCamera -> the same model."""
    obj = [v.detection.points_in_board.astype(np.float32) for v in real_result.views]
    img = [v.detection.pixels_uv.astype(np.float32) for v in real_result.views]
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, real_result.camera.size, None, None)
    cam = real_result.camera
    assert abs(rms - real_result.rms_px) < 1e-4
    np.testing.assert_allclose([cam.fx, cam.fy, cam.cx, cam.cy], [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], atol=0.05)
    direct = CameraModel(cam.width, cam.height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist.ravel()[:5])
    assert model_disagreement(cam, direct).max_px < 0.05
    # and the figures are sane for this 640x512 camera
    assert 0.05 < real_result.rms_px < 0.5
    assert 480 < cam.fx < 560 and abs(cam.fx - cam.fy) < 5
    assert all(s > 0 for s in real_result.std.values() if s == s)
    assert len(real_result.views) == 12 and not real_result.dropped


@needs_data
def test_per_view_errors_match_residuals(real_result):
    for view in real_result.views:
        rms = np.sqrt(np.mean(np.sum(view.residuals_uv**2, axis=1)))
        assert abs(rms - view.rms_px) < 1e-3


@needs_data
def test_cross_validation_reports_small_disagreement(real_result):
    detections = [(v.name, v.detection) for v in real_result.views]
    cv = cross_validate(detections, real_result.camera.size, BOARD)
    assert len(cv.half_a.views) == 6 and len(cv.half_b.views) == 6
    assert 0.0 < cv.disagreement.mean_px < cv.disagreement.max_px < 20.0
    assert cv.summary()["covered_mean_px"] <= cv.disagreement.max_px


def test_model_disagreement_of_a_focal_change_is_radial():
    a = CameraModel(640, 480, 500.0, 500.0, 319.5, 239.5)
    b = CameraModel(640, 480, 505.0, 505.0, 319.5, 239.5)
    dis = model_disagreement(a, b, step_px=32)
    corner = np.hypot(319.5, 239.5) * 5.0 / 500.0
    assert dis.max_px == pytest.approx(corner, rel=1e-6)
    assert model_disagreement(a, a).max_px < 1e-6


@needs_data
def test_bad_input_lists_files(tmp_path):
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((512, 640), 128, np.uint8))
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.imread(IMAGES[0])[:400, :500])
    missing = tmp_path / "missing.jpg"
    views, dropped, size = detect_views([*IMAGES[:3], str(blank), str(missing)], BOARD)
    assert len(views) == 3 and size == (640, 512)
    reasons = {Path(d.name).name: d.reason for d in dropped}
    assert "not found" in reasons["blank.png"]
    assert "unreadable" in reasons["missing.jpg"]
    with pytest.raises(CalibrationError, match=r"differ in size: 3 are 640x512 but .*small.png \(500x400\)"):
        detect_views([*IMAGES[:3], str(small)], BOARD)
    # wrong pattern size: nothing found, and the message names every file and the pattern
    with pytest.raises(CalibrationError, match="left01.jpg.*9x5|9x5.*left01.jpg"):
        detect_views(IMAGES[:2], BoardSpec.parse("chessboard:9x5"))
    with pytest.raises(CalibrationError, match="blank.png"):
        calibrate_intrinsics([str(blank)], BOARD)


def test_board_parse_errors():
    assert BoardSpec.parse("chessboard:9x6:0.025").square_m == 0.025
    spec = BoardSpec.parse("charuco:7x5:0.04:0.03")
    assert spec.corner_count == 24 and spec.object_points().shape == (24, 3)
    for text in ("chess:9x6", "chessboard:9", "chessboard:9x6:abc", "charuco:7x5:0.04", "charuco:7x5:0.04:0.05"):
        with pytest.raises(ConfigError):
            BoardSpec.parse(text)


def test_charuco_detection_on_its_own_image():
    board = BoardSpec.parse("charuco:7x5:0.04:0.03")
    from calib.boards import board_image

    image = board_image(board, pixels_per_m=2500.0, margin_m=0.01)
    detection = detect_board(image, board)
    assert detection is not None and len(detection) == board.corner_count
    # corner k of the printed image sits at (margin + object point) * px/m - 0.5
    expected = (detection.points_in_board[:, :2] + 0.01) * 2500.0 - 0.5
    assert np.abs(detection.pixels_uv - expected).max() < 0.3


@needs_data
def test_cli_intrinsics_writes_three_formats(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["-q", "calib", "intrinsics", *IMAGES[:6], "--board", "chessboard:9x6", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "RMS reprojection error" in text and "cross-validation" in text
    from camchain.io.camera_yaml import load_camera_model

    models = [load_camera_model(out / n) for n in ("camera_opencv.yaml", "camera_info.yaml", "camchain.yaml")]
    assert all(m.is_equal(models[0], atol=1e-9) for m in models)
    assert (out / "calibration.png").stat().st_size > 10_000
    # The default --dist-model auto chose by held-out views and says so; every file has the σ.
    import json

    summary = json.loads((out / "calibration.json").read_text())
    choice = summary["model_choice"]
    assert choice["chosen"] == summary["dist_model"] and set(choice["held_out_rms_px"]) == {
        "none", "k1k2", "k1k2p1p2", "k1k2p1p2k3"}
    assert f"distortion model {choice['chosen']}" in text
    assert all("std" in (out / n).read_text() for n in ("camera_opencv.yaml", "camera_info.yaml", "camchain.yaml"))


def test_cli_no_board_is_exit_2(tmp_path, capsys):
    paths = []
    for k in range(2):
        paths.append(tmp_path / f"grey{k}.png")
        cv2.imwrite(str(paths[-1]), np.full((100, 120), 90, np.uint8))
    assert main(["calib", "intrinsics", *map(str, paths), "--board", "chessboard:9x6"]) == 2
    err = capsys.readouterr().err
    assert "grey0.png" in err and "grey1.png" in err and "inner corners" in err


