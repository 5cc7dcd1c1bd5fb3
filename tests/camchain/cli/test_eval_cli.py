"""`camchain eval`: a tiny sweep writes eval.json and eval.png whose records reproduce
alone with `camchain run`; bad input is one line and exit 2."""

import json

import pytest

from camchain.cli.main import main
from render import run_closed_loop


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--trials", "0"], "--trials"),
        (["--hardware-error", "lots"], "hardware"),
        (["--scenario", "dynamic"], "invalid choice"),
        (["--jobs", "0"], "--jobs"),
        (["--target", "accel"], "needs --aiding accel"),
        (["--target", "cameras", "--aiding", "depth"], "no --aiding"),
        (["--target", "everything"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(["eval", *argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message.lower() in err.lower()


def test_a_small_sweep_writes_its_record_and_picture(tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["eval", "--trials", "2", "--length", "4", "--jobs", "1", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "mean NEES" in printed and "RMS / bound" in printed
    doc = json.loads((out / "eval.json").read_text())
    assert doc["schema"] == "camchain.eval/1"
    assert [t["shape_seed"] for t in doc["trials"]] == [100, 101]
    assert [t["seed"] for t in doc["trials"]] == [1, 2]
    assert (out / "eval.png").stat().st_size > 10_000
    # A trial is reproducible alone, with the seeds its record names.
    first = doc["trials"][0]
    alone = run_closed_loop(scenario="random", shape_seed=100, seed=1, length_m=4.0, progress=False)
    assert first["robot"]["error_m"] == pytest.approx(alone.result["robot"]["error_m"], rel=1e-9)
    assert first["robot"]["bound_m"] == pytest.approx(alone.result["bound"]["robot_with_priors_m"], rel=1e-9)
    # An earlier evaluation is not replaced without --force.
    assert main(argv) == 2
    assert "already holds an evaluation" in capsys.readouterr().err


def test_a_target_is_judged_and_recorded_but_not_met_off_its_conditions(tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["eval", "--trials", "1", "--length", "4", "--jobs", "1", "--no-progress", "--hardware-error", "default",
            "--target", "cameras", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "| ≤ 0.30 m, cameras only, c = 0.3 |" in printed
    target = json.loads((out / "eval.json").read_text())["target"]
    assert target["target"] == "cameras" and target["met"] is False
    assert target["conditions_missing"] == ["1 trials < 20", "4 m, not 30 m"]


def test_sheath_spans_reach_the_localiser_and_the_record(tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["eval", "--trials", "1", "--length", "6", "--first-shape-seed", "3", "--jobs", "1", "--no-progress",
            "--sheath-spans", "--out", str(out)]
    assert main(argv) == 0
    doc = json.loads((out / "eval.json").read_text())
    assert doc["options"]["sheath_spans"] is True
    alone = run_closed_loop(scenario="random", shape_seed=3, seed=1, length_m=6.0, progress=False, sheath_spans=True)
    assert alone.result["config"]["sheath_spans"] is True
    assert doc["trials"][0]["robot"]["error_m"] == pytest.approx(alone.result["robot"]["error_m"], rel=1e-9)
    plain = run_closed_loop(scenario="random", shape_seed=3, seed=1, length_m=6.0, progress=False)
    assert plain.result["config"]["sheath_spans"] is False
    # the spans were fitted (whether a fit succeeds on this shape's few dim pixels is the
    # fit's business: tests/camchain/vision/test_sheath_span.py), and only when asked for
    assert "sheath_spans" in alone.result["timings_s"] and "sheath_spans" not in plain.result["timings_s"]
