"""Aiding readings in dataset.json: round trip, refusal of malformed readings, and
`camchain run --aiding --out DIR` then `camchain localise DIR --aiding` uses them."""

import json

import numpy as np
import pytest

from camchain.aiding import AidingReadings, readings_from_json, readings_to_json
from camchain.cli.main import main
from camchain.errors import ConfigError


def test_readings_round_trip_through_json():
    readings = AidingReadings(up_in_node={1: np.array([0.01, -0.02, 0.9997]), 3: np.array([0.0, 0.0, 1.0])},
                              depth_below_base_m={1: 0.012, 2: -0.3}, robot_heading_rad=0.25)
    back = readings_from_json(json.loads(json.dumps(readings_to_json(readings))), node_count=4)
    assert set(back.up_in_node) == {1, 3}
    np.testing.assert_array_equal(back.up_in_node[1], readings.up_in_node[1])
    assert back.depth_below_base_m == readings.depth_below_base_m
    assert back.robot_heading_rad == 0.25
    empty = readings_from_json(readings_to_json(AidingReadings()), node_count=4)
    assert not empty.up_in_node and not empty.depth_below_base_m and empty.robot_heading_rad is None


@pytest.mark.parametrize(
    "record, message",
    [
        ({"up_in_node": {"9": [0, 0, 1]}}, "not one of 1..3"),
        ({"up_in_node": {"0": [0, 0, 1]}}, "not one of 1..3"),
        ({"up_in_node": {"1": [0, 1]}}, "node 1"),
        ({"depth_below_base_m": {"2": "deep"}}, "not numbers"),
        ({"depth_below_base_m": {"2": float("nan")}}, "node 2"),
        ({"robot_heading_rad": [1, 2]}, "not numbers"),
        ({"gps": 1}, "unknown field"),
        ([1, 2], "must be a mapping"),
    ],
)
def test_malformed_readings_are_refused(record, message):
    with pytest.raises(ConfigError, match=message):
        readings_from_json(record, node_count=4)


def test_run_out_then_localise_with_aiding(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--length", "4", "--aiding", "accel,depth", "--out", str(out), "--no-progress"]) == 0
    manifest = json.loads((out / "dataset.json").read_text())
    assert set(manifest["aiding"]["up_in_node"]) == {"1", "2", "3", "4"}
    capsys.readouterr()
    assert main(["localise", str(out), "--aiding", "accel,depth", "--json", "--no-progress"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["config"]["aiding"]["sensors"] == ["accel", "depth"]
    assert result["robot"]["estimate_m"] is not None and result["robot"]["status"] == "localised"
    # Heading was not recorded: asking for it is a one-line error.
    assert main(["localise", str(out), "--aiding", "heading", "--no-progress"]) == 2
    assert "no robot heading reading" in capsys.readouterr().err
