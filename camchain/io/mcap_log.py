"""A run as an MCAP file of Foxglove's standard messages (``camchain run --mcap``), for
Foxglove and the ROS 2 tools that read MCAP; no ROS installation is needed.

Topics (protobuf, schemas ``foxglove.*``; the world frame is ``world``, z up, metres):

- ``/tf`` `FrameTransforms`: world → node_NNN (estimate), node_NNN → node_NNN_camera
  (the mount, optical frame: x right, y down, z forward), world → truth_NNN (simulated)
- ``/nodes/poses`` `PosesInFrame` (every placed node), ``/robot/pose`` `PoseInFrame`
- ``/truth/tether`` `SceneUpdate`: the true tether as a line (simulated runs only)
- ``/estimate/scene`` `SceneUpdate`: the 2-σ covariance ellipsoids, the LEDs, the links
  used (green) and unused (red, with the localiser's reason in the entity's metadata)
- ``/camera/node_NNN/image`` `CompressedImage` (PNG), ``.../calibration``
  `CameraCalibration` (plumb_bob), ``.../annotations`` `ImageAnnotations` (LED
  centroids, identified triplets)
- ``/robot/accuracy`` JSON ``{frame, error_m, sigma_m, nees, status}`` for plots;
  ``/links`` JSON: every candidate link, used or not, with the localiser's reason

Frame k is stamped with its capture time when known, else k seconds.
foxglove-sdk is the optional extra ``camchain[viz]``, imported only here.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from camchain.errors import require_extra
from camchain.io.files import staged_file
from camchain.io.scene import (
    COLOURS,
    CameraView,
    SceneFrame,
    covariance_ellipsoid,
    encode_png,
    leds_in_world,
    link_segments,
    node_name,
    quat_xyzw,
)

WORLD = "world"
LINKS_SCHEMA = {
    "type": "object",
    "properties": {"frame": {"type": "integer"}, "links": {"type": "array", "items": {
        "type": "object", "properties": {"from": {"type": "integer"}, "to": {"type": "integer"},
                                         "used": {"type": "boolean"}, "leds_detected": {"type": "integer"},
                                         "reason": {"type": "string"}}}}},
}
ACCURACY_SCHEMA = {
    "type": "object",
    "properties": {"frame": {"type": "integer"}, "error_m": {"type": ["number", "null"]},
                   "sigma_m": {"type": ["number", "null"]}, "nees": {"type": ["number", "null"]},
                   "status": {"type": "string"}},
}


def import_foxglove() -> Any:
    """The foxglove module; a `ConfigError` with the install hint when it is absent."""
    return require_extra("foxglove", what="--mcap (a Foxglove MCAP recording)", extra="viz", package="foxglove-sdk")


def _stamp_ns(frame: SceneFrame) -> int:
    return int(round((frame.capture_time_s if frame.capture_time_s is not None else float(frame.index)) * 1e9))


class McapLog:
    """Logs `SceneFrame`s as Foxglove messages into one MCAP writer."""

    def __init__(self, fox: Any, context: Any) -> None:
        self._fox = fox
        self._m = fox.messages
        self._context = context
        self._channels: dict[str, Any] = {}

    def _channel(self, topic: str, kind: str) -> Any:
        """The channel of ``topic`` (created on first use): ``kind`` names a
        foxglove.channels class, or "json" for a record of ours (its schema by topic)."""
        if topic not in self._channels:
            if kind == "json":
                schema = ACCURACY_SCHEMA if topic == "/robot/accuracy" else LINKS_SCHEMA
                self._channels[topic] = self._fox.Channel(topic, schema=schema, message_encoding="json",
                                                          context=self._context)
            else:
                self._channels[topic] = getattr(self._fox.channels, kind)(topic, context=self._context)
        return self._channels[topic]

    def _translation_rotation(self, matrix: np.ndarray) -> tuple[Any, Any]:
        m = self._m
        x, y, z, w = quat_xyzw(matrix[:3, :3])
        t = matrix[:3, 3]
        return m.Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])), m.Quaternion(x=x, y=y, z=z, w=w)

    def _pose(self, matrix: np.ndarray) -> Any:
        position, orientation = self._translation_rotation(matrix)
        return self._m.Pose(position=position, orientation=orientation)

    def _colour(self, key: str, alpha: float = 1.0) -> Any:
        r, g, b = COLOURS[key]
        return self._m.Color(r=r / 255, g=g / 255, b=b / 255, a=alpha)

    def log(self, frame: SceneFrame) -> None:
        """Everything the frame shows, stamped with its time."""
        ns = _stamp_ns(frame)
        stamp = self._m.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)
        self._log_transforms(frame, stamp, ns)
        self._log_poses(frame, stamp, ns)
        self._log_scene(frame, stamp, ns)
        for view in frame.views:
            self._log_view(frame, view, stamp, ns)
        robot = frame.robot
        self._channel("/robot/accuracy", "json").log(
            {"frame": int(frame.index), "error_m": robot.get("error_m"), "sigma_m": robot.get("sigma_m"),
             "nees": robot.get("nees") if robot.get("nees") is None or np.isfinite(robot["nees"]) else None,
             "status": str(robot.get("status", ""))}, log_time=ns)
        self._channel("/links", "json").log({"frame": int(frame.index), "links": [
            {"from": int(ln["from"]), "to": int(ln["to"]), "used": bool(ln["used"]),
             "leds_detected": int(ln.get("leds_detected", 0)), "reason": str(ln.get("reason", ""))}
            for ln in frame.result["links"]]}, log_time=ns)

    def _log_transforms(self, frame: SceneFrame, stamp: Any, ns: int) -> None:
        m = self._m

        def transform(parent: str, child: str, matrix: np.ndarray) -> Any:
            translation, rotation = self._translation_rotation(matrix)
            return m.FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                                    translation=translation, rotation=rotation)

        transforms = []
        for k, pose in sorted(frame.world_from_node.items()):
            transforms.append(transform(WORLD, node_name(k), pose))
            mount = frame.chain.nodes[k].node_from_cam
            if mount is not None:
                transforms.append(transform(node_name(k), f"{node_name(k)}_camera", mount))
        if frame.truth_world_from_node is not None:
            for k, pose in enumerate(np.asarray(frame.truth_world_from_node)):
                transforms.append(transform(WORLD, f"truth_{k:03d}", pose))
        self._channel("/tf", "FrameTransformsChannel").log(m.FrameTransforms(transforms=transforms), log_time=ns)

    def _log_poses(self, frame: SceneFrame, stamp: Any, ns: int) -> None:
        m = self._m
        ids = sorted(frame.world_from_node)
        self._channel("/nodes/poses", "PosesInFrameChannel").log(
            m.PosesInFrame(timestamp=stamp, frame_id=WORLD, poses=[self._pose(frame.world_from_node[k]) for k in ids]),
            log_time=ns)
        robot = frame.world_from_node.get(frame.chain.robot_id)
        if robot is not None:
            self._channel("/robot/pose", "PoseInFrameChannel").log(
                m.PoseInFrame(timestamp=stamp, frame_id=WORLD, pose=self._pose(robot)), log_time=ns)

    def _log_scene(self, frame: SceneFrame, stamp: Any, ns: int) -> None:
        m = self._m
        if frame.tether_points_m is not None:
            line = m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, thickness=0.02, color=self._colour("truth"),
                                   points=[m.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                                           for p in np.asarray(frame.tether_points_m, dtype=float)])
            self._channel("/truth/tether", "SceneUpdateChannel").log(m.SceneUpdate(entities=[m.SceneEntity(
                timestamp=stamp, frame_id=WORLD, id="tether", lines=[line])]), log_time=ns)
        entities = [self._node_entity(frame, k, stamp) for k in sorted(frame.world_from_node)]
        entities += self._link_entities(frame, stamp)
        deletion = m.SceneEntityDeletion(timestamp=stamp, type=m.SceneEntityDeletionType.All)
        self._channel("/estimate/scene", "SceneUpdateChannel").log(
            m.SceneUpdate(deletions=[deletion], entities=entities), log_time=ns)

    def _node_entity(self, frame: SceneFrame, node_id: int, stamp: Any) -> Any:
        """A placed node: its 2-σ ellipsoid (a SpherePrimitive's size is the diameter per
        axis) and its LEDs, in the world frame."""
        m = self._m
        spheres = []
        cov = frame.position_cov_world.get(node_id)
        centre = frame.world_from_node[node_id][:3, 3]
        if cov is not None:
            half, (x, y, z, w) = covariance_ellipsoid(cov)
            pose = m.Pose(position=m.Vector3(x=float(centre[0]), y=float(centre[1]), z=float(centre[2])),
                          orientation=m.Quaternion(x=x, y=y, z=z, w=w))
            size = m.Vector3(x=float(2 * half[0]), y=float(2 * half[1]), z=float(2 * half[2]))
            spheres.append(m.SpherePrimitive(pose=pose, size=size, color=self._colour("ellipsoid", 0.35)))
        led_colours = frame.chain.nodes[node_id].led_colours
        for p, colour in zip(leds_in_world(frame, node_id), led_colours):
            pose = m.Pose(position=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                          orientation=m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
            spheres.append(m.SpherePrimitive(pose=pose, size=m.Vector3(x=0.02, y=0.02, z=0.02),
                                             color=self._colour(colour.name)))
        status = str(frame.result["nodes"][node_id]["status"]) if node_id < len(frame.result["nodes"]) else ""
        return m.SceneEntity(timestamp=stamp, frame_id=WORLD, id=node_name(node_id), spheres=spheres,
                             metadata=[m.KeyValuePair(key="status", value=status)])

    def _link_entities(self, frame: SceneFrame, stamp: Any) -> list[Any]:
        m = self._m
        out = []
        for used, segments in link_segments(frame).items():
            for link, ends in segments:
                line = m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, thickness=0.012 if used else 0.006,
                                       color=self._colour("link_used" if used else "link_unused"),
                                       points=[m.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in ends])
                out.append(m.SceneEntity(timestamp=stamp, frame_id=WORLD, id=f"link_{link['from']}_{link['to']}",
                                         lines=[line], metadata=[
                                             m.KeyValuePair(key="used", value=str(bool(used)).lower()),
                                             m.KeyValuePair(key="reason", value=str(link.get("reason", "")))]))
        return out

    def _log_view(self, frame: SceneFrame, view: CameraView, stamp: Any, ns: int) -> None:
        m = self._m
        cam = frame.chain.camera
        topic = f"/camera/{node_name(view.node_id)}"
        frame_id = f"{node_name(view.node_id)}_camera"
        self._channel(f"{topic}/image", "CompressedImageChannel").log(
            m.CompressedImage(timestamp=stamp, frame_id=frame_id, data=encode_png(view.image_rgb), format="png"),
            log_time=ns)
        k = [float(v) for v in np.asarray(cam.K, dtype=float).reshape(-1)]
        self._channel(f"{topic}/calibration", "CameraCalibrationChannel").log(m.CameraCalibration(
            timestamp=stamp, frame_id=frame_id, width=cam.width, height=cam.height, distortion_model="plumb_bob",
            D=[float(v) for v in cam.dist[:5]], K=k, R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            P=[k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0]), log_time=ns)
        points = [m.PointsAnnotation(
            timestamp=stamp, type=m.PointsAnnotationType.Points, thickness=4.0,
            points=[m.Point2(x=float(u), y=float(v)) for u, v in view.blobs_uv_px],
            outline_colors=[self._colour(c if c in COLOURS else "") for c in view.blob_colours],
            outline_color=self._colour(""))]
        for _, uv in view.triplets:
            points.append(m.PointsAnnotation(
                timestamp=stamp, type=m.PointsAnnotationType.LineLoop, thickness=1.5, outline_color=self._colour("triplet"),
                points=[m.Point2(x=float(u), y=float(v)) for u, v in uv]))
        texts = [m.TextAnnotation(timestamp=stamp, position=m.Point2(x=float(uv[0, 0]), y=float(uv[0, 1]) - 8.0),
                                  text=f"node {j}", font_size=12.0, text_color=self._colour("triplet"))
                 for j, uv in view.triplets]
        self._channel(f"{topic}/annotations", "ImageAnnotationsChannel").log(
            m.ImageAnnotations(points=points, texts=texts), log_time=ns)


@contextlib.contextmanager
def mcap_recording(path: str | os.PathLike[str]) -> Iterator[McapLog]:
    """Yield an `McapLog` writing to ``path`` (an .mcap file; open it in Foxglove, or
    inspect it with ``mcap info``). The file is written beside ``path`` and moved in
    place when the block ends without an error."""
    fox = import_foxglove()
    with staged_file(Path(path)) as tmp:
        context = fox.Context()
        writer = fox.open_mcap(os.fspath(tmp), allow_overwrite=True, context=context)
        try:
            yield McapLog(fox, context)
        finally:
            writer.close()
