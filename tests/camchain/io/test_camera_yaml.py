"""Round trips of the three camera file formats, format detection and bad files."""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camchain.camera import CameraModel, rpi_v2_camera
from camchain.io.camera_yaml import (
    FORMATS,
    detect_format,
    infer_format,
    load_camera_model,
    roundtrip,
    save_camera_model,
)
from camchain.errors import ConfigError

# OpenCV 4's calibration sample writes %YAML:1.0 files like this one.
OPENCV4_FILE = """%YAML:1.0
---
image_width: 640
image_height: 512
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 5.1880620548237619e+02, 0., 3.1533160032836645e+02, 0.,
       5.1903655714768547e+02, 2.4975424056237514e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -5.9026549177604838e-02, 1.0461210232786415e-01,
       -8.4105261949468513e-05, 2.1365844462957668e-03,
       -3.6094165947053045e-02 ]
"""

KALIBR_TWO_CAMS = """cam0:
  camera_model: pinhole
  intrinsics: [461.6, 460.3, 366.2, 249.0]
  distortion_model: radtan
  distortion_coeffs: [-0.27, 0.06, 0.0002, 0.00002]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [1.0, 0.0, 0.0, -0.11]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  intrinsics: [460.0, 459.0, 379.0, 255.0]
  distortion_model: radtan
  distortion_coeffs: [-0.26, 0.06, 0.0, 0.0]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""


@pytest.mark.parametrize("fmt", FORMATS)
def test_roundtrip_in_memory_is_exact(fmt):
    model = CameraModel(640, 480, 531.234567891, 529.87654321, 321.123, 238.987,
                        [-0.12345678, 0.0876543, 1.2e-4, -3.4e-4, -0.0123456], "bench cam")
    back = roundtrip(model, fmt)
    assert back.is_equal(model, atol=0.0)
    assert back.name == "bench cam"


@pytest.mark.parametrize("fmt", FORMATS)
def test_roundtrip_through_files_with_detection(tmp_path, fmt):
    model = rpi_v2_camera()
    path = tmp_path / f"cam.{fmt}.yaml"
    save_camera_model(model, path, fmt)
    assert detect_format(path.read_text()) == fmt
    assert load_camera_model(path).is_equal(model, atol=0.0)
    with open(path) as fh:  # a file object works too
        assert load_camera_model(fh).is_equal(model, atol=0.0)


@settings(max_examples=25, deadline=None)
@given(
    fx=st.floats(50, 5000), aspect=st.floats(0.9, 1.1), cx=st.floats(0, 640), cy=st.floats(0, 480),
    dist=st.lists(st.floats(-1, 1), min_size=5, max_size=5),
    fmt=st.sampled_from(FORMATS),
)
def test_roundtrip_random_models(fx, aspect, cx, cy, dist, fmt):
    model = CameraModel(640, 480, fx, fx * aspect, cx, cy, dist)
    assert roundtrip(model, fmt).is_equal(model, atol=0.0)


def test_reads_opencv4_yaml_and_kalibr_second_camera():
    model = load_camera_model(io.StringIO(OPENCV4_FILE))
    assert model.size == (640, 512) and model.fx == pytest.approx(518.80620548237619)
    assert model.dist[4] == pytest.approx(-0.036094165947053045)
    cam0 = load_camera_model(io.StringIO(KALIBR_TWO_CAMS))
    cam1 = load_camera_model(io.StringIO(KALIBR_TWO_CAMS), camera="cam1")
    assert cam0.fx == 461.6 and cam1.fx == 460.0 and cam1.dist[0] == -0.26 and cam1.dist[4] == 0.0


def test_infer_format_from_names():
    assert infer_format("out/camchain-bag.yaml") == "kalibr"
    assert infer_format("left_camera_info.yaml") == "ros"
    assert infer_format("cam_ros.yaml") == "ros"
    assert infer_format("camera.yaml") == "opencv"
    assert infer_format("calib.xml") == "opencv"


def test_bad_files_raise_config_error_with_the_path(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match="nope.yaml"):
        load_camera_model(missing)
    junk = tmp_path / "junk.yaml"
    junk.write_text("just: [some, yaml]\n")
    with pytest.raises(ConfigError, match="junk.yaml.*known format"):
        load_camera_model(junk)
    broken = tmp_path / "broken_camera_info.yaml"
    broken.write_text("image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [1, 2]}\n")
    with pytest.raises(ConfigError, match="broken_camera_info.yaml.*camera_matrix"):
        load_camera_model(broken)
    fisheye = tmp_path / "camchain-fish.yaml"
    fisheye.write_text(KALIBR_TWO_CAMS.replace("radtan", "equidistant", 1))
    with pytest.raises(ConfigError, match="equidistant"):
        load_camera_model(fisheye)
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("camera_matrix: [unclosed\nimage_width: 3\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_camera_model(bad_yaml)


def test_kalibr_keeps_k3_in_extra_key(caplog):
    model = CameraModel(640, 480, 500.0, 500.0, 320.0, 240.0, [0.1, -0.2, 0.0, 0.0, 0.05])
    buffer = io.StringIO()
    save_camera_model(model, buffer, "kalibr")
    assert "camchain_k3" in buffer.getvalue() and "k3" in caplog.text
    assert np.isclose(load_camera_model(io.StringIO(buffer.getvalue())).dist[4], 0.05)
