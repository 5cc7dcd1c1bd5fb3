"""`camchain design`: a tiny grid writes design.json and design.png with the chain's
power (thesis eq. 5.1) and cost beside each cell's figures; bad grid input is one line
and exit 2."""

import json

import pytest

from camchain.cli.main import main


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--designs", "ring28,ring99"], "unknown node design 'ring99'"),
        (["--designs", ""], "comma-separated list of node designs"),
        (["--designs", "ring28,,ring70"], "comma-separated list"),
        (["--designs", "ring70,ring70"], "repeated"),
        (["--resolution", "640x480,big"], "640x480"),
        (["--resolution", "640x480,8x8"], "out of range"),
        (["--spacing", "1,-0.5"], "must be > 0"),
        (["--spacing", "0.1"], "too short"),
        (["--turbidity", "0.3,nan"], "finite"),
        (["--hardware-error", "lots"], "hardware"),
    ],
)
def test_bad_grid_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(["design", *argv, "--no-progress", "--jobs", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message.lower() in err.lower(), err


def test_a_tiny_grid_writes_its_table_record_and_picture(tmp_path, capsys):
    out = tmp_path / "study"
    argv = ["design", "--designs", "ring28,ring70", "--length", "4", "--trials", "1", "--jobs", "1",
            "--no-progress", "--markdown", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "| design | spacing m |" in printed and "CRB priors" in printed
    doc = json.loads((out / "design.json").read_text())
    assert doc["schema"] == "camchain.design/1"
    assert doc["options"]["designs"] == ["ring28", "ring70"] and doc["options"]["first_shape_seed"] == 100
    assert [c["cell"]["design"] for c in doc["cells"]] == ["ring28", "ring70"]
    # Eq. 5.1 at 4 m and 1 m spacing: N = 4 nodes of (0.85 + 1.25 + 3 × 0.075) W = 9.3 W;
    # £40 a node, ring70 holds its three LEDs on £2 standoffs.
    for cell, cost in zip(doc["cells"], (160.0, 184.0)):
        assert cell["budget"]["nodes"] == 4
        assert cell["budget"]["power_w"] == pytest.approx(9.3)
        assert cell["budget"]["cost_gbp"] == pytest.approx(cost)
        (trial,) = cell["trials"]
        assert (trial["shape_seed"], trial["seed"]) == (100, 1) and not trial["failed"]
        assert cell["bound"]["median_with_priors_m"] == pytest.approx(trial["robot"]["bound_m"])
        assert cell["summary"]["robot"]["median_m"] == pytest.approx(trial["robot"]["error_m"])
    assert (out / "design.png").stat().st_size > 10_000
    # An earlier study is not replaced without --force.
    assert main(argv) == 2
    assert "already holds a design study" in capsys.readouterr().err
