"""A run as a rerun recording (``.rrd``), frame by frame (``camchain run --rerun``).

Entities (the world is z up, metres; every frame set on the ``frame`` timeline, and on
``capture_time`` when the frames carry their capture time):

- ``world/truth/tether``, ``world/truth/nodes``: the simulator's tether and node
  positions (simulated runs only)
- ``world/nodes/node_NNN``: the estimated pose; ``.../leds`` its LEDs;
  ``.../camera`` the camera mount with its `Pinhole` frustum, ``.../camera/image`` the
  frame the localiser saw, with ``.../image/detections`` (LED centroids, in their
  colour) and ``.../image/triplets`` (each identified triplet, labelled with its node)
- ``world/covariance``: the 2-σ position ellipsoid of every placed node
- ``world/links/used``, ``world/links/unused``: the links between placed nodes;
  ``links`` every candidate link with the localiser's reason (a table)
- ``robot/error_m``, ``robot/sigma_m``, ``robot/nees``: scalars over the frames

rerun-sdk is the optional extra ``camchain[viz]``, imported only here.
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
    link_segments,
    links_markdown,
    node_name,
    quat_xyzw,
)

APPLICATION_ID = "camchain"
# What is logged under a node's entity, and under a camera's image: cleared one by one
# when the node is lost (rerun deprecates recursive clears).
NODE_ENTITIES = ("", "/origin", "/leds", "/camera", "/camera/image", "/camera/image/detections",
                 "/camera/image/triplets")
IMAGE_ENTITIES = ("", "/detections", "/triplets")


def import_rerun() -> Any:
    """The rerun module; a `ConfigError` with the install hint when it is absent."""
    return require_extra("rerun", what="--rerun (a rerun recording)", extra="viz", package="rerun-sdk")


class RerunLog:
    """Logs `SceneFrame`s into one recording stream that is saved to a file."""

    def __init__(self, rr: Any, stream: Any) -> None:
        self._rr = rr
        self._stream = stream
        self._placed: set[int] = set()
        self._static_done = False
        self._alone: set[int] = set()  # cameras whose image is logged outside the 3D scene

    def log(self, frame: SceneFrame) -> None:
        """Everything the frame shows, at its time."""
        rr, rec = self._rr, self._stream
        if not self._static_done:
            rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            self._static_done = True
        rec.set_time("frame", sequence=int(frame.index))
        if frame.capture_time_s is not None:
            rec.set_time("capture_time", duration=float(frame.capture_time_s))
        self._log_truth(frame)
        for node_id in sorted(self._placed - set(frame.world_from_node)):  # placed before, not now
            self._clear(f"world/nodes/{node_name(node_id)}", NODE_ENTITIES)
        for node_id in sorted(frame.world_from_node):
            self._log_node(frame, node_id)
        self._placed = set(frame.world_from_node)
        for view in frame.views:
            self._log_view(frame, view)
        self._log_covariances(frame)
        self._log_links(frame)
        self._log_scalars(frame)

    def _clear(self, root: str, children: tuple[str, ...]) -> None:
        for child in children:
            self._stream.log(root + child, self._rr.Clear(recursive=False))

    def _log_truth(self, frame: SceneFrame) -> None:
        rr, rec = self._rr, self._stream
        if frame.tether_points_m is not None:
            rec.log("world/truth/tether", rr.LineStrips3D([np.asarray(frame.tether_points_m, dtype=float)],
                                                         colors=[COLOURS["truth"]], radii=[0.01]))
        if frame.truth_world_from_node is not None:
            points = np.asarray(frame.truth_world_from_node)[:, :3, 3]
            rec.log("world/truth/nodes", rr.Points3D(points, colors=[COLOURS["truth"]], radii=[0.03],
                                                    labels=[f"true {k}" for k in range(len(points))]))

    def _log_node(self, frame: SceneFrame, node_id: int) -> None:
        rr, rec = self._rr, self._stream
        pose = frame.world_from_node[node_id]
        path = f"world/nodes/{node_name(node_id)}"
        status = str(frame.result["nodes"][node_id]["status"]) if node_id < len(frame.result["nodes"]) else ""
        rec.log(path, rr.Transform3D(translation=pose[:3, 3], quaternion=rr.Quaternion(xyzw=quat_xyzw(pose[:3, :3]))))
        rec.log(f"{path}/origin", rr.Points3D([[0.0, 0.0, 0.0]], colors=[COLOURS["estimate"]], radii=[0.03],
                                               labels=[f"{node_id} {status}".strip()]))
        spec = frame.chain.nodes[node_id]
        rec.log(f"{path}/leds", rr.Points3D(spec.led_positions_in_node, radii=[0.012],
                                             colors=[COLOURS[c.name] for c in spec.led_colours]))
        if spec.node_from_cam is None:  # the robot: no camera
            return
        camera = frame.chain.camera
        mount = spec.node_from_cam
        rec.log(f"{path}/camera", rr.Transform3D(translation=mount[:3, 3],
                                                 quaternion=rr.Quaternion(xyzw=quat_xyzw(mount[:3, :3]))))
        rec.log(f"{path}/camera/image", rr.Pinhole(image_from_camera=camera.K, resolution=[camera.width, camera.height],
                                                   camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.3))

    def _log_view(self, frame: SceneFrame, view: CameraView) -> None:
        """The frame, its LED centroids and its triplets; under the node's camera when the
        node is placed (the image then sits in its frustum), else on its own."""
        rr, rec = self._rr, self._stream
        placed = view.node_id in frame.world_from_node and frame.chain.nodes[view.node_id].node_from_cam is not None
        alone = f"images/{node_name(view.node_id)}"
        path = f"world/nodes/{node_name(view.node_id)}/camera/image" if placed else alone
        if placed and view.node_id in self._alone:
            self._clear(alone, IMAGE_ENTITIES)
            self._alone.discard(view.node_id)
        elif not placed:
            self._alone.add(view.node_id)
        rec.log(path, rr.EncodedImage(contents=encode_png(view.image_rgb), media_type="image/png"))
        colours = [COLOURS.get(c, COLOURS[""]) for c in view.blob_colours] or [COLOURS[""]]
        rec.log(f"{path}/detections", rr.Points2D(view.blobs_uv_px, colors=colours, radii=[3.0]))
        if view.triplets:
            strips = [np.vstack([uv, uv[:1]]) for _, uv in view.triplets]
            rec.log(f"{path}/triplets", rr.LineStrips2D(strips, colors=[COLOURS["triplet"]], radii=[1.0],
                                                        labels=[f"node {j}" for j, _ in view.triplets]))
        else:
            rec.log(f"{path}/triplets", rr.Clear(recursive=False))

    def _log_covariances(self, frame: SceneFrame) -> None:
        rr, rec = self._rr, self._stream
        ids = [k for k in sorted(frame.world_from_node) if k in frame.position_cov_world]
        if not ids:
            rec.log("world/covariance", rr.Clear(recursive=False))
            return
        axes = [covariance_ellipsoid(frame.position_cov_world[k]) for k in ids]
        rec.log("world/covariance", rr.Ellipsoids3D(
            centers=[frame.world_from_node[k][:3, 3] for k in ids],
            half_sizes=[half for half, _ in axes],
            quaternions=[rr.Quaternion(xyzw=q) for _, q in axes],
            colors=[COLOURS["ellipsoid"]], labels=[f"{k}: 2σ" for k in ids],
        ))

    def _log_links(self, frame: SceneFrame) -> None:
        rr, rec = self._rr, self._stream
        for used, name in ((True, "used"), (False, "unused")):
            segments = link_segments(frame)[used]
            if not segments:
                rec.log(f"world/links/{name}", rr.Clear(recursive=False))
                continue
            rec.log(f"world/links/{name}", rr.LineStrips3D(
                [seg for _, seg in segments], radii=[0.006 if used else 0.003],
                colors=[COLOURS["link_used" if used else "link_unused"]],
                labels=[f"{ln['from']}→{ln['to']}" + ("" if used else f": {ln['reason']}") for ln, _ in segments],
            ))
        rec.log("links", rr.TextDocument(links_markdown(frame), media_type=rr.MediaType.MARKDOWN))

    def _log_scalars(self, frame: SceneFrame) -> None:
        rr, rec = self._rr, self._stream
        for key in ("error_m", "sigma_m", "nees"):
            value = frame.robot.get(key)
            if value is not None and np.isfinite(value):
                rec.log(f"robot/{key}", rr.Scalars(float(value)))


@contextlib.contextmanager
def rerun_recording(path: str | os.PathLike[str], *, recording_name: str = "camchain run") -> Iterator[RerunLog]:
    """Yield a `RerunLog` whose frames are saved to ``path`` (an .rrd file the rerun
    viewer opens: ``rerun FILE.rrd``). Headless: nothing is spawned or served. The file is
    written beside ``path`` and moved in place when the block ends without an error."""
    rr = import_rerun()
    with staged_file(Path(path)) as tmp:
        stream = rr.RecordingStream(APPLICATION_ID)
        stream.save(os.fspath(tmp))
        try:
            stream.send_recording_name(recording_name)
            yield RerunLog(rr, stream)
        finally:
            stream.flush()
            stream.disconnect()
