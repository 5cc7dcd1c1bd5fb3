"""A dataset may not make the program read outside its folder, block on a FIFO, read
without limit, decode a giant image, or accept a pose that is not a pose."""

import json
import os
import struct
import zlib

import cv2
import numpy as np
import pytest

from camchain.camera import CameraModel
from camchain.cli.main import main
from camchain.errors import ConfigError
from camchain.io.camera_yaml import save_camera_model
from camchain.io.dataset import load_dataset
from camchain.io.node_yaml import save_node_spec
from camchain.spec import default_node_spec

CAMERA = CameraModel(width=64, height=48, fx=60.0, fy=60.0, cx=31.5, cy=23.5)


def make_dataset(root, **changes):
    """A tiny valid dataset (3 m, cameras 0..2 at 64x48) with manifest fields changed."""
    (root / "images").mkdir(parents=True, exist_ok=True)
    save_camera_model(CAMERA, root / "camera.yaml", fmt="ros")
    for node in range(3):
        ok, png = cv2.imencode(".png", np.full((48, 64, 3), 10 * node, np.uint8))
        (root / "images" / f"node_{node:03d}.png").write_bytes(png.tobytes())
    meta = {"schema": "camchain.dataset/1", "length_m": 3.0, "spacing_m": 1.0, "camera": "camera.yaml",
            "world_from_base": np.eye(4).tolist(), "images": "images", **changes}
    (root / "dataset.json").write_text(json.dumps(meta))
    return root


def png_header(width, height):
    """The first chunk of a PNG claiming ``width`` x ``height`` (no pixel data)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk


def test_the_tiny_dataset_loads(tmp_path):
    data = load_dataset(make_dataset(tmp_path))
    assert sorted(f.node_id for f in data.frames) == [0, 1, 2] and data.problems == {}


@pytest.mark.parametrize("changes, message", [
    ({"camera": "../../../../etc/passwd"}, "leads out of the dataset folder ('..')"),
    ({"camera": "/dev/zero"}, "is an absolute path"),
    ({"camera": 7}, "camera must be a relative path"),
    ({"images": "/tmp"}, "is an absolute path"),
    ({"node_specs": {"1": "/etc/hostname"}}, "is an absolute path"),
    ({"node_specs": {"1": "../node.yaml"}}, "leads out"),
    ({"node_specs": ["node.yaml"]}, "node_specs must be a mapping of node id to file, got a list"),
    ({"node_specs": 3}, "node_specs must be a mapping of node id to file, got a int"),
    ({"node_specs": {"one": "node.yaml"}}, "is not a node id"),
    ({"node_specs": {"9": "node.yaml"}}, "which the chain (0..3) does not have"),
    ({"world_from_base": "identity"}, "must be a 4x4 matrix"),
    ({"world_from_base": [[1, 0, 0], [0, 1, 0, 0]]}, "world_from_base must be a 4x4 matrix"),
    ({"world_from_base": (np.eye(4) * np.nan).tolist()}, "non-finite"),
    ({"world_from_base": (5 * np.eye(4)).tolist()}, "not a rigid transform"),
    ({"world_from_base": np.diag([1.0, 1.0, -1.0, 1.0]).tolist()}, "not a rigid transform"),
    ({"length_m": "30"}, "length_m must be a finite number"),
    ({"length_m": True}, "length_m must be a finite number"),
    ({"length_m": 1e300}, "limit of 2000 m"),
    ({"length_m": 10**400}, "length_m must be a finite number"),
    ({"spacing_m": 1e-300}, "the limit is 1000"),
])
def test_bad_manifests_are_refused_naming_the_file(tmp_path, changes, message):
    root = make_dataset(tmp_path, **changes)
    with pytest.raises(ConfigError) as info:
        load_dataset(root)
    assert message in str(info.value) and str(root / "dataset.json") in str(info.value)


def test_a_symlink_out_of_the_folder_is_refused_unless_allowed(tmp_path):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    save_camera_model(CAMERA, outside / "cam.yaml", fmt="ros")
    root = make_dataset(tmp_path / "ds", camera="link.yaml")
    (root / "link.yaml").symlink_to(outside / "cam.yaml")
    with pytest.raises(ConfigError, match="through a symlink"):
        load_dataset(root)
    assert len(load_dataset(root, allow_outside=True).frames) == 3


def test_an_absolute_camera_path_needs_allow_outside(tmp_path, capsys):
    save_camera_model(CAMERA, tmp_path / "cam.yaml", fmt="ros")
    root = make_dataset(tmp_path / "ds", camera=str(tmp_path / "cam.yaml"))
    assert main(["localise", str(root), "--no-progress"]) == 2
    assert "--allow-outside" in capsys.readouterr().err
    assert main(["localise", str(root), "--no-progress", "--allow-outside"]) == 0


def test_devices_and_fifos_are_never_read(tmp_path):
    root = make_dataset(tmp_path / "ds", camera="/dev/zero")
    with pytest.raises(ConfigError, match="is not a regular file"):
        load_dataset(root, allow_outside=True)
    os.mkfifo(root / "fifo.yaml")
    (root / "dataset.json").write_text(json.dumps({**json.loads((root / "dataset.json").read_text()),
                                                   "camera": "fifo.yaml"}))
    with pytest.raises(ConfigError, match="is not a regular file"):  # would block on open
        load_dataset(root)
    os.unlink(root / "images" / "node_001.png")
    os.mkfifo(root / "images" / "node_001.png")
    (root / "dataset.json").write_text(json.dumps({**json.loads((root / "dataset.json").read_text()),
                                                   "camera": "camera.yaml"}))
    data = load_dataset(root)
    assert data.problems == {"node_001.png": "is not a regular file"}


def test_oversized_text_files_are_refused(tmp_path):
    root = make_dataset(tmp_path)
    with open(root / "dataset.json", "a") as fh:
        fh.write(" " * (1 << 20))
    with pytest.raises(ConfigError, match="the limit is 1048576"):
        load_dataset(root)


def test_a_giant_image_is_not_decoded(tmp_path, monkeypatch):
    root = make_dataset(tmp_path)
    (root / "images" / "node_001.png").write_bytes(png_header(30000, 30000) + b"\0" * 1000)
    decoded = []
    real = cv2.imdecode
    monkeypatch.setattr(cv2, "imdecode", lambda buf, flags: decoded.append(len(buf)) or real(buf, flags))
    data = load_dataset(root)
    assert data.problems == {"node_001.png": "is 30000x30000, the camera model is 64x48"}
    assert len(decoded) == 2  # nodes 0 and 2 only


def test_a_jpeg_header_size_is_read_without_decoding(tmp_path):
    from camchain.io.dataset import image_header_size

    ok, jpeg = cv2.imencode(".jpg", np.zeros((48, 64, 3), np.uint8))
    assert image_header_size(jpeg.tobytes()) == (64, 48)
    assert image_header_size(png_header(30000, 20000)) == (30000, 20000)
    assert image_header_size(b"GIF89a") is None


def test_two_files_for_one_node_are_refused(tmp_path):
    root = make_dataset(tmp_path)
    (root / "images" / "node_1.png").write_bytes((root / "images" / "node_002.png").read_bytes())
    with pytest.raises(ConfigError, match="two images for node 1: node_001.png and node_1.png"):
        load_dataset(root)


def test_a_node_spec_inside_the_folder_is_read(tmp_path):
    spec = default_node_spec(1)
    root = make_dataset(tmp_path, node_specs={"1": "specs/n1.yaml"})
    (root / "specs").mkdir()
    save_node_spec(spec, root / "specs" / "n1.yaml")
    data = load_dataset(root)
    np.testing.assert_array_equal(data.chain.nodes[1].led_positions_in_node, spec.led_positions_in_node)
