"""`camchain calib board`: printable boards at their stated physical size."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.boards import BoardSpec, detect_board, write_printable_board
from camchain.cli.main import main
from camchain.errors import ConfigError


@pytest.mark.parametrize("text", ["chessboard:9x6:0.02", "charuco:5x4:0.03:0.022"])
def test_printed_board_is_detectable_at_true_scale(tmp_path, text):
    board = BoardSpec.parse(text)
    printed = write_printable_board(board, str(tmp_path / "board"), dpi=150)
    png = cv2.imread(printed.paths[0], cv2.IMREAD_GRAYSCALE)
    page_w, page_h = printed.page_size_m
    assert np.allclose(png.shape, (page_h / 0.0254 * 150, page_w / 0.0254 * 150), atol=1.0)
    detection = detect_board(png, board)
    assert detection is not None and len(detection) == board.corner_count
    # corner spacing in the PNG == the square size at 150 dpi (to a pixel's rounding)
    order = np.argsort(detection.ids)
    uv, pts = detection.pixels_uv[order], detection.points_in_board[order]
    scale_px_per_m = np.linalg.norm(uv[-1] - uv[0]) / np.linalg.norm(pts[-1] - pts[0])
    assert scale_px_per_m == pytest.approx(150 / 0.0254, rel=3e-3)
    assert (tmp_path / "board.pdf").read_bytes().startswith(b"%PDF")


def test_board_cli_and_errors(tmp_path, capsys):
    assert main(["calib", "board", "--board", "chessboard:9x6:0.025", "--output", str(tmp_path / "b"), "--dpi", "100"]) == 0
    assert "250.0 x 175.0 mm" in capsys.readouterr().out
    assert main(["calib", "board", "--board", "chessboard:9x6:0.05", "--output", str(tmp_path / "c")]) == 2
    assert "does not fit" in capsys.readouterr().err
    with pytest.raises(ConfigError):
        write_printable_board(BoardSpec.parse("chessboard:9x6:0.01"), str(tmp_path / "d"), page="b5")
