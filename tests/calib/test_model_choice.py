"""The distortion model chosen by held-out views, the coverage check, and the σ in the
camera files."""

from __future__ import annotations

import numpy as np
import pytest

from calib.boards import BoardDetection, BoardSpec
from calib.intrinsics import calibrate_detections
from calib.model_choice import choose_model, held_out_rms_px, uncovered_corners
from camchain.camera import CameraModel
from camchain.errors import CalibrationError
from camchain.geometry import rotation_from_rotvec
from camchain.io.camera_yaml import camera_model_text, parse_camera_model

BOARD = BoardSpec.parse("chessboard:9x6:0.025")


def synthetic_views(camera: CameraModel, count: int, seed: int, spread: float = 1.0, tilt: float = 0.35):
    """Board corners projected by ``camera`` from random poses 0.3–0.6 m away, 0.1 px
    noise; ``spread`` < 1 keeps the board near the image centre."""
    rng = np.random.default_rng(seed)
    points = BOARD.object_points()
    centre = points.mean(axis=0)
    views = []
    while len(views) < count:
        rotation = rotation_from_rotvec(rng.normal(0.0, tilt, 3))
        depth = rng.uniform(0.3, 0.6) if spread >= 1 else 0.6
        offset = np.r_[rng.uniform(-0.12, 0.12, 2) * spread * depth / 0.45, depth]
        in_cam = (points - centre) @ rotation.T + offset
        uv = camera.project(in_cam)
        if not np.all(np.isfinite(uv)) or uv[:, 0].min() < 0 or uv[:, 1].min() < 0 \
                or uv[:, 0].max() > camera.width - 1 or uv[:, 1].max() > camera.height - 1:
            continue
        uv = uv + rng.normal(0.0, 0.1, uv.shape)
        views.append((f"view{len(views)}", BoardDetection(np.arange(len(points)), uv, points, camera.size)))
    return views


@pytest.mark.parametrize("dist, expected", [([-0.25, 0.08, 0, 0, 0], "k1k2"), ([0, 0, 0, 0, 0], "none")])
def test_the_model_that_generated_the_views_is_the_one_chosen(dist, expected):
    camera = CameraModel(640, 480, 500.0, 500.0, 321.0, 238.0, np.array(dist, float))
    views = synthetic_views(camera, 12, seed=1)
    choice = choose_model(views, camera.size, BOARD)
    assert choice.chosen == expected, choice.reason
    scores = {s.dist_model: s for s in choice.scores}
    assert all(s.held_out_rms_px >= s.fit_rms_px * 0.95 for s in choice.scores)  # unseen views fit no better
    if expected == "k1k2":
        assert scores["none"].held_out_rms_px > 2 * scores["k1k2"].held_out_rms_px  # the missing terms show


def test_held_out_error_exposes_a_model_fitted_to_few_central_views():
    camera = CameraModel(640, 480, 500.0, 500.0, 321.0, 238.0, np.array([-0.25, 0.08, 0, 0, 0.0]))
    views = synthetic_views(camera, 6, seed=3, spread=0.1, tilt=0.1)
    full = held_out_rms_px(views, camera.size, BOARD, "k1k2p1p2k3")
    fit = calibrate_detections(views, camera.size, BOARD, dist_model="k1k2p1p2k3")
    assert full > fit.rms_px  # the own-corner RMS flatters it
    assert uncovered_corners(fit) == ["top left", "top right", "bottom left", "bottom right"]
    assert uncovered_corners(calibrate_detections(synthetic_views(camera, 20, seed=4), camera.size, BOARD,
                                                  dist_model="k1k2")) == []
    with pytest.raises(CalibrationError, match="at least 6 views"):
        choose_model(views[:4], camera.size, BOARD)


@pytest.mark.parametrize("fmt", ["opencv", "ros", "kalibr"])
def test_every_camera_file_carries_the_calibrations_sigma_and_still_reads(fmt):
    camera = CameraModel(640, 480, 500.0, 501.0, 321.0, 238.0, np.array([-0.25, 0.08, 0.001, 0.0, 0.0]))
    std = {"fx": 1.5, "fy": 1.6, "cx": 0.7, "cy": 0.6, "k1": 0.003, "k2": 0.009, "p1": 0.0002, "p2": 0.0001, "k3": 0.0}
    text = camera_model_text(camera, fmt, std)
    if fmt == "opencv":
        import cv2

        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        written = [*fs.getNode("camera_matrix_std").mat().ravel(), *fs.getNode("distortion_coefficients_std").mat().ravel()]
    else:
        import yaml

        data = yaml.safe_load(text)
        written = ([*data["camera_matrix_std"]["data"], *data["distortion_coefficients_std"]["data"]] if fmt == "ros"
                   else [*data["cam0"]["camchain_intrinsics_std"], *data["cam0"]["camchain_distortion_std"]])
    np.testing.assert_allclose(written, [std[k] for k in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")])
    back = parse_camera_model(text)
    assert back.fx == pytest.approx(500.0) and back.dist[0] == pytest.approx(-0.25)
