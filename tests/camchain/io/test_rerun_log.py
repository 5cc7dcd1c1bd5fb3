"""camchain.io.rerun_log: a recording read back with rerun's own reader holds every frame
on the frame timeline, the poses, frusta, ellipsoids, images, detections and scalars."""

import numpy as np
import pytest

from camchain.errors import ConfigError
from camchain.io.rerun_log import rerun_recording
from camchain.io.scene import covariance_ellipsoid
from helpers import fake_scene_frame, hide_module, record_fake_frames, rrd_rows


def test_a_recording_reads_back_frame_by_frame(tmp_path):
    path = tmp_path / "run.rrd"
    frames = record_fake_frames(rerun_recording, path, 2)
    rows = rrd_rows(path)
    assert [f for f, _ in rows["/robot/error_m"]] == [0, 1]
    assert [d["Scalars:scalars"][0] for _, d in rows["/robot/error_m"]] == pytest.approx([0.1, 1.1])
    node = rows["/world/nodes/node_002"][1][1]
    assert node["Transform3D:translation"][0] == pytest.approx([2.0, 0.0, 0.0])
    pinhole = next(d for _, d in rows["/world/nodes/node_001/camera/image"] if "Pinhole:image_from_camera" in d)
    k = np.array(pinhole["Pinhole:image_from_camera"][0]).reshape(3, 3).T  # stored column-major
    assert np.allclose(k, frames[0].chain.camera.K, rtol=1e-6)
    images = [d for _, d in rows["/world/nodes/node_001/camera/image"] if "EncodedImage:blob" in d]
    assert len(images) == 2 and bytes(images[0]["EncodedImage:blob"][0][:4]) == b"\x89PNG"
    detections = rows["/world/nodes/node_001/camera/image/detections"][0][1]
    assert detections["Points2D:positions"] == [[10.0, 12.0], [30.0, 20.0]]
    triplets = rows["/world/nodes/node_001/camera/image/triplets"][0][1]
    assert triplets["LineStrips2D:labels"] == ["node 2"] and len(triplets["LineStrips2D:strips"][0]) == 4
    ellipsoids = rows["/world/covariance"][0][1]
    half, _ = covariance_ellipsoid(frames[0].position_cov_world[2])
    assert ellipsoids["Ellipsoids3D:half_sizes"][2] == pytest.approx(half, rel=1e-6)
    assert "rejected: occluded" in rows["/links"][0][1]["TextDocument:text"][0]
    assert "/world/truth/tether" in rows and "/world/links/unused" in rows


def test_a_failed_recording_leaves_no_file(tmp_path):
    path = tmp_path / "run.rrd"
    with pytest.raises(RuntimeError), rerun_recording(path) as log:
        log.log(fake_scene_frame())
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_without_rerun_the_message_says_how_to_install(monkeypatch, tmp_path):
    hide_module(monkeypatch, "rerun")
    with pytest.raises(ConfigError, match=r"pip install 'camchain\[viz\]'"):
        with rerun_recording(tmp_path / "x.rrd"):
            pass


def test_a_capture_time_gets_its_own_timeline(tmp_path):
    import dataclasses

    from rerun.chunk import RrdReader

    path = tmp_path / "timed.rrd"
    with rerun_recording(path) as log:
        for i in range(2):
            log.log(dataclasses.replace(fake_scene_frame(i), capture_time_s=10.0 + 0.5 * i))
    chunk = next(c for c in RrdReader(str(path)).store().stream().to_chunks() if c.entity_path == "/robot/error_m")
    assert "capture_time" in chunk.timeline_names
    times = chunk.to_record_batch().column("capture_time").cast("int64").to_pylist()
    assert times == [10_000_000_000, 10_500_000_000]  # durations, ns


def test_a_node_lost_in_a_later_frame_is_cleared(tmp_path):
    import dataclasses

    path = tmp_path / "lost.rrd"
    first = fake_scene_frame(0)
    lost = fake_scene_frame(1)
    lost = dataclasses.replace(lost, world_from_node={k: v for k, v in lost.world_from_node.items() if k != 3})
    with rerun_recording(path) as log:
        log.log(first)
        log.log(lost)
    rows = rrd_rows(path)
    node = rows["/world/nodes/node_003"]
    assert [f for f, d in node if "Transform3D:translation" in d] == [0]
    assert [f for f, d in node if "Clear:is_recursive" in d] == [1]
    assert [f for f, d in rows["/world/nodes/node_003/leds"] if "Clear:is_recursive" in d] == [1]
