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
    DIR/images/node_NNN.png one 8-bit colour image per node camera (NNN = node id)

``aiding`` holds the aiding sensors' readings (`camchain.aiding.AidingReadings`; used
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

import json
import logging
import math
import os
import re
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
from camchain.io.files import MAX_TEXT_FILE_BYTES, read_bounded, read_text_bounded
from camchain.spec import DEFAULT_DESIGN, ChainSpec, NodeSpec

log = logging.getLogger(__name__)

DATASET_SCHEMA = "camchain.dataset/1"
IMAGE_NAME = re.compile(r"^node_([0-9]{1,6})\.png$")
NODE_KEY = re.compile(r"^[0-9]{1,6}$")
# What a chain may be: beyond these a run or dataset is refused (memory and time grow with the node count).
MAX_NODES = 1000
MAX_TETHER_LENGTH_M = 2000.0
RIGID_TOLERANCE = 1e-6  # orthonormality and det of a pose's rotation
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


def dataset_record(chain: ChainSpec, camera_file: str = "camera.yaml", images: str = "images",
                   node_specs: dict[int, str] | None = None,
                   aiding: AidingReadings | None = None) -> dict[str, Any]:
    """The dataset.json record describing ``chain`` (camera stored in ``camera_file``;
    ``node_specs``: node id -> spec file, for the nodes not built to the design)."""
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
    return record


def check_chain_size(length_m: float, spacing_m: float) -> int:
    """The node count of a chain; `ConfigError` stating the limit beyond `MAX_NODES`
    nodes or `MAX_TETHER_LENGTH_M` metres."""
    if not (math.isfinite(length_m) and math.isfinite(spacing_m) and length_m > 0 and spacing_m > 0):
        raise ConfigError(f"tether length and spacing must be positive and finite, got {length_m}, {spacing_m}")
    if length_m > MAX_TETHER_LENGTH_M:
        raise ConfigError(f"tether length {length_m:g} m is over the limit of {MAX_TETHER_LENGTH_M:g} m")
    spans = length_m / spacing_m
    nodes = math.ceil(spans - 1e-9) + 1 if spans < 1e12 else None
    if nodes is None or nodes > MAX_NODES:
        count = f"{nodes} nodes" if nodes else "too many nodes"
        raise ConfigError(f"{length_m:g} m of tether at {spacing_m:g} m spacing is {count}; "
                          f"the limit is {MAX_NODES}")
    return nodes


def check_rigid_pose(value: Any, what: str) -> np.ndarray:
    """(4, 4) float rigid transform from plain data; `ConfigError` naming ``what`` unless
    it is finite, its rotation orthonormal with det +1 (within `RIGID_TOLERANCE`) and its
    last row 0 0 0 1."""
    try:
        pose = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError, RecursionError):
        raise ConfigError(f"{what} must be a 4x4 matrix of numbers") from None
    if pose.shape != (4, 4):
        raise ConfigError(f"{what} must be a 4x4 matrix, got shape {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise ConfigError(f"{what} has a non-finite entry")
    rotation = pose[:3, :3]
    if (not np.allclose(rotation @ rotation.T, np.eye(3), atol=RIGID_TOLERANCE)
            or abs(np.linalg.det(rotation) - 1.0) > RIGID_TOLERANCE or np.any(pose[3] != [0.0, 0.0, 0.0, 1.0])):
        raise ConfigError(f"{what} is not a rigid transform (its rotation must be orthonormal with det +1 "
                          "and its last row 0 0 0 1)")
    return pose


# --- the manifest ------------------------------------------------------------------------
def _number(meta: dict[str, Any], key: str) -> float:
    if key not in meta:
        raise ConfigError(f"missing field {key!r}")
    value = meta[key]
    try:
        number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    except OverflowError:
        number = math.nan
    if not math.isfinite(number):
        raise ConfigError(f"{key} must be a finite number, got {str(value)[:40]!r}")
    return number


def member_path(root: Path, value: Any, key: str, *, allow_outside: bool = False) -> Path:
    """The file or folder ``value`` (from the manifest's ``key``) names, relative to
    ``root``; `ConfigError` for a non-string, an absolute path, a ``..`` component or a
    symlink leading out of ``root`` (unless ``allow_outside``)."""
    if not isinstance(value, str) or not value.strip() or "\0" in value:
        raise ConfigError(f"{key} must be a relative path (a non-empty string), got {str(value)[:40]!r}")
    relative = Path(value)
    hint = "; pass --allow-outside to allow it"
    if not allow_outside:
        if relative.is_absolute() or relative.drive:
            raise ConfigError(f"{key} {value!r} is an absolute path; paths in a dataset are relative to its folder{hint}")
        if ".." in relative.parts:
            raise ConfigError(f"{key} {value!r} leads out of the dataset folder ('..'){hint}")
    full = root / relative
    if not allow_outside and not _inside(full, root):
        raise ConfigError(f"{key} {value!r} leads out of the dataset folder (through a symlink){hint}")
    return full


def _inside(path: Path, root: Path) -> bool:
    real_root = os.path.realpath(root)
    return os.path.commonpath([os.path.realpath(path), real_root]) == real_root


def _read_manifest(root: Path, allow_outside: bool) -> dict[str, Any]:
    meta_path = root / "dataset.json"
    if not (meta_path.exists() or meta_path.is_symlink()):
        if not root.is_dir():
            raise ConfigError(f"{str(root)!r} is not a dataset folder")
        raise ConfigError(f"{str(root)!r} is not a dataset: no dataset.json in it")
    if not allow_outside and not _inside(meta_path, root):
        raise ConfigError(f"{str(meta_path)!r} is a symlink out of the dataset folder; pass --allow-outside to allow it")
    text = read_text_bounded(meta_path, "dataset manifest", MAX_TEXT_FILE_BYTES)
    try:
        meta = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ConfigError(f"{str(meta_path)!r} is not valid JSON: {str(exc)[:80]}") from None
    if not isinstance(meta, dict) or meta.get("schema") != DATASET_SCHEMA:
        raise ConfigError(f"{str(meta_path)!r}: expected schema {DATASET_SCHEMA!r}")
    return meta


def load_dataset(path: str | Path, *, allow_outside: bool = False) -> Dataset:
    """Read DIR/dataset.json, its camera model, node specs and images.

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
    meta = _read_manifest(root, allow_outside)
    meta_path = root / "dataset.json"
    try:
        length, spacing = _number(meta, "length_m"), _number(meta, "spacing_m")
        check_chain_size(length, spacing)
        camera_file = member_path(root, meta.get("camera"), "camera", allow_outside=allow_outside)
        base_value = meta.get("world_from_base")
        base = np.eye(4) if base_value is None else check_rigid_pose(base_value, "world_from_base")
        images = member_path(root, meta.get("images", "images"), "images", allow_outside=allow_outside)
    except ConfigError as exc:
        raise ConfigError(f"{str(meta_path)!r}: {exc}") from None
    camera = load_camera_model(camera_file)
    try:
        design = meta.get("node_design", DEFAULT_DESIGN)
        chain = ChainSpec(length_m=length, spacing_m=spacing, camera=camera, world_from_base=base, design=design)
        files = _node_spec_files(root, meta.get("node_specs"), chain.node_count, allow_outside)
        aiding = readings_from_json(meta["aiding"], chain.node_count) if meta.get("aiding") is not None else None
    except ConfigError as exc:
        raise ConfigError(f"{str(meta_path)!r}: {exc}") from None
    chain = _with_node_specs(chain, files)
    frames, problems = read_frames(images, chain, camera, root=root, allow_outside=allow_outside)
    return Dataset(chain, frames, problems, aiding)


def _node_spec_files(root: Path, specs: Any, node_count: int, allow_outside: bool) -> dict[int, Path]:
    """node id -> node spec file from the manifest's ``node_specs`` mapping."""
    if specs is None:
        return {}
    if not isinstance(specs, dict):
        raise ConfigError(f"node_specs must be a mapping of node id to file, got a {type(specs).__name__}")
    files: dict[int, Path] = {}
    for key, file in specs.items():
        if not NODE_KEY.match(key):
            raise ConfigError(f"node_specs key {key[:20]!r} is not a node id")
        node = int(key)
        if not 0 <= node < node_count:
            raise ConfigError(f"node spec for node {node}, which the chain (0..{node_count - 1}) does not have")
        files[node] = member_path(root, file, f"node_specs[{key}]", allow_outside=allow_outside)
    return files


def _with_node_specs(chain: ChainSpec, files: dict[int, Path]) -> ChainSpec:
    from camchain.io.node_yaml import load_node_spec

    if not files:
        return chain
    nodes: list[NodeSpec] = list(chain.nodes)
    for node, file in files.items():
        nodes[node] = load_node_spec(file)
    return ChainSpec(chain.length_m, chain.spacing_m, chain.camera, chain.world_from_base, tuple(nodes),
                     chain.design)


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


def _node_images(folder: Path) -> dict[int, Path]:
    """node id -> its node_NNN.png in ``folder``; `ConfigError` when two files claim one node."""
    found: dict[int, Path] = {}
    try:
        files = sorted(folder.iterdir())
    except OSError as exc:
        raise ConfigError(f"cannot list the image folder {str(folder)!r}: {exc.strerror or exc}") from None
    for file in files:
        match = IMAGE_NAME.match(file.name)
        if not match:
            continue
        node = int(match.group(1))
        if node in found:
            raise ConfigError(f"{str(folder)!r} has two images for node {node}: {found[node].name} and "
                              f"{file.name}; keep one")
        found[node] = file
    return found


def read_frames(folder: Path, chain: ChainSpec, camera: CameraModel, *, root: Path | None = None,
                allow_outside: bool = True) -> tuple[list[Frame], dict[str, str]]:
    """node_NNN.png files of ``folder`` as Frames; unusable files go to ``problems``.

    With ``root`` and not ``allow_outside``, an image that is a symlink out of ``root`` is
    not read (a problem)."""
    if not folder.is_dir():
        raise ConfigError(f"no image folder {str(folder)!r}")
    frames: list[Frame] = []
    problems: dict[str, str] = {}
    cameras = set(chain.camera_ids())
    for node, file in _node_images(folder).items():
        if node not in cameras:
            problems[file.name] = f"node {node} has no camera in this chain"
            continue
        if root is not None and not allow_outside and not _inside(file, root):
            problems[file.name] = "a symlink out of the dataset folder (--allow-outside to read it)"
            continue
        image = read_image(file, camera)
        if isinstance(image, str):
            problems[file.name] = image
            continue
        try:
            frames.append(Frame(node, image, camera))
        except CamchainError as exc:
            problems[file.name] = str(exc)
    if not frames:
        detail = "; ".join(f"{k}: {v}" for k, v in problems.items()) or "no node_NNN.png files"
        raise ConfigError(f"no usable frames in {str(folder)!r} ({detail})")
    for name, why in problems.items():
        log.warning("skipping %s: %s", name, why)
    return frames, problems
