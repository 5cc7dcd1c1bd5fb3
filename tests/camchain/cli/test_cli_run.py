"""`camchain run`: bad input gives one line and exit 2; a small run writes its outputs."""

import json
import os

import pytest

from camchain.cli.main import main
from render import run_closed_loop


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--turbidity", "-0.5"], "must be >= 0"),
        (["--turbidity", "murky"], "not a number"),
        (["--spacing", "40"], "longer than the tether"),
        (["--scenario", "spiral"], "invalid choice"),
        (["--resolution", "640by480"], "resolution must look like"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(["run", *argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_unwritable_out_dir(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    os.chmod(locked, 0o500)
    try:
        if os.access(locked, os.W_OK):  # root ignores permissions: use a file instead
            target = tmp_path / "a_file"
            target.write_text("x")
            out = str(target / "sub")
        else:
            out = str(locked / "sub")
        assert main(["run", "--length", "3", "--out", out, "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "cannot write to output directory" in err
    finally:
        os.chmod(locked, 0o700)


def test_small_run_writes_result_images_and_trajectories(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--length", "4", "--turbidity", "0.3", "--seed", "3", "--out", str(out), "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert "robot (node 4)" in table
    result = json.loads((out / "result.json").read_text())
    assert result["schema"] == "camchain.result/1"
    assert result["config"]["seed"] == 3 and result["config"]["turbidity_per_m"] == 0.3
    assert len(result["nodes"]) == 5
    # One link entry per candidate pair j = i+1..i+4 of every camera.
    pairs = {(ln["from"], ln["to"]) for ln in result["links"]}
    assert pairs == {(i, j) for i in range(4) for j in range(i + 1, min(i + 5, 5))}
    assert all(ln["used"] or ln["reason"] for ln in result["links"])
    assert result["robot"]["error_m"] is not None and result["robot"]["error_m"] < 0.1
    assert set(result["timings_s"]) >= {"render", "detect", "pnp", "solve"}
    assert "flex" in result
    assert len(list((out / "images").glob("node_*.png"))) == 4
    tum = (out / "estimate.tum").read_text().splitlines()
    assert len(tum) == 6 and len(tum[1].split()) == 8
    assert (out / "chain.png").stat().st_size > 1000


def test_same_seed_same_result():
    a = run_closed_loop(length_m=3.0, seed=5, progress=False).result
    b = run_closed_loop(length_m=3.0, seed=5, progress=False).result
    a.pop("timings_s"), b.pop("timings_s")
    assert a == b


def test_calibrated_node_spec_is_used(tmp_path):
    import numpy as np

    from camchain.io.node_yaml import save_node_spec
    from camchain.spec import NodeSpec, default_node_spec

    design = default_node_spec(2)
    measured = NodeSpec(design.led_positions_in_node + np.array([0.0, 0.001, -0.0005]), design.led_colours,
                        design.node_from_cam)
    path = tmp_path / "node2.yaml"
    save_node_spec(measured, path)
    out = run_closed_loop(length_m=4.0, seed=2, progress=False, node_spec_files={2: str(path)})
    assert out.result["robot"]["error_m"] < 0.1
    with pytest.raises(Exception, match="not in this chain"):
        run_closed_loop(length_m=4.0, progress=False, node_spec_files={9: str(path)})


def test_dynamic_scenario_localises_each_frame(tmp_path):
    out = tmp_path / "dyn"
    assert main(["run", "--scenario", "dynamic", "--frames", "2", "--length", "12", "--out", str(out), "--no-progress"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert [f["index"] for f in result["frames"]] == [0, 1]
    assert all("error_m" in f["robot"] for f in result["frames"])
    assert result["frames"][0]["robot"]["error_m"] is not None and result["frames"][0]["robot"]["error_m"] < 0.3
    assert len(list((out / "images" / "frame_001").glob("node_*.png"))) == 12


def test_spacing_shorter_than_a_node_is_refused(capsys):
    assert main(["run", "--spacing", "0.1", "--length", "2", "--no-progress"]) == 2
    assert "too short" in capsys.readouterr().err
