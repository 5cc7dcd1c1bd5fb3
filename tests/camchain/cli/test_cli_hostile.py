"""A hostile run of the CLI: each bad value is one line on stderr and exit 2 (no
traceback), sizes beyond the stated limits are refused, and a closed or full stdout
ends the command quietly."""

import argparse
import logging
import subprocess
import sys
from pathlib import Path

import pytest

from camchain.cli.main import main

DATA = Path("/work/shared/data/chessboard-9x6")
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="real chessboard images not available")


def _one_line_exit_2(argv, capsys, *needles):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize("argv", [
    ["run", "--seed", "-1", "--no-progress"],
    ["flex", "montecarlo", "--seed", "-1"],
    ["flex", "compare", "--seed", "-1"],
    ["tether", "simulate", "--seed", "-1"],
    ["calib", "simulate", "--seed", "-1"],
    ["calib", "node", "--simulate", "--seed", "-1"],
    ["calib", "node", "--simulate", "--node-id", "-3"],
])
def test_negative_seeds_are_refused(argv, capsys):
    _one_line_exit_2(argv, capsys, "must be >= 0")


@pytest.mark.parametrize("argv, needle", [
    (["run", "--length", "1e300"], "limit of 2000 m"),
    (["run", "--length", "1e6"], "limit of 2000 m"),
    (["run", "--length", "1000", "--spacing", "0.3"], "is 3335 nodes; the limit is 1000"),
    (["run", "--length", "900", "--resolution", "8192x8192"], "the limit is 8 GiB"),
    (["run", "--frames", "100000"], "must be in 1..1000"),
    (["flex", "montecarlo", "--sensors", "100000000"], "must be in 1..100000"),
    (["flex", "montecarlo", "--iterations", "1000000000"], "must be in 1..100000000"),
    (["flex", "montecarlo", "--iterations", "100000000", "--sensors", "5000"], "the limit is 1e+11"),
    (["flex", "precision", "--sensors", "50000"], "must be in 1..2000"),
    (["flex", "compare", "--length", "1e9"], "--length must be in"),
    (["calib", "board", "--board", "chessboard:9x6:0.02", "--output", "b", "--dpi", "100000"], "50..1200"),
    (["tether", "simulate", "--segments", "100000000"], "must be in 1..10000"),
])
def test_sizes_beyond_the_limits_are_refused(argv, needle, capsys):
    _one_line_exit_2([*argv, "--no-progress"] if argv[0] == "run" else argv, capsys, needle)


def test_a_big_allowed_run_logs_its_estimate(caplog):
    from camchain.cli.run_cmd import check_run_size

    args = argparse.Namespace(length=600.0, spacing=1.0, resolution=(1920, 1080), camera=None)
    with caplog.at_level(logging.INFO, logger="camchain.cli.run_cmd"):
        check_run_size(args, frames=1)
    assert "a big run: 601 nodes x 1 frames at 1920x1080, about 3.5 GiB of frames" in caplog.text


def test_a_binary_node_spec_is_one_line(tmp_path, capsys):
    spec = tmp_path / "node.yaml"
    spec.write_bytes(bytes(range(256)) * 4)
    _one_line_exit_2(["run", "--length", "3", "--node-spec", f"1={spec}", "--no-progress"], capsys,
                     "not a UTF-8 text file", str(spec))


def test_a_camera_file_with_a_huge_image_is_refused(tmp_path, capsys):
    camera = tmp_path / "camera_info.yaml"
    camera.write_text(
        "image_width: 100000\nimage_height: 100000\ncamera_name: big\n"
        "camera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}\n"
        "distortion_model: plumb_bob\ndistortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}\n"
    )
    _one_line_exit_2(["run", "--camera", str(camera), "--no-progress"], capsys, "1..16384 px per side")


def test_plot_with_an_unknown_file_type_is_refused(capsys):
    _one_line_exit_2(["calib", "intrinsics", "a.png", "--board", "chessboard:9x6", "--plot", "x.xyz"], capsys,
                     "ending in .png")


def test_calib_node_simulate_uses_the_node_id(capsys):
    from camchain.spec import default_node_spec

    assert main(["calib", "node", "--simulate", "--node-id", "3", "--shots", "4"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith(f"node 3 ({default_node_spec(3).code_letters}):")
    assert default_node_spec(3).code_letters != default_node_spec(0).code_letters


@needs_data
def test_a_board_spec_smaller_than_the_board_is_refused(capsys):
    images = sorted(str(p) for p in DATA.glob("left*.jpg"))
    # 8x6 inside the 9x6 board is found in two images; the calibration was fx 588 (truth ~ 519).
    err = _one_line_exit_2(["calib", "intrinsics", *images, "--board", "chessboard:8x6"], capsys,
                           "a larger board than chessboard:8x6", "check --board")
    assert "left06.jpg: a larger board" in err and "left14.jpg: a larger board" in err


@needs_data
def test_the_same_image_three_times_is_refused(capsys):
    image = str(DATA / "left01.jpg")
    _one_line_exit_2(["calib", "intrinsics", image, image, image, "--board", "chessboard:9x6"], capsys,
                     "the same image is given more than once")


@needs_data
def test_a_sub_grid_is_never_flagged_on_the_true_board():
    from calib.boards import BoardSpec, detect_board, larger_board_side
    import cv2

    board = BoardSpec.parse("chessboard:9x6")
    for path in sorted(DATA.parent.glob("chessboard-9x6*/*.jpg")):
        image = cv2.imread(str(path))
        detection = detect_board(image, board)
        if detection is not None:
            assert larger_board_side(image, detection, board) is None, path.name


@needs_data
def test_an_implausible_fit_is_exit_2(tmp_path, capsys):
    # Two views cannot hold the five-term model (auto would take k1k2 for so few).
    images = [str(DATA / f"left0{k}.jpg") for k in (1, 2)]
    err = _one_line_exit_2(["calib", "intrinsics", *images, "--board", "chessboard:9x6", "--dist-model", "k1k2p1p2k3",
                            "--out", str(tmp_path / "c")],
                           capsys, "implausible calibration, nothing saved")
    assert "fx" in err and not (tmp_path / "c" / "camera_opencv.yaml").exists()


class _ClosedPipe:
    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")


def test_a_closed_stdout_ends_quietly(monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    assert main(["flex", "budget", "--json"]) == 1
    assert capsys.readouterr().err == ""


def test_a_closed_pipe_in_a_shell_gives_no_traceback():
    proc = subprocess.Popen([sys.executable, "-m", "camchain", "flex", "budget", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # `| true`: the reader is gone before the command writes
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in err and "Exception ignored" not in err and "BrokenPipe" not in err


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
def test_a_full_stdout_is_one_line_and_exit_2():
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "camchain", "flex", "budget"], stdout=full,
                              stderr=subprocess.PIPE, timeout=60)
    err = proc.stderr.decode().strip()
    assert proc.returncode == 2 and len(err.splitlines()) == 1 and "No space left on device" in err
