"""Offline datasets: a folder of node-camera images plus what the localiser needs to
know about the chain. Recorded and rendered frames enter the localiser the same way.

Layout (``camchain.dataset/1``)::

    DIR/dataset.json        {"schema": "camchain.dataset/1", "length_m": 30.0,
                             "spacing_m": 1.0, "camera": "camera.yaml",
                             "world_from_base": [[...4x4...]],          (optional)
                             "node_specs": {"3": "node3.yaml", ...},   (optional)
                             "images": "images"}                        (optional)
    DIR/camera.yaml         the node cameras' model: OpenCV, ROS camera_info or Kalibr
    DIR/images/node_NNN.png one 8-bit colour image per node camera (NNN = node id)

Paths are relative to DIR. A missing or unreadable image is reported, not fatal: the
localiser skips that camera. `camchain run --out DIR` writes this layout, so a
simulated run is also a dataset.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from camchain.camera import CameraModel
from camchain.errors import ConfigError
from camchain.frames import Frame
from camchain.spec import ChainSpec

log = logging.getLogger(__name__)

DATASET_SCHEMA = "camchain.dataset/1"
IMAGE_NAME = re.compile(r"^node_(\d+)\.png$")


@dataclass
class Dataset:
    """A chain and its frames; ``problems`` lists images that could not be used."""

    chain: ChainSpec
    frames: list[Frame]
    problems: dict[str, str] = field(default_factory=dict)


def dataset_record(chain: ChainSpec, camera_file: str = "camera.yaml", images: str = "images") -> dict[str, Any]:
    """The dataset.json record describing ``chain`` (camera stored in ``camera_file``)."""
    return {
        "schema": DATASET_SCHEMA,
        "length_m": float(chain.length_m),
        "spacing_m": float(chain.spacing_m),
        "camera": camera_file,
        "world_from_base": [[float(v) for v in row] for row in chain.world_from_base],
        "images": images,
    }


def load_dataset(path: str | Path) -> Dataset:
    """Read DIR/dataset.json, its camera model, node specs and images."""
    from camchain.io.camera_yaml import load_camera_model
    from camchain.io.node_yaml import load_node_spec

    root = Path(path)
    meta_path = root / "dataset.json"
    try:
        meta = json.loads(meta_path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{str(root)!r} is not a dataset: no dataset.json in it") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read {str(meta_path)!r}: {exc}") from None
    if not isinstance(meta, dict) or meta.get("schema") != DATASET_SCHEMA:
        raise ConfigError(f"{str(meta_path)!r}: expected schema {DATASET_SCHEMA!r}")
    try:
        length, spacing = float(meta["length_m"]), float(meta["spacing_m"])
        camera_file = root / str(meta["camera"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{str(meta_path)!r}: missing or bad field {exc}") from None
    camera = load_camera_model(camera_file)
    base = np.asarray(meta.get("world_from_base", np.eye(4)), dtype=float)
    chain = ChainSpec(length_m=length, spacing_m=spacing, camera=camera, world_from_base=base)
    specs = meta.get("node_specs") or {}
    if specs:
        nodes = list(chain.nodes)
        for key, file in specs.items():
            node = int(key)
            if not 0 <= node < len(nodes):
                raise ConfigError(f"{str(meta_path)!r}: node spec for node {node}, which the chain does not have")
            nodes[node] = load_node_spec(root / file)
        chain = ChainSpec(length, spacing, camera, base, tuple(nodes))
    frames, problems = read_frames(root / str(meta.get("images", "images")), chain, camera)
    return Dataset(chain, frames, problems)


def read_frames(folder: Path, chain: ChainSpec, camera: CameraModel) -> tuple[list[Frame], dict[str, str]]:
    """node_NNN.png files of ``folder`` as Frames; unusable files go to ``problems``."""
    if not folder.is_dir():
        raise ConfigError(f"no image folder {str(folder)!r}")
    frames: list[Frame] = []
    problems: dict[str, str] = {}
    cameras = set(chain.camera_ids())
    for file in sorted(folder.iterdir()):
        match = IMAGE_NAME.match(file.name)
        if not match:
            continue
        node = int(match.group(1))
        if node not in cameras:
            problems[file.name] = f"node {node} has no camera in this chain"
            continue
        bgr = cv2.imread(str(file), cv2.IMREAD_COLOR)
        if bgr is None:
            problems[file.name] = "not a readable image"
            continue
        if bgr.shape[:2] != (camera.height, camera.width):
            problems[file.name] = f"is {bgr.shape[1]}x{bgr.shape[0]}, the camera model is {camera.width}x{camera.height}"
            continue
        frames.append(Frame(node, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), camera))
    if not frames:
        detail = "; ".join(f"{k}: {v}" for k, v in problems.items()) or "no node_NNN.png files"
        raise ConfigError(f"no usable frames in {str(folder)!r} ({detail})")
    for name, why in problems.items():
        log.warning("skipping %s: %s", name, why)
    return frames, problems
