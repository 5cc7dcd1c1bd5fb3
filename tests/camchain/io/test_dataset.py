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


def test_calibrated_node_specs_travel_with_the_dataset(tmp_path, monkeypatch, capsys):
    """`run --node-spec` writes the calibrated spec into the dataset; `localise` uses it."""
    from camchain.cli import localise_cmd
    from camchain.io.node_yaml import save_node_spec
    from camchain.spec import NodeSpec, default_node_spec

    design = default_node_spec(2)
    measured = NodeSpec(design.led_positions_in_node + np.array([[0.0, 0.002, -0.001]] * 3), design.led_colours,
                        design.node_from_cam)
    spec_file = tmp_path / "node2.yaml"
    save_node_spec(measured, spec_file)
    out = tmp_path / "run"
    assert main(["run", "--length", "4", "--node-spec", f"2={spec_file}", "--out", str(out), "--no-progress"]) == 0
    manifest = json.loads((out / "dataset.json").read_text())
    assert manifest["node_specs"] == {"2": "node_specs/node_002.yaml"}
    data = load_dataset(out)
    np.testing.assert_array_equal(data.chain.nodes[2].led_positions_in_node, measured.led_positions_in_node)
    np.testing.assert_array_equal(data.chain.nodes[1].led_positions_in_node, default_node_spec(1).led_positions_in_node)
    seen = {}
    real = localise_cmd.localise

    def spy(frames, chain, *args, **kwargs):
        seen["chain"] = chain
        return real(frames, chain, *args, **kwargs)

    monkeypatch.setattr(localise_cmd, "localise", spy)
    assert main(["localise", str(out), "--no-progress"]) == 0
    np.testing.assert_array_equal(seen["chain"].nodes[2].led_positions_in_node, measured.led_positions_in_node)
    assert not np.array_equal(seen["chain"].nodes[2].led_positions_in_node, design.led_positions_in_node)


def test_capture_times_travel_with_the_dataset(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "--length", "4", "--seed", "4", "--out", str(out), "--no-progress"]) == 0
    manifest = json.loads((out / "dataset.json").read_text())
    assert "capture_times_s" not in manifest  # a still run's frames have no time
    assert all(f.timestamp_s == 0.0 for f in load_dataset(out).frames)
    manifest["capture_times_s"] = {"0": 10.0, "1": 10.1, "3": 10.3}  # node 2's time not recorded
    (out / "dataset.json").write_text(json.dumps(manifest))
    times = {f.node_id: f.timestamp_s for f in load_dataset(out).frames}
    assert times == {0: 10.0, 1: 10.1, 2: 0.0, 3: 10.3}
    for bad, message in (({"9": 1.0}, "which the chain"), ({"1": "soon"}, "finite number"), ([1.0], "mapping")):
        manifest["capture_times_s"] = bad
        (out / "dataset.json").write_text(json.dumps(manifest))
        with pytest.raises(ConfigError, match=message):
            load_dataset(out)
