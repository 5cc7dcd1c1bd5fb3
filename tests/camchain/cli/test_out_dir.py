"""`--out`: a folder holding another run is refused unless --force, the output set is
written as a whole (no mix of old and new files, no stale images), a write error keeps
the printed result and is one line, and files get the umask's mode."""

import errno
import json
import os
import shutil
import stat

import pytest

from camchain.cli.main import main

RUN = ["run", "--length", "2", "--no-progress"]


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """A small run folder (2 cameras), made once; tests copy it."""
    out = tmp_path_factory.mktemp("base") / "run"
    assert main([*RUN, "--out", str(out)]) == 0
    return out


def _copy(base_run, tmp_path):
    target = tmp_path / "run"
    shutil.copytree(base_run, target)
    return target


def _leftovers(folder):
    """Temporary folders the staged write left beside or in ``folder``."""
    return [p.name for p in [*folder.parent.iterdir(), *folder.iterdir()] if ".tmp-" in p.name or ".old-" in p.name]


def test_out_into_a_run_is_refused_unless_force(base_run, tmp_path, capsys):
    out = _copy(base_run, tmp_path)
    before = (out / "result.json").read_bytes()
    assert main([*RUN, "--seed", "7", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "already holds a run (result.json)" in err and "--force" in err
    assert (out / "result.json").read_bytes() == before
    assert main([*RUN, "--seed", "7", "--out", str(out), "--force"]) == 0
    assert json.loads((out / "result.json").read_text())["config"]["seed"] == 7
    assert not _leftovers(out)


def test_force_replaces_the_whole_set_and_keeps_other_files(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "--length", "4", "--no-progress", "--out", str(out)]) == 0
    assert len(list((out / "images").glob("node_*.png"))) == 4
    (out / "notes.txt").write_text("mine")
    assert main([*RUN, "--out", str(out), "--force"]) == 0
    # The earlier, longer run's node_002.png and node_003.png are gone with its images folder.
    assert sorted(p.name for p in (out / "images").iterdir()) == ["node_000.png", "node_001.png"]
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "dataset.json").read_text())["length_m"] == 2.0


def test_localise_never_writes_into_its_dataset(base_run, tmp_path, capsys):
    data = _copy(base_run, tmp_path)
    before = {p.name: p.read_bytes() for p in data.iterdir() if p.is_file()}
    for extra in ([], ["--force"]):
        assert main(["localise", str(data), "--out", str(data), "--no-progress", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "is the dataset folder itself" in err
    assert {p.name: p.read_bytes() for p in data.iterdir() if p.is_file()} == before


def test_localise_out_into_a_run_needs_force(base_run, tmp_path, capsys):
    data = _copy(base_run, tmp_path)
    other = tmp_path / "other"
    other.mkdir()
    (other / "result.json").write_text("{}")
    assert main(["localise", str(data), "--out", str(other), "--no-progress"]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert main(["localise", str(data), "--out", str(other), "--no-progress", "--force"]) == 0
    assert json.loads((other / "result.json").read_text())["schema"] == "camchain.result/1"


def test_ctrl_c_while_saving_leaves_the_old_run_whole(base_run, tmp_path, monkeypatch, capsys):
    out = _copy(base_run, tmp_path)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    import camchain.io.results as results

    real = results.write_json_atomic

    def interrupted(path, obj):  # dataset.json is written, then Ctrl-C before result.json
        if path.name == "result.json":
            raise KeyboardInterrupt
        real(path, obj)

    monkeypatch.setattr(results, "write_json_atomic", interrupted)
    assert main([*RUN, "--seed", "9", "--out", str(out), "--force"]) == 130
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert not _leftovers(out)


def test_a_full_disk_keeps_the_printed_result_and_is_one_line(tmp_path, monkeypatch, capsys):
    import camchain.io.results as results

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(results, "write_atomic", full)
    out = tmp_path / "run"
    assert main([*RUN, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "robot (node 2)" in captured.out  # the table came first
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "No space left on device" in err and str(out) in err
    assert not (out / "result.json").exists() and not _leftovers(out)


def test_a_folder_where_an_image_goes_is_replaced(tmp_path):
    out = tmp_path / "run"
    (out / "images" / "node_001.png").mkdir(parents=True)
    assert main([*RUN, "--out", str(out)]) == 0
    assert (out / "images" / "node_001.png").is_file()


def test_written_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        out = tmp_path / "run"
        assert main([*RUN, "--out", str(out)]) == 0
    finally:
        os.umask(old)
    modes = {str(p.relative_to(out)): stat.S_IMODE(p.stat().st_mode) for p in [out, *out.rglob("*")]}
    assert {k: m for k, m in modes.items() if m != (0o755 if (out / k).is_dir() else 0o644)} == {}
    assert {"result.json", "dataset.json", "estimate.tum", "images/node_000.png"} <= set(modes)


@pytest.mark.parametrize("argv", [
    [*RUN, "--out", ""],
    ["localise", "somewhere", "--out", ""],
    ["calib", "intrinsics", "a.png", "--board", "chessboard:9x6", "--out", ""],
    ["calib", "simulate", "--out", " "],
    ["flex", "budget", "--plot", ""],
    ["tether", "simulate", "--json", ""],
])
def test_an_empty_out_is_refused(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "must not be empty" in err


def test_a_plot_naming_a_folder_is_refused(tmp_path, capsys):
    assert main(["calib", "intrinsics", "a.png", "--board", "chessboard:9x6", "--plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a folder" in err and not (tmp_path.parent / f"{tmp_path.name}.png").exists()
