"""camchain.io.mcap_log: an MCAP file read back with the mcap reader holds Foxglove's
standard messages, one per topic per frame, with the poses as logged."""

import numpy as np
import pytest

from camchain.errors import ConfigError
from camchain.io.mcap_log import mcap_recording
from camchain.io.scene import covariance_ellipsoid
from helpers import hide_module, mcap_messages, record_fake_frames


def test_an_mcap_file_reads_back_with_standard_schemas(tmp_path):
    path = tmp_path / "run.mcap"
    frames = record_fake_frames(mcap_recording, path, 3)
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert schemas["/tf"] == "foxglove.FrameTransforms" and schemas["/robot/pose"] == "foxglove.PoseInFrame"
    assert schemas["/nodes/poses"] == "foxglove.PosesInFrame" and schemas["/truth/tether"] == "foxglove.SceneUpdate"
    assert schemas["/camera/node_001/image"] == "foxglove.CompressedImage"
    messages = mcap_messages(path)
    cameras = len(frames[0].views)
    assert sum(len(v) for k, v in messages.items() if k.startswith("/camera/")) == 3 * 3 * cameras
    assert all(len(messages[t]) == 3 for t in ("/tf", "/nodes/poses", "/robot/pose", "/estimate/scene"))
    log_time, pose = messages["/robot/pose"][2]
    assert log_time == 2_000_000_000 and pose.frame_id == "world"
    assert [pose.pose.position.x, pose.pose.position.y, pose.pose.position.z] == pytest.approx([3.0, 0.0, 0.0])
    tf = {t.child_frame_id: t for t in messages["/tf"][0][1].transforms}
    assert tf["node_001_camera"].parent_frame_id == "node_001" and "truth_003" in tf
    image = messages["/camera/node_000/image"][0][1]
    assert image.format == "png" and image.data[:4] == b"\x89PNG" and image.frame_id == "node_000_camera"
    scene = messages["/estimate/scene"][0][1]
    ellipsoid = next(e for e in scene.entities if e.id == "node_002").spheres[0]
    half, _ = covariance_ellipsoid(frames[0].position_cov_world[2])
    assert [ellipsoid.size.x, ellipsoid.size.y, ellipsoid.size.z] == pytest.approx(2 * half)
    unused = next(e for e in scene.entities if e.id == "link_0_2")
    assert {kv.key: kv.value for kv in unused.metadata} == {"used": "false", "reason": "rejected: occluded"}
    assert [m["error_m"] for _, m in messages["/robot/accuracy"]] == pytest.approx([0.1, 1.1, 2.1])
    links = messages["/links"][0][1]["links"]
    assert len(links) == len(frames[0].result["links"]) and links[-1]["reason"] == "rejected: occluded"
    annotations = messages["/camera/node_001/annotations"][0][1]
    assert len(annotations.points[0].points) == 2 and annotations.texts[0].text == "node 2"
    assert np.isclose(annotations.points[1].points[2].y, 30.0)


def test_without_foxglove_the_message_says_how_to_install(monkeypatch, tmp_path):
    hide_module(monkeypatch, "foxglove")
    with pytest.raises(ConfigError, match=r"foxglove-sdk.*pip install 'camchain\[viz\]'"):
        with mcap_recording(tmp_path / "x.mcap"):
            pass
    assert list(tmp_path.iterdir()) == []


def test_frames_are_stamped_with_their_capture_time(tmp_path):
    import dataclasses

    from helpers import fake_scene_frame

    path = tmp_path / "timed.mcap"
    with mcap_recording(path) as log:
        log.log(dataclasses.replace(fake_scene_frame(0), capture_time_s=12.25))
    log_time, pose = mcap_messages(path)["/robot/pose"][0]
    assert log_time == 12_250_000_000 and (pose.timestamp.seconds, pose.timestamp.nanos) == (12, 250_000_000)
