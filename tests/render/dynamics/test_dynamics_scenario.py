"""The dynamic scenario (render.dynamics.scenario) and `camchain tether simulate`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from camchain.cli.main import main
from camchain.errors import TetherModelError
from render.dynamics.scenario import dynamic_shapes, initial_positions, run_dynamic
from render.shapes import TetherShape

LENGTH = 6.0  # short, to keep the test fast


@pytest.fixture(scope="module")
def run():
    return run_dynamic(LENGTH, 4, rng=np.random.default_rng(3), segments=30)


def test_one_shape_per_frame_with_the_same_obstacles(run):
    shapes = run.shapes
    assert len(shapes) == 4
    assert all(isinstance(s, TetherShape) and s.scenario == "dynamic" for s in shapes)
    assert all(s.pillars == shapes[0].pillars and s.vessel == shapes[0].vessel for s in shapes)
    assert len(shapes[0].pillars) == 1 and shapes[0].vessel is not None
    for shape in shapes:
        assert shape.length_m == pytest.approx(LENGTH)  # material arc length
        assert np.allclose(shape.points_m[0], 0.0)
        assert shape.node_poses(np.array([0.0, 1.0, shape.length_m])).shape == (3, 4, 4)


def test_the_robot_drives_its_path_and_the_tether_follows(run):
    # the robot end is on its prescribed path at every frame
    for t, robot, shape in zip(run.times_s, run.robot_positions_m, run.shapes):
        assert np.allclose(robot, run.path.position_m(float(t)), atol=1e-9)
        assert np.allclose(shape.points_m[-1], robot, atol=1e-6)
    moved = np.linalg.norm(run.robot_positions_m[-1] - run.robot_positions_m[0])
    assert moved > 0.25 * LENGTH
    # the tether near the robot moved with it, the part near the base (which only
    # relaxes its initial wave under EI) much less
    first, last = run.simulation.positions_m[0], run.simulation.positions_m[-1]
    near_robot = np.linalg.norm(last[-5] - first[-5])
    near_base = np.linalg.norm(last[3] - first[3])
    assert near_robot > 0.5 and near_base < 0.5 * near_robot
    # never stretched: the robot never pulls the tether taut
    assert np.abs(run.robot_pull_n).max() < 5.0


def test_dynamic_shapes_is_reproducible_from_its_seed():
    a = dynamic_shapes(LENGTH, 2, rng=np.random.default_rng(7), segments=20)
    b = dynamic_shapes(LENGTH, 2, rng=np.random.default_rng(7), segments=20)
    c = dynamic_shapes(LENGTH, 2, rng=np.random.default_rng(8), segments=20)
    assert np.array_equal(a[-1].points_m, b[-1].points_m)
    assert not np.allclose(a[-1].points_m[-1], c[-1].points_m[-1])


def test_initial_shape_is_stress_free_and_slack():
    x = initial_positions(30.0, 300)
    chords = np.linalg.norm(np.diff(x, axis=0), axis=1)
    assert np.allclose(chords, 0.1, atol=1e-12)
    assert 0.9 * 30.0 < np.linalg.norm(x[-1]) < 0.97 * 30.0


@pytest.mark.parametrize("kwargs", [{"length_m": -1.0, "frames": 3}, {"length_m": 5.0, "frames": 0}])
def test_bad_scenario_input(kwargs):
    with pytest.raises(TetherModelError):
        run_dynamic(**kwargs)


def test_cli_tether_simulate_fall(tmp_path, capsys):
    png, js = tmp_path / "fall.png", tmp_path / "fall.json"
    code = main(["-q", "tether", "simulate", "--case", "fall", "--duration", "4", "--plot", str(png), "--json", str(js)])
    assert code == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads(js.read_text())
    positions = np.array(data["positions_m"])
    assert positions.shape[1:] == (30, 3)
    assert abs(positions[-1, -1, 0]) < 0.05  # the tip came down
    assert "case fall" in capsys.readouterr().out


def test_cli_tether_simulate_pull_and_errors(tmp_path, capsys):
    assert main(["-q", "tether", "simulate", "--case", "pull", "--duration", "6", "--snapshots", "3"]) == 0
    assert "-1.02" in capsys.readouterr().out
    assert main(["-q", "tether", "simulate", "--plot", str(tmp_path / "missing" / "x.png"), "--duration", "0.1"]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert main(["tether", "simulate", "--case", "nope"]) == 2
    assert "invalid choice" in capsys.readouterr().err
