"""Offline datasets: `camchain run --out` writes one; `camchain localise` reads it back."""

import json

import numpy as np
import pytest

from camchain.cli.main import main
from camchain.io.dataset import load_dataset
from camchain.errors import ConfigError


def test_run_output_is_a_dataset_that_localises_to_the_same_estimate(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--length", "4", "--seed", "4", "--out", str(out), "--no-progress"]) == 0
    ran = json.loads((out / "result.json").read_text())
    data = load_dataset(out)
    assert len(data.frames) == 4 and data.chain.node_count == 5
    again = tmp_path / "again"
    assert main(["localise", str(out), "--out", str(again), "--no-progress"]) == 0
    assert "robot (node 4): estimate" in capsys.readouterr().out
    relocalised = json.loads((again / "result.json").read_text())
    assert relocalised["robot"]["truth_m"] is None and relocalised["robot"]["error_m"] is None
    np.testing.assert_allclose(relocalised["robot"]["estimate_m"], ran["robot"]["estimate_m"], atol=1e-9)


def test_bad_datasets_are_clear_errors(tmp_path, capsys):
    with pytest.raises(ConfigError, match="no dataset.json"):
        load_dataset(tmp_path)
    (tmp_path / "dataset.json").write_text('{"schema": "camchain.dataset/1", "length_m": 4, "spacing_m": 1, "camera": "cam.yaml"}')
    assert main(["localise", str(tmp_path), "--no-progress"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_broken_image_is_skipped_not_fatal(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "--length", "4", "--out", str(out), "--no-progress"]) == 0
    (out / "images" / "node_002.png").write_bytes(b"not a png")
    data = load_dataset(out)
    assert data.problems == {"node_002.png": "not a readable image"}
    assert sorted(f.node_id for f in data.frames) == [0, 1, 3]
    assert main(["localise", str(out), "--no-progress"]) == 0
