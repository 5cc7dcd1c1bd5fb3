"""Offline datasets: a folder of node-camera images plus what the localiser needs to
know about the chain. Recorded and rendered frames enter the localiser the same way.

Layout (``camchain.dataset/1``)::

    DIR/dataset.json        {"schema": "camchain.dataset/1", "length_m": 30.0,
                             "spacing_m": 1.0, "camera": "camera.yaml",
                             "world_from_base": [[...4x4...]],          (optional)
                             "node_specs": {"3": "node_specs/node_003.yaml", ...},  (optional)
                             "images": "images",                        (optional)
                             "aiding": {"up_in_node": {"1": [x, y, z], ...},
                                        "depth_below_base_m": {"1": d, ...},
                                        "robot_heading_rad": ψ}}         (optional)
    DIR/camera.yaml         the node cameras' model: OpenCV, ROS camera_info or Kalibr
    DIR/node_specs/         calibrated node specs (camchain calib node), for the nodes
                            that are not built to the design
    DIR/images/node_NNN.png one 8-bit colour image per node camera (NNN = node id; .jpg too)

A person may write the manifest by hand instead, as DIR/dataset.yaml (or .json) with
only the tether length, the spacing, the camera file and which image is which node
(``images`` as a mapping of node id to file); the rest takes its default and the
loader says which (`camchain.io.manifest`). ``camchain dataset check DIR`` lists every
problem of a dataset, file by file (`camchain.io.dataset_check`).

``capture_times_s`` (optional: node id -> seconds) is each frame's capture time, which
the localiser's frames carry (`Frame.timestamp_s`; `camchain run --out` writes it when
the frames have one, e.g. the dynamic scenario's). ``aiding`` holds the aiding sensors' readings (`camchain.aiding.AidingReadings`; used
by ``camchain localise --aiding``). Paths are relative to DIR. A missing or unreadable image is reported, not fatal: the
localiser skips that camera. `camchain run --out DIR` writes this layout, so a
simulated run is also a dataset.

A dataset is input from elsewhere, so the reader does not trust it: every path it names
must stay inside DIR (no absolute path, no ``..``, no symlink leading out) unless the
caller allows it (``allow_outside``), only regular files are read (a FIFO would block, a
device never end), text files are capped at `MAX_TEXT_FILE_BYTES`, and an image's size is
read from its PNG / JPEG header and checked against the camera model before it is
decoded. Every problem is a `ConfigError` naming the file.
"""

from __future__ import annotations

import dataclasses

import logging
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from camchain.aiding import AidingReadings, readings_from_json, readings_to_json
from camchain.camera import CameraModel
from camchain.errors import CamchainError, ConfigError
from camchain.frames import Frame
from camchain.io.files import MAX_TEXT_FILE_BYTES, read_bounded
from camchain.io.manifest import (  # noqa: F401 - re-exported: the dataset format's names
    DATASET_SCHEMA,
    IMAGE_NAME,
    MAX_NODES,
    MAX_TETHER_LENGTH_M,
    NODE_KEY,
    RIGID_TOLERANCE,
    check_chain_size,
    check_rigid_pose,
    inside,
    load_manifest,
    member_path,
    scan_image_folder,
)
from camchain.spec import ChainSpec, NodeSpec

log = logging.getLogger(__name__)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


@dataclass
class Dataset:
    """A chain and its frames; ``problems`` lists images that could not be used;
    ``aiding`` the aiding sensors' readings, if the dataset has them."""

    chain: ChainSpec
    frames: list[Frame]
    problems: dict[str, str] = field(default_factory=dict)
    aiding: AidingReadings | None = None
    defaults: list[str] = field(default_factory=list)  # the manifest's defaults taken (camchain.io.manifest)
    # A sequence dataset's frame sets, oldest first (``frames`` is the last); empty for one set.
    sequence: list[list[Frame]] = field(default_factory=list)


def dataset_record(chain: ChainSpec, camera_file: str = "camera.yaml", images: str = "images",
                   node_specs: dict[int, str] | None = None,
                   aiding: AidingReadings | None = None,
                   capture_times_s: dict[int, float] | None = None,
                   sequence: list[tuple[str, dict[int, float] | None]] | None = None) -> dict[str, Any]:
    """The dataset.json record describing ``chain`` (camera stored in ``camera_file``;
    ``node_specs``: node id -> spec file, for the nodes not built to the design;
    ``capture_times_s``: node id -> its frame's capture time; ``sequence``: every frame
    set of a sequence, oldest first, as (images folder, capture times))."""
    record: dict[str, Any] = {
        "schema": DATASET_SCHEMA,
        "length_m": float(chain.length_m),
        "spacing_m": float(chain.spacing_m),
        "camera": camera_file,
        "world_from_base": [[float(v) for v in row] for row in chain.world_from_base],
        "images": images,
        "node_design": chain.design,
    }
    if node_specs:
        record["node_specs"] = {str(k): v for k, v in sorted(node_specs.items())}
    if aiding is not None:
        record["aiding"] = readings_to_json(aiding)
    if capture_times_s:
        record["capture_times_s"] = {str(k): float(v) for k, v in sorted(capture_times_s.items())}
    if sequence:
        record["sequence"] = [{"images": folder, **({"capture_times_s": {str(k): float(v) for k, v in sorted(t.items())}}
                                                    if t else {})} for folder, t in sequence]
    return record


# --- images ------------------------------------------------------------------------------
def image_header_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR or a JPEG's SOF header, without decoding; None
    when ``data`` is neither."""
    if data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR" and len(data) >= 24:
        width, height = struct.unpack(">II", data[16:24])
        return int(width), int(height)
    if data[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # markers without a length
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        if marker in JPEG_SOF_MARKERS and i + 9 <= len(data):
            height, width = struct.unpack(">HH", data[i + 5 : i + 9])
            return int(width), int(height)
        if length < 2:
            return None
        i += 2 + length
    return None


def read_image(file: Path, camera: CameraModel) -> np.ndarray | str:
    """(H, W, 3) uint8 RGB of a PNG / JPEG file the size of ``camera``, or why not: its
    header is read first, so an oversized image is never decoded."""
    try:
        data = read_bounded(file, "image", max_bytes=8 * camera.width * camera.height + MAX_TEXT_FILE_BYTES)
    except ConfigError as exc:
        return str(exc).replace(f"image {str(file)!r} ", "")
    size = image_header_size(data)
    if size is None:
        return "not a readable image"
    if size != camera.size:
        return f"is {size[0]}x{size[1]}, the camera model is {camera.width}x{camera.height}"
    try:
        bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    except cv2.error:
        bgr = None
    if bgr is None:
        return "not a readable image"
    if bgr.shape[:2] != (camera.height, camera.width):
        return f"is {bgr.shape[1]}x{bgr.shape[0]}, the camera model is {camera.width}x{camera.height}"
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def node_frame_files(images: Path | dict[int, Path], root: Path | None = None) -> dict[int, tuple[Path, str]]:
    """node id -> (image file, the name problems are reported under) of a manifest's
    ``images``: a folder's node_NNN files (by file name), or a hand-written mapping (by
    the path relative to the dataset folder)."""
    if isinstance(images, dict):
        return {node: (file, _relative_name(file, root)) for node, file in sorted(images.items())}
    return {node: (file, file.name) for node, file in scan_image_folder(images).items()}


def _relative_name(file: Path, root: Path | None) -> str:
    try:
        return str(file.relative_to(root)) if root is not None else file.name
    except ValueError:
        return str(file)


def read_frames(folder: Path | dict[int, Path], chain: ChainSpec, camera: CameraModel, *, root: Path | None = None,
                allow_outside: bool = True) -> tuple[list[Frame], dict[str, str]]:
    """The images of ``folder`` (node_NNN.png / .jpg files) or of a mapping node id ->
    file as Frames; unusable files go to ``problems`` (file name -> why).

    With ``root`` and not ``allow_outside``, an image that is a symlink out of ``root`` is
    not read (a problem)."""
    frames: list[Frame] = []
    problems: dict[str, str] = {}
    for node, (file, name) in node_frame_files(folder, root).items():
        why = frame_problem(node, file, chain, root=root, allow_outside=allow_outside)
        image = read_image(file, camera) if not why else why
        if isinstance(image, str):
            problems[name] = image
            continue
        try:
            frames.append(Frame(node, image, camera))
        except CamchainError as exc:
            problems[name] = str(exc)
    if not frames:
        detail = "; ".join(f"{k}: {v}" for k, v in problems.items()) or "no node_NNN.png / .jpg files"
        where = folder if not isinstance(folder, dict) else "the images the manifest names"
        raise ConfigError(f"no usable frames in {str(where)!r} ({detail})")
    for name, why in problems.items():
        log.warning("skipping %s: %s", name, why)
    return frames, problems


def frame_problem(node: int, file: Path, chain: ChainSpec, *, root: Path | None, allow_outside: bool) -> str:
    """Why the image of ``node`` cannot be read before opening it ("" if it can be tried)."""
    if node not in set(chain.camera_ids()):
        return f"node {node} has no camera in this chain"
    if root is not None and not allow_outside and not inside(file, root):
        return "a symlink out of the dataset folder (--allow-outside to read it)"
    if not (file.exists() or file.is_symlink()):
        return "no such file"
    return ""


def load_dataset(path: str | Path, *, allow_outside: bool = False) -> Dataset:
    """Read a dataset folder: its manifest (DIR/dataset.json, or a hand-written
    DIR/dataset.yaml: `camchain.io.manifest`), camera model, node specs and images.

    Parameters
    ----------
    path : the dataset folder
    allow_outside : let the manifest name files outside the folder (absolute paths,
        ``..``, symlinks leading out); non-regular and oversized files are refused anyway

    Raises
    ------
    ConfigError
        naming the file, for anything malformed, unsafe or too big.
    """
    from camchain.io.camera_yaml import load_camera_model

    root = Path(path)
    manifest = load_manifest(root, allow_outside=allow_outside)
    camera = load_camera_model(manifest.camera_file)
    try:
        chain = ChainSpec(length_m=manifest.length_m, spacing_m=manifest.spacing_m, camera=camera,
                          world_from_base=manifest.world_from_base, design=manifest.design)
        aiding = readings_from_json(manifest.aiding, chain.node_count) if manifest.aiding is not None else None
    except ConfigError as exc:
        raise ConfigError(f"{str(manifest.path)!r}: {exc}") from None
    chain = _with_node_specs(chain, manifest.node_spec_files)
    if manifest.defaults:
        log.info("%s: defaults used: %s", manifest.path.name, "; ".join(manifest.defaults))
    frames, problems = read_frames(manifest.images, chain, camera, root=root, allow_outside=allow_outside)
    frames = _timed(frames, manifest.capture_times_s)
    sequence = []
    for k, (images, times) in enumerate(manifest.sequence):
        frame_set, more = read_frames(images, chain, camera, root=root, allow_outside=allow_outside)
        problems.update({f"sequence[{k}] {name}": why for name, why in more.items()})
        sequence.append(_timed(frame_set, times))
    return Dataset(chain, frames, problems, aiding, manifest.defaults, sequence)


def _timed(frames: list[Frame], times: dict[int, float]) -> list[Frame]:
    """Each frame with its capture time, where the dataset records it."""
    if not times:
        return frames
    return [dataclasses.replace(f, timestamp_s=times.get(f.node_id, f.timestamp_s)) for f in frames]


def _with_node_specs(chain: ChainSpec, files: dict[int, Path]) -> ChainSpec:
    from camchain.io.node_yaml import load_node_spec

    if not files:
        return chain
    nodes: list[NodeSpec] = list(chain.nodes)
    for node, file in files.items():
        nodes[node] = load_node_spec(file)
    return ChainSpec(chain.length_m, chain.spacing_m, chain.camera, chain.world_from_base, tuple(nodes),
                     chain.design)
