"""A rendered sequence through the streaming smoother: `camchain run --scenario dynamic
--frames N` scores the snapshot, filtered and smoothed estimates; its output folder is a
sequence dataset, and `camchain localise` of it smooths the same frames to the same
trajectory."""

from __future__ import annotations

import json

import numpy as np

from camchain.cli.main import main
from camchain.io.dataset import load_dataset


def test_a_dynamic_run_is_smoothed_and_its_sequence_dataset_localises_the_same(tmp_path):
    run, again = tmp_path / "run", tmp_path / "again"
    assert main(["run", "--scenario", "dynamic", "--length", "6", "--frames", "3", "--out", str(run),
                 "--hardware-error", "default", "--no-progress"]) == 0
    result = json.loads((run / "result.json").read_text())
    stream = result["stream"]
    assert [e["epoch"] for e in stream["epochs"]] == [0, 1, 2]
    for epoch in stream["epochs"]:
        for name in ("snapshot", "filtered", "smoothed"):
            assert set(epoch[name]) == {"error_m", "sigma_m", "nees", "verdict"}
        if epoch["smoothed"]["error_m"] is not None:  # a number with its σ, or honestly lost
            assert np.isfinite(epoch["smoothed"]["sigma_m"])
    assert sum(e["smoothed"]["error_m"] is not None for e in stream["epochs"]) >= 2
    # the last epoch's filtered estimate is its smoothed one (nothing came after it)
    assert stream["epochs"][-1]["filtered"]["error_m"] == stream["epochs"][-1]["smoothed"]["error_m"]
    assert set(stream["robot_rms_m"]) == {"snapshot", "filtered", "smoothed"}
    mounts = stream["mounts"]["per_camera"]  # every camera's mount is self-calibrated, with its σ
    assert len(mounts) >= 3 and all(m["sigma_deg"] > 0 for m in mounts)
    data = load_dataset(run)
    assert len(data.sequence) == 3 and [len(s) for s in data.sequence] == [len(data.frames)] * 3
    times = [{f.timestamp_s for f in s} for s in data.sequence]
    assert all(len(t) == 1 for t in times) and sorted(t.pop() for t in times) == [e["time_s"] for e in stream["epochs"]]
    assert main(["localise", str(run), "--out", str(again), "--no-progress"]) == 0
    replay = json.loads((again / "result.json").read_text())["stream"]
    tum = (again / "robot_smoothed.tum").read_text().splitlines()
    assert len(tum) == 1 + sum(e["robot_t_m"] is not None for e in replay["epochs"])
    # the same lossless frames and stated σ: the same smoothed robot, to a millimetre
    for ran, replayed in zip(stream["epochs"], replay["epochs"]):
        assert (ran["smoothed"]["error_m"] is None) == (replayed["robot_t_m"] is None)
        if ran["smoothed"]["sigma_m"] is not None:
            assert abs(replayed["robot_sigma_m"] - ran["smoothed"]["sigma_m"]) < 1e-3
    truth = result["nodes"][-1]["truth"]["t_m"]  # the last frame's robot
    if replay["epochs"][-1]["robot_t_m"] is not None:
        err = np.linalg.norm(np.subtract(replay["epochs"][-1]["robot_t_m"], truth))
        assert abs(err - stream["epochs"][-1]["smoothed"]["error_m"]) < 1e-3


def test_an_epoch_whose_sigma_is_unknown_is_recorded_without_nan():
    # The epochs before a smoother restart keep their poses but not their σ (NaN): the
    # record says so with None (JSON has no NaN; a NaN crashed `camchain run --out`).
    from camchain import ChainTruth, StreamEstimate
    from render.smoothing import _robot

    pose = np.eye(4)
    truth = ChainTruth(world_from_node=np.array([np.eye(4), np.eye(4)]), arc_lengths_m=np.array([0.0, 1.0]))
    est = StreamEstimate(0, 0.0, {1: pose}, {1: np.full((6, 6), np.nan)})
    record = _robot(est, truth, 1)
    assert record["sigma_m"] is None and record["nees"] is None and record["error_m"] == 0.0
    json.dumps(record, allow_nan=False)
    est.covariance[1] = np.eye(6) * 1e-4
    assert _robot(est, truth, 1)["verdict"] == "ok"
