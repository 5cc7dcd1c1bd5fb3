"""`camchain dataset check DIR` names every problem of a dataset, file by file, on a
broken copy of a valid one; exit 0 when usable, 1 when not, 2 when DIR is no folder."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from camchain.camera import CameraModel
from camchain.cli.main import main
from camchain.io.camera_yaml import save_camera_model
from camchain.io.dataset_check import check_dataset, jpeg_encoding

from helpers import jpeg_4_4_4_q99

CAMERA = CameraModel(width=64, height=48, fx=60.0, fy=60.0, cx=31.5, cy=23.5)
LOSSLESS_ENOUGH = jpeg_4_4_4_q99()
MANIFEST = """\
length_m: 3
spacing_m: 1
camera: intrinsics.yaml
images:
  0: a.png
  1: b.jpg
  2: c.png
"""


def valid(root, manifest=MANIFEST):
    """A tiny hand-made dataset: 3 m, cameras 0..2 at 64x48 (node 3 is the robot)."""
    root.mkdir(parents=True, exist_ok=True)
    save_camera_model(CAMERA, root / "intrinsics.yaml", fmt="opencv")
    for node, name in enumerate(("a.png", "b.jpg", "c.png")):
        ok, data = cv2.imencode(name[-4:], np.full((48, 64, 3), 20 + 10 * node, np.uint8), LOSSLESS_ENOUGH)
        (root / name).write_bytes(data.tobytes())
    (root / "dataset.yaml").write_text(manifest)
    return root


def problems(root):
    return [str(f) for f in check_dataset(root).errors]


def test_a_valid_dataset_passes(tmp_path, capsys):
    report = check_dataset(valid(tmp_path / "ds"))
    assert report.ok and report.usable_frames == 3 and not report.errors and not report.warnings
    assert main(["dataset", "check", str(tmp_path / "ds")]) == 0
    out = capsys.readouterr().out
    assert "defaults used" in out and "world_from_base the identity" in out and "3 of 3 image(s) usable" in out


def _break(root, how):
    if how == "missing image":
        (root / "b.jpg").unlink()
    elif how == "unreadable image":
        (root / "c.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    elif how == "wrong size":
        ok, data = cv2.imencode(".png", np.zeros((24, 32, 3), np.uint8))
        (root / "a.png").write_bytes(data.tobytes())
    elif how == "node out of range":
        (root / "dataset.yaml").write_text(MANIFEST + "  9: a.png\n")
    elif how == "robot has no camera":
        (root / "dataset.yaml").write_text(MANIFEST + "  3: a.png\n")
    elif how == "missing camera model":
        (root / "intrinsics.yaml").unlink()
    elif how == "bad camera model":
        (root / "intrinsics.yaml").write_text("camera_matrix: 12\n")
    elif how == "bad key":
        (root / "dataset.yaml").write_text(MANIFEST.replace("spacing_m", "spacing"))
    elif how == "bad yaml":
        (root / "dataset.yaml").write_text("length_m: [3\n")
    elif how == "no manifest":
        (root / "dataset.yaml").unlink()


@pytest.mark.parametrize("how, where, message", [
    ("missing image", "b.jpg (node 1)", "no such file"),
    ("unreadable image", "c.png (node 2)", "not a readable image"),
    ("wrong size", "a.png (node 0)", "is 32x24, the camera model is 64x48"),
    ("node out of range", "dataset.yaml", "images for node 9, which the chain (0..3) does not have"),
    ("robot has no camera", "a.png (node 3)", "node 3 has no camera in this chain"),
    ("missing camera model", "intrinsics.yaml", "missing: the camera model"),
    ("bad camera model", "intrinsics.yaml", "intrinsics.yaml"),
    ("bad key", "dataset.yaml", "unknown key 'spacing' (did you mean 'spacing_m'?)"),
    ("bad yaml", "dataset.yaml", "is not valid YAML"),
    ("no manifest", "dataset.json", "no dataset.json (or dataset.yaml)"),
])
def test_each_problem_is_reported_on_a_broken_copy(tmp_path, capsys, how, where, message):
    root = valid(tmp_path / "ds")
    _break(root, how)
    found = problems(root)
    assert any(f"ERROR   {where}: " in line and message in line for line in found), found
    assert main(["dataset", "check", str(root)]) == 1
    assert message in capsys.readouterr().out


def test_every_problem_is_listed_not_only_the_first(tmp_path):
    root = valid(tmp_path / "ds")
    for how in ("missing image", "unreadable image", "wrong size"):
        _break(root, how)
    assert len(problems(root)) == 3
    assert check_dataset(root).usable_frames == 0


def test_a_camera_without_an_image_is_a_warning_not_an_error(tmp_path):
    root = valid(tmp_path / "ds", MANIFEST.replace("  2: c.png\n", ""))
    report = check_dataset(root)
    assert report.ok and [str(w) for w in report.warnings] == [
        "WARNING node 2: no image: the localiser skips this camera (the chain can skip a node, not many in a row)"]


def test_stray_files_in_an_image_folder_are_named(tmp_path):
    root = valid(tmp_path / "ds", "length_m: 3\nspacing_m: 1\ncamera: intrinsics.yaml\n")
    (root / "images").mkdir()
    (root / "a.png").rename(root / "images" / "node_000.png")
    (root / "b.jpg").rename(root / "images" / "IMG_0001.jpg")
    report = check_dataset(root)
    assert report.ok and report.usable_frames == 1
    assert any("IMG_0001.jpg" in str(w) and "not named node_NNN" in str(w) for w in report.warnings)


def test_json_output_and_exit_code_2_for_no_folder(tmp_path, capsys):
    root = valid(tmp_path / "ds")
    _break(root, "wrong size")
    assert main(["dataset", "check", str(root), "--json"]) == 1
    record = json.loads(capsys.readouterr().out)
    assert record["ok"] is False and record["usable_frames"] == 2
    assert main(["dataset", "check", str(tmp_path / "nope")]) == 2
    assert "is not a folder" in capsys.readouterr().err


@pytest.mark.parametrize("params, lossy", [
    (LOSSLESS_ENOUGH, False),
    ([cv2.IMWRITE_JPEG_QUALITY, 99, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420], True),
    ([cv2.IMWRITE_JPEG_QUALITY, 95, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444], True),
])
def test_lossy_jpegs_are_a_warning(tmp_path, params, lossy):
    root = valid(tmp_path / "ds")
    ok, data = cv2.imencode(".jpg", np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8), params)
    (root / "b.jpg").write_bytes(data.tobytes())
    report = check_dataset(root)
    assert report.ok
    assert any("JPEG(s) with chroma subsampling" in str(w) for w in report.warnings) == lossy


def test_the_jpeg_reader_survives_any_truncation():
    ok, data = cv2.imencode(".jpg", np.zeros((48, 64, 3), np.uint8))
    data = data.tobytes()
    assert jpeg_encoding(data)[0] is True and jpeg_encoding(b"GIF89a") is None
    for end in range(len(data)):
        jpeg_encoding(data[:end])


def test_check_reports_every_unknown_key_even_one_localise_ignores(tmp_path):
    root = valid(tmp_path / "ds", MANIFEST + "pool_temperature_c: 12\n")
    assert any("unknown key 'pool_temperature_c'" in line for line in problems(root))
