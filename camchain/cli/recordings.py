"""``--rerun FILE.rrd`` and ``--mcap FILE.mcap`` on ``camchain run`` and ``camchain
localise``: the options, their checks, and the `SceneFrame` of a localisation that the
writers (`camchain.io.rerun_log`, `camchain.io.mcap_log`) log."""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from camchain.cli.common import out_path, saving
from camchain.errors import ConfigError
from camchain.frames import ChainTruth, Frame
from camchain.io.scene import CameraView, SceneFrame
from camchain.pipeline import Localisation
from camchain.spec import ChainSpec

Recorder = Callable[[SceneFrame], None]

RERUN_HELP = ("also log the run to FILE.rrd for the rerun viewer (`rerun FILE.rrd`): per frame the true tether "
              "(simulated), each node's estimated pose with its camera frustum and 2-σ ellipsoid, the LEDs, each "
              "camera's image with its LED detections and identified triplets, the links used and unused (with "
              "why), and the robot's error and σ as plots. Needs pip install 'camchain[viz]'")
MCAP_HELP = ("also write FILE.mcap of Foxglove's standard messages (FrameTransforms on /tf, PoseInFrame, "
             "PosesInFrame, CompressedImage, CameraCalibration, ImageAnnotations, SceneUpdate): open it in "
             "Foxglove or any MCAP tool, no ROS needed. Needs pip install 'camchain[viz]'")


def add_recording_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rerun", metavar="FILE.rrd", type=out_path, default=None, help=RERUN_HELP)
    parser.add_argument("--mcap", metavar="FILE.mcap", type=out_path, default=None, help=MCAP_HELP)


def check_recording_options(args: argparse.Namespace) -> None:
    """Refuse a recording path that cannot be written, and a missing extra, before any work."""
    for option, suffix in (("rerun", ".rrd"), ("mcap", ".mcap")):
        path = getattr(args, option, None)
        if path is None:
            continue
        target = Path(path)
        if target.is_dir():
            raise ConfigError(f"--{option} {path!r} is a folder; give a file name, e.g. {target / ('run' + suffix)}")
        if target.suffix.lower() != suffix:
            raise ConfigError(f"--{option} writes a {suffix} file: give a name ending in {suffix}, got {path!r}")
        parent = target.parent if str(target.parent) else Path(".")
        if not parent.is_dir():
            raise ConfigError(f"--{option} {path!r}: the folder {str(parent)!r} does not exist")
        if not os.access(parent, os.W_OK):
            raise ConfigError(f"--{option} {path!r}: cannot write in {str(parent)!r}")
    if getattr(args, "rerun", None):
        from camchain.io.rerun_log import import_rerun

        import_rerun()
    if getattr(args, "mcap", None):
        from camchain.io.mcap_log import import_foxglove

        import_foxglove()


@contextlib.contextmanager
def open_recordings(args: argparse.Namespace, name: str) -> Iterator[Recorder | None]:
    """Yield a function that logs a `SceneFrame` to every recording asked for (None when
    none was); the files are in place when the block ends."""
    with contextlib.ExitStack() as stack:
        writers: list[Recorder] = []
        if getattr(args, "rerun", None):
            from camchain.io.rerun_log import rerun_recording

            stack.enter_context(saving(f"the rerun recording {args.rerun!r}"))
            writers.append(stack.enter_context(rerun_recording(args.rerun, recording_name=name)).log)
        if getattr(args, "mcap", None):
            from camchain.io.mcap_log import mcap_recording

            stack.enter_context(saving(f"the MCAP file {args.mcap!r}"))
            writers.append(stack.enter_context(mcap_recording(args.mcap)).log)
        if not writers:
            yield None
            return

        def record(frame: SceneFrame) -> None:
            for write in writers:
                write(frame)

        yield record


def camera_views(localisation: Localisation, frames: Sequence[Frame]) -> tuple[CameraView, ...]:
    """Each frame with the LED blobs and triplets the localiser found in it."""
    views = []
    for frame in sorted(frames, key=lambda f: f.node_id):
        found = localisation.detections.get(frame.node_id)
        blobs = found.blobs if found is not None else ()
        uv = np.array([b.uv_px for b in blobs], dtype=float).reshape(-1, 2)
        colours = tuple(b.colour.name if b.colour is not None else "" for b in blobs)
        triplets = tuple((t.node_id, np.asarray(t.uv_px, dtype=float).reshape(3, 2))
                         for t in localisation.triplets.get(frame.node_id, ()))
        views.append(CameraView(frame.node_id, frame.image_rgb, uv, colours, triplets))
    return tuple(views)


def scene_frame(
    index: int,
    localisation: Localisation,
    chain: ChainSpec,
    result: dict[str, Any],
    frames: Sequence[Frame],
    *,
    truth: ChainTruth | None = None,
    tether_points_m: np.ndarray | None = None,
    capture_time_s: float | None = None,
) -> SceneFrame:
    """The `SceneFrame` of one localised frame set. Its capture time: ``capture_time_s``
    if given, else the frames' own when they carry one (a timestamp other than 0, the
    `Frame` default), else none."""
    stamps = [f.timestamp_s for f in frames if f.timestamp_s]
    if capture_time_s is None and stamps:
        capture_time_s = float(min(stamps))
    est = localisation.estimate
    return SceneFrame(
        index=index, chain=chain, result=result,
        world_from_node=dict(est.world_from_node), position_cov_world=dict(est.position_cov_world),
        views=camera_views(localisation, frames),
        capture_time_s=capture_time_s,
        truth_world_from_node=None if truth is None else truth.world_from_node,
        tether_points_m=tether_points_m,
    )


def run_frame_recorder(record: Recorder | None) -> Callable[[int, Any], None] | None:
    """An ``on_frame`` hook for `render.closed_loop.run_closed_loop` that logs each
    simulated frame (with its truth and tether) through ``record``."""
    if record is None:
        return None

    def on_frame(index: int, output: Any) -> None:
        assert output.chain is not None
        record(scene_frame(index, output.localisation, output.chain, output.result, output.frames,
                           truth=output.truth, tether_points_m=output.shape.points_m, capture_time_s=output.time_s))

    return on_frame
