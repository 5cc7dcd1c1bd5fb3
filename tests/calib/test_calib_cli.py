"""Smoke tests of `camchain calib simulate` and `camchain calib node` (small sizes)."""

from __future__ import annotations

import json


from camchain.cli.main import main


def test_cli_simulate_writes_table_and_json(tmp_path, capsys):
    out = tmp_path / "sim"
    code = main(["-q", "calib", "simulate", "--turbidity", "0", "--views", "4", "--resolution", "320x240",
                 "--supersample", "1", "--board", "chessboard:7x5:0.03", "--dist-model", "k1k2", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "| turbidity c_G (1/m) |" in text and "truth (snell optics)" in text
    data = json.loads((out / "simulate.json").read_text())
    assert data["rows"][0]["views_used"] >= 3
    assert (out / "view_c0.png").exists() and (out / "table.md").exists()


def test_cli_simulate_rejects_bad_turbidity(capsys):
    try:
        code = main(["calib", "simulate", "--turbidity", "1,-2"])
    except SystemExit as exc:  # argparse's own error exit, if main lets it through
        code = exc.code
    assert code == 2
    assert "turbidities must be >= 0" in capsys.readouterr().err


def test_cli_node_bad_input(tmp_path, capsys):
    assert main(["calib", "node"]) == 2
    assert "--node-camera" in capsys.readouterr().err
    from camchain.camera import rpi_v2_camera
    from camchain.io.camera_yaml import save_camera_model

    cam = tmp_path / "cam.yaml"
    save_camera_model(rpi_v2_camera(in_water=False), cam)
    args = ["calib", "node", "--node-camera", str(cam), "--reference-camera", str(cam)]
    assert main([*args, "--node-images", "a.png", "b.png", "--reference-images", "c.png"]) == 2
    assert "one reference image per node image" in capsys.readouterr().err
    assert main([*args, "--node-images", str(tmp_path / "none.png"), "--reference-images", "x.png"]) == 2
    assert "cannot read image" in capsys.readouterr().err
