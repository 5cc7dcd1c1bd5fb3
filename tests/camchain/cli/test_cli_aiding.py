"""`camchain run --aiding`: a bad sensor name is one line and exit 2; a small aided run
records its sensors and their stated σ in result.json."""

import json

from camchain.cli.main import main


def test_bad_sensor_name_is_one_line_and_exit_2(capsys):
    assert main(["run", "--aiding", "accel,gps", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown aiding sensor 'gps'" in err and "accel, depth, heading, chord" in err


def test_aided_run_records_its_sensors(capsys):
    assert main(["run", "--length", "4", "--aiding", "all", "--json", "--no-progress"]) == 0
    result = json.loads(capsys.readouterr().out)
    aiding = result["config"]["aiding"]
    assert aiding["sensors"] == ["accel", "depth", "heading", "chord"]
    assert set(aiding["sigma"]) == {"accel", "depth", "heading", "chord"}
    assert result["robot"]["error_m"] < 0.1


def test_default_run_has_no_aiding(capsys):
    assert main(["run", "--length", "3", "--json", "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["config"]["aiding"] == {"sensors": [], "sigma": {}}
