"""Smoke tests of `camchain flex ...`, run in-process."""

from __future__ import annotations

import json
import math

import pytest

from camchain.cli.flex_cmd import parse_angle
from camchain.cli.main import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["-q", "flex", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_forward_prints_the_hand_check(capsys, tmp_path):
    plot = tmp_path / "forward.png"
    code, out, _ = run(capsys, "forward", "--sensor-length", str(2 * math.pi), "--angles=0,pi/2,pi/2,-pi",
                       "--junction", "chord", "--plot", str(plot))
    assert code == 0
    assert "x = 9.6569 m" in out and "y = 14.2832 m" in out
    assert plot.read_bytes()[:8] == PNG_MAGIC


def test_forward_json_and_degrees(capsys):
    code, out, _ = run(capsys, "forward", "--angles", "10,20,30", "--degrees", "--separation", "0.04463",
                       "--method", "4", "--lead-in", "0.072", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["method"] == 4 and data["layout"]["n_sensors"] == 3
    assert data["joints_m"][-1] == pytest.approx(data["end_m"])


def test_montecarlo_json_has_the_issue_keys(capsys, tmp_path):
    plot = tmp_path / "mc.png"
    code, out, _ = run(capsys, "montecarlo", "--sensors", "50", "--sensor-length", "0.05537", "--sigma-deg", "3.1",
                       "--noise", "uniform", "--separation", "0.01", "--method", "2", "--iterations", "3000",
                       "--seed", "4", "--json", "--plot", str(plot))
    assert code == 0
    data = json.loads(out)
    for key in ("x_mean_error_m", "x_mean_abs_error_m", "x_std_m", "y_mean_error_m", "y_mean_abs_error_m",
                "y_std_m", "iterations", "seconds"):
        assert key in data
    assert data["iterations"] == 3000 and data["noise"] == "uniform"
    assert data["y_mean_error_m"] < 0 < data["x_std_m"]  # a noisy straight chain always comes up short
    assert plot.read_bytes()[:8] == PNG_MAGIC


def test_montecarlo_table_and_seed(capsys):
    args = ("montecarlo", "--sensors", "20", "--iterations", "500", "--seed", "9")
    code, out1, _ = run(capsys, *args)
    assert code == 0 and "x (across)" in out1 and "500 iterations" in out1
    _, out2, _ = run(capsys, *args)
    assert out1.splitlines()[:5] == out2.splitlines()[:5]  # same seed, same figures


def test_precision_finds_about_0_02_degrees(capsys, tmp_path):
    plot = tmp_path / "precision.png"
    code, out, _ = run(capsys, "precision", "--iterations", "1500", "--sweep-deg", "0.01,0.1", "--json",
                       "--plot", str(plot))
    assert code == 0
    data = json.loads(out)
    assert data["required_sigma_deg"] == pytest.approx(0.0193, abs=0.0005)
    assert data["check"]["x_std_m"] == pytest.approx(0.1, rel=0.1)
    assert [row["sigma_deg"] for row in data["sweep"]] == [0.01, 0.1]
    assert plot.read_bytes()[:8] == PNG_MAGIC


def test_gamma_table_and_json(capsys, tmp_path):
    plot = tmp_path / "gamma.png"
    code, out, _ = run(capsys, "gamma", "--plot", str(plot))
    assert code == 0 and "(4.463, -4.463) cm" in out and "1.000" in out
    assert plot.read_bytes()[:8] == PNG_MAGIC
    code, out, _ = run(capsys, "gamma", "--steps", "3", "--json")
    data = json.loads(out)
    assert data["spiral"]["gamma_deg"] == [0.0, 0.5, 1.0] and data["spiral"]["n_points"] == 600


def test_budget_table_and_json(capsys, tmp_path):
    plot = tmp_path / "budget.png"
    code, out, _ = run(capsys, "budget", "--plot", str(plot))
    assert code == 0 and "camera nodes" in out and "69.750" in out and "2.580" in out
    assert plot.read_bytes()[:8] == PNG_MAGIC
    code, out, _ = run(capsys, "budget", "--intervals", "0.2", "--dimensions", "2", "--json")
    data = json.loads(out)
    assert data["flex"][0]["sensors"] == 300 and data["flex"][0]["cost_gbp"] == pytest.approx(2553.0)


@pytest.mark.parametrize(
    "argv, message",
    [
        (("forward", "--angles", ""), "no sensor angles"),
        (("forward", "--angles", "1,2", "--sensor-length", "-0.05"), "sensor length"),
        (("forward", "--angles", "1,2", "--separation", "-0.01"), "separation"),
        (("forward", "--angles", "1,2", "--method", "5"), "unknown separation method"),
        (("forward", "--angles", "1,foo"), "not an angle"),
        (("montecarlo", "--sigma-deg", "-1", "--iterations", "10"), "sigma"),
        (("montecarlo", "--noise", "pink", "--iterations", "10"), "noise model"),
        (("gamma", "--separation", "-1"), "separation"),
        (("budget", "--sensor-type", "fbg"), "sensor type"),
        (("precision", "--sweep-deg", "0,1"), "sweep"),
    ],
)
def test_bad_input_is_a_one_line_error_and_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("camchain: error:") and message in lines[0]


def test_argparse_errors_exit_2(capsys):
    assert main(["flex", "montecarlo", "--iterations", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--iterations" in err


def test_angle_expressions():
    assert parse_angle("-pi/2") == pytest.approx(-math.pi / 2)
    assert parse_angle("3*pi/4") == pytest.approx(0.75 * math.pi)
    assert parse_angle("1.5e-1") == pytest.approx(0.15)


def test_compare_on_a_scenario(capsys, tmp_path):
    plot = tmp_path / "compare.png"
    code, out, _ = run(capsys, "compare", "--scenario", "arc", "--length", "10", "--method", "1", "--sigma-deg", "0",
                       "--json", "--plot", str(plot))
    assert code == 0
    data = json.loads(out)
    assert data["method"] == 1 and data["layout"]["n_sensors"] == 99
    assert data["error_world_norm_m"] < 0.1  # the arc method follows an arc, without noise
    assert plot.read_bytes()[:8] == PNG_MAGIC
    code, out, _ = run(capsys, "compare", "--scenario", "straight", "--length", "5", "--trials", "5")
    assert code == 0 and "5 noise draws" in out
    code, _, err = run(capsys, "compare", "--scenario", "loop")
    assert code == 2 and "unknown scenario" in err
