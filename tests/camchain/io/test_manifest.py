"""A hand-written minimal manifest (tether length, spacing, camera file, which image is
which node) over plain JPEG / PNG files localises without ground truth; the defaults it
takes are said; a key the format does not have is refused with the nearest one."""

from __future__ import annotations

import json
import logging
import shutil

import cv2
import numpy as np
import pytest

from camchain.cli.main import main
from camchain.errors import ConfigError
from camchain.io.dataset import load_dataset
from camchain.io.manifest import load_manifest
from camchain.spec import LEGACY_DESIGN
from helpers import jpeg_4_4_4_q99, small_rendered_run

# What `camchain dataset check` asks of a JPEG: stronger compression loses faint LEDs.
JPEG_4_4_4_Q99 = jpeg_4_4_4_q99()
MINIMAL = """\
length_m: 4
spacing_m: 1
camera: intrinsics.yaml
images:
  0: pics/IMG_0100.png
  1: pics/IMG_0101.jpg
  2: pics/cam_two.png
  3: pics/IMG_0103.jpg
"""


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """A small rendered run: its frames stand in for a real node camera's. A manifest
    that names no node design means the thesis's ring28, so the nodes are built to it."""
    return small_rendered_run(tmp_path_factory.mktemp("manifest") / "run", seed=4, design=LEGACY_DESIGN)


def hand_made(rendered, root, manifest=MINIMAL):
    """The rendered frames as a person would bring them: their own file names, half of
    them JPEG, the camera model under its own name, and a hand-written dataset.yaml."""
    (root / "pics").mkdir(parents=True)
    shutil.copy(rendered / "camera.yaml", root / "intrinsics.yaml")
    names = {0: "IMG_0100.png", 1: "IMG_0101.jpg", 2: "cam_two.png", 3: "IMG_0103.jpg"}
    for node, name in names.items():
        image = cv2.imread(str(rendered / "images" / f"node_{node:03d}.png"))
        cv2.imwrite(str(root / "pics" / name), image, JPEG_4_4_4_Q99)
    (root / "dataset.yaml").write_text(manifest)
    return root


def test_a_hand_written_minimal_manifest_localises(rendered, tmp_path, caplog):
    root = hand_made(rendered, tmp_path / "pool")
    with caplog.at_level(logging.INFO, logger="camchain.io.dataset"):
        data = load_dataset(root)
    assert sorted(f.node_id for f in data.frames) == [0, 1, 2, 3] and data.chain.node_count == 5
    assert data.problems == {}
    said = " ".join(data.defaults)
    for default in ("schema camchain.dataset/1", "world_from_base the identity", "node_design ring28"):
        assert default in said and default in caplog.text
    assert main(["dataset", "check", str(root)]) == 0
    out = tmp_path / "loc"
    assert main(["localise", str(root), "--out", str(out), "--no-progress"]) == 0
    mine = json.loads((out / "result.json").read_text())
    ran = json.loads((rendered / "result.json").read_text())
    assert mine["robot"]["truth_m"] is None and mine["config"]["dataset_defaults"] == data.defaults
    # the JPEGs move the LEDs' centroids a little: the estimate stays within its own σ of the PNG run's
    shift = np.linalg.norm(np.subtract(mine["robot"]["estimate_m"], ran["robot"]["estimate_m"]))
    assert shift < ran["robot"]["sigma_m"]
    assert (out / "report.html").exists()


def test_a_folder_of_node_named_jpegs_needs_no_mapping(rendered, tmp_path):
    root = tmp_path / "ds"
    (root / "images").mkdir(parents=True)
    shutil.copy(rendered / "camera.yaml", root / "camera.yaml")
    for node in range(4):
        image = cv2.imread(str(rendered / "images" / f"node_{node:03d}.png"))
        cv2.imwrite(str(root / "images" / f"node_{node:03d}.JPG"), image)
    (root / "dataset.json").write_text(json.dumps({"length_m": 4, "spacing_m": 1}))
    data = load_dataset(root)
    assert len(data.frames) == 4
    assert any(d.startswith("camera camera.yaml") for d in data.defaults)


@pytest.mark.parametrize("text, message", [
    ("length_m: 4\nspacing: 1\ncamera: intrinsics.yaml\n", "unknown key 'spacing' (did you mean 'spacing_m'?)"),
    ("length_m: 4\nspacing_m: 1\nimages: [a.png]\n", "images must be a folder (a string) or a mapping"),
    ("length_m: 4\nspacing_m: 1\nimages: {one: a.png}\n", "images key 'one' is not a node id"),
    ("length_m: 4\nspacing_m: 1\nimages: {7: a.png}\n", "images for node 7, which the chain (0..4) does not have"),
    ("length_m: 4\nspacing_m: 1\nnode_design: ring99\n", "unknown node design 'ring99'; choose one of"),
    ("length_m: [4\n", "is not valid YAML"),
    ("- length_m: 4\n", "must be a mapping of keys"),
])
def test_bad_hand_written_manifests_say_what_is_wrong(tmp_path, text, message):
    (tmp_path / "dataset.yaml").write_text(text)
    with pytest.raises(ConfigError) as info:
        load_manifest(tmp_path)
    assert message in str(info.value) and "dataset.yaml" in str(info.value)


def test_every_manifest_problem_is_reported_at_once(tmp_path):
    (tmp_path / "dataset.yaml").write_text("lenght_m: 4\nspacing_m: -1\nworld_from_base: 3\n")
    with pytest.raises(ConfigError) as info:
        load_manifest(tmp_path)
    text = str(info.value)
    for part in ("unknown key 'lenght_m' (did you mean 'length_m'?)", "missing field 'length_m'",
                 "world_from_base must be a 4x4 matrix"):
        assert part in text


def test_two_manifests_are_refused(tmp_path):
    (tmp_path / "dataset.yaml").write_text("length_m: 4\n")
    (tmp_path / "dataset.json").write_text("{}")
    with pytest.raises(ConfigError, match="has 2 manifests"):
        load_manifest(tmp_path)


def test_a_key_unlike_any_known_one_is_ignored_with_a_warning(tmp_path, caplog):
    (tmp_path / "dataset.yaml").write_text("length_m: 4\nspacing_m: 1\npool_temperature_c: 12\n")
    with caplog.at_level(logging.WARNING, logger="camchain.io.manifest"):
        assert load_manifest(tmp_path).node_count == 5
    assert "ignoring key 'pool_temperature_c'" in caplog.text
