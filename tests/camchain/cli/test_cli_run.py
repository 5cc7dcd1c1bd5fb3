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
    """A node whose LED triangle is 15 % larger than the design (LEDs 2.5-4.5 mm off):
    the renderer must draw its LEDs where the calibrated spec puts them, and the
    localiser must solve with it. Localised with the design spec instead, node 2 is
    off by 0.07 m or dropped (measured, seeds 2-3, triangle ×1.12 / ×1.2); rendered
    from the design spec, off by 0.09-0.18 m."""
    import numpy as np

    from camchain.errors import ConfigError
    from camchain.geometry import invert_pose, transform_points
    from camchain.io.node_yaml import save_node_spec
    from camchain.spec import NodeSpec, default_node_spec

    design = default_node_spec(2, design="ring28")  # ring70's LEDs ×1.15 would not pass the port
    centre = design.led_positions_in_node.mean(axis=0)
    measured = NodeSpec(centre + 1.15 * (design.led_positions_in_node - centre), design.led_colours,
                        design.node_from_cam)
    path = tmp_path / "node2.yaml"
    save_node_spec(measured, path)
    out = run_closed_loop(length_m=4.0, seed=2, progress=False, node_spec_files={2: str(path)}, node_design="ring28")
    # Rendered: node 2's LEDs, as camera 1 detects them, sit at the calibrated positions
    # (measured 0.17-0.29 px off, seeds 2-4), not the design's (1.2-3.4 px away).
    camera_from_node2 = invert_pose(out.truth.world_from_node[1] @ out.chain.nodes[1].node_from_cam) \
        @ out.truth.world_from_node[2]
    triplet = next(t for t in out.localisation.triplets[1] if t.node_id == 2)
    camera = out.frames[1].camera
    for leds, near in ((measured.led_positions_in_node, True), (design.led_positions_in_node, False)):
        offset_px = np.linalg.norm(triplet.uv_px - camera.project(transform_points(camera_from_node2, leds)), axis=1)
        assert np.all(offset_px < 0.6) if near else np.max(offset_px) > 2.0
    # Localised with it: node 2 within 2 cm (measured 0.004-0.006 m, seeds 2-4).
    node2 = out.result["nodes"][2]
    assert node2["estimate"] is not None and node2["error_m"] < 0.02
    assert out.result["robot"]["error_m"] < 0.03
    with pytest.raises(ConfigError, match="not in this chain"):
        run_closed_loop(length_m=4.0, progress=False, node_spec_files={9: str(path)})


def test_dynamic_scenario_localises_each_frame(tmp_path):
    import math

    out = tmp_path / "dyn"
    assert main(["run", "--scenario", "dynamic", "--frames", "2", "--length", "12", "--out", str(out), "--no-progress"]) == 0
    result = json.loads((out / "result.json").read_text())
    frames = result["frames"]
    assert [f["index"] for f in frames] == [0, 1]
    # The tether moves between frames (a stale or repeated frame would not).
    truths = [f["robot"]["truth_m"] for f in frames]
    assert math.dist(*truths) > 0.5
    # Every frame: a real robot error within its stated 3σ, or marked lost (no estimate,
    # no error, no σ) -- never a number that is not one.
    for f in frames:
        robot = f["robot"]
        if robot["estimate_m"] is None:
            assert robot["error_m"] is None and robot["sigma_m"] is None
            continue
        error, sigma = robot["error_m"], robot["sigma_m"]
        assert isinstance(error, float) and math.isfinite(error) and 0.0 <= error < 0.3
        assert isinstance(sigma, float) and math.isfinite(sigma) and 0.0 < sigma < 1.0
        assert error <= 3.0 * sigma
        assert f["nodes_localised"] >= 2 and f["links_used"] >= 1
    # The first frame (the tether at rest, every node in view) is localised.
    assert frames[0]["robot"]["estimate_m"] is not None
    assert len(list((out / "images" / "frame_001").glob("node_*.png"))) == 12


def test_spacing_shorter_than_a_node_is_refused(capsys):
    assert main(["run", "--spacing", "0.1", "--length", "2", "--no-progress"]) == 2
    assert "too short" in capsys.readouterr().err
