"""`camchain run/localise --rerun FILE.rrd --mcap FILE.mcap`: a small simulated run's
recordings read back and agree with its result.json; bad paths and a missing extra are
one line and exit 2."""

import json

import pytest

from camchain.cli.main import main
from helpers import hide_module, mcap_messages, rrd_rows


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rec")
    # The dynamic scenario: the tether moves between the two frames, which carry its clock.
    argv = ["run", "--scenario", "dynamic", "--length", "4", "--resolution", "320x240", "--frames", "2", "--seed", "3",
            "--no-progress",
            "--out", str(folder / "out"), "--rerun", str(folder / "run.rrd"), "--mcap", str(folder / "run.mcap")]
    assert main(argv) == 0
    return folder, json.loads((folder / "out" / "result.json").read_text())


def test_run_recordings_agree_with_result_json(recorded):
    folder, result = recorded
    rows = rrd_rows(folder / "run.rrd")
    errors = [d["Scalars:scalars"][0] for _, d in rows["/robot/error_m"]]
    assert errors == pytest.approx([f["robot"]["error_m"] for f in result["frames"]], rel=1e-9)
    assert [f for f, _ in rows["/world/truth/tether"]] == [0, 1]
    from rerun.chunk import RrdReader

    times = [t for c in RrdReader(str(folder / "run.rrd")).store().stream().to_chunks()
             if c.entity_path == "/robot/sigma_m" for t in c.to_record_batch().column("capture_time").cast("int64").to_pylist()]
    assert len(times) == 2 and times[0] == 0 and times[1] > 1e9  # ns: the frames are seconds apart
    robot = result["robot"]
    assert rows[f"/world/nodes/node_{robot['id']:03d}"][-1][1]["Transform3D:translation"][0] == pytest.approx(
        robot["estimate_m"], rel=1e-6)
    messages = mcap_messages(folder / "run.mcap")
    assert len(messages["/robot/pose"]) == 2 and len(messages["/camera/node_000/image"]) == 2
    assert [t for t, _ in messages["/robot/pose"]] == times  # stamped with the same clock
    position = messages["/robot/pose"][-1][1].pose.position
    assert [position.x, position.y, position.z] == pytest.approx(robot["estimate_m"], rel=1e-9)
    placed = [n for n in result["nodes"] if n["estimate"] is not None]
    poses = messages["/nodes/poses"][-1][1].poses
    assert len(poses) == len(placed)
    q = poses[-1].orientation
    w, x, y, z = placed[-1]["estimate"]["quat_wxyz"]
    assert abs(abs(q.w * w + q.x * x + q.y * y + q.z * z) - 1.0) < 1e-9  # the same rotation


def test_localise_records_its_one_frame_without_truth(recorded, tmp_path, capsys):
    folder, _ = recorded
    out = tmp_path / "loc"
    assert main(["localise", str(folder / "out"), "--no-progress", "--out", str(out),
                 "--mcap", str(tmp_path / "loc.mcap"), "--rerun", str(tmp_path / "loc.rrd")]) == 0
    assert "wrote" in capsys.readouterr().out
    result = json.loads((out / "result.json").read_text())
    messages = mcap_messages(tmp_path / "loc.mcap")
    assert "/truth/tether" not in messages and len(messages["/robot/pose"]) == 1
    position = messages["/robot/pose"][0][1].pose.position
    assert [position.x, position.y, position.z] == pytest.approx(result["robot"]["estimate_m"], rel=1e-9)
    assert "/world/truth/tether" not in rrd_rows(tmp_path / "loc.rrd")


@pytest.mark.parametrize("option, name, message", [
    ("--rerun", "run.txt", "ending in .rrd"),
    ("--mcap", "no_such_dir/run.mcap", "does not exist"),
    ("--mcap", ".", "is a folder"),
])
def test_bad_recording_paths_are_one_line_and_exit_2(option, name, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--length", "3", "--no-progress", option, name]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_a_missing_extra_fails_before_the_run(monkeypatch, tmp_path, capsys):
    hide_module(monkeypatch, "rerun")
    assert main(["run", "--length", "3", "--no-progress", "--rerun", str(tmp_path / "r.rrd")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'camchain[viz]'" in err
    assert list(tmp_path.iterdir()) == []
