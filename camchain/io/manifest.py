"""A dataset's manifest: DIR/dataset.json (written by ``camchain run --out``) or a
DIR/dataset.yaml a person writes by hand, read into a `Manifest`.

The minimum by hand (YAML or JSON; every path relative to DIR)::

    length_m: 6.0            # tether length from the base node to the robot, m
    spacing_m: 1.0           # arc length between nodes, m
    camera: camera.yaml      # the node cameras' model (camchain calib intrinsics)
    images:                  # which image is which node's camera
      0: base.jpg
      1: IMG_0101.jpg

What is left out takes its default, and the manifest says which it took (`Manifest.defaults`):
``schema`` camchain.dataset/1; ``camera`` camera.yaml; ``images`` the folder
``images`` with files node_NNN.png / .jpg (NNN = node id); ``world_from_base``
the identity (node 0 at the world's origin); ``node_design`` ring28 (the LED layout of
every node, `camchain.spec.NODE_DESIGNS`: the thesis's node, `LEGACY_DESIGN`, whatever
the default; ``camchain run`` always names it); ``node_specs`` none (every node built
to the design). A key the format does not have is refused when it looks like a misspelt
known key (named, with the nearest one); any other is ignored with a warning (another
tool's note), and ``camchain dataset check`` reports every one.

Every problem is collected (`parse_manifest`), so ``camchain dataset check`` can list
them all; `load_manifest` raises them as one `ConfigError` naming the file.
"""

from __future__ import annotations

import difflib
import json
import logging
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from camchain.errors import ConfigError
from camchain.io.files import MAX_TEXT_FILE_BYTES, read_text_bounded
from camchain.spec import LEGACY_DESIGN, NODE_DESIGNS

log = logging.getLogger(__name__)

DATASET_SCHEMA = "camchain.dataset/1"
MANIFEST_NAMES = ("dataset.json", "dataset.yaml", "dataset.yml")
IMAGE_NAME = re.compile(r"^node_([0-9]{1,6})\.(png|jpe?g)$", re.IGNORECASE)
NODE_KEY = re.compile(r"^[0-9]{1,6}$")
# What a chain may be: beyond these a run or dataset is refused (memory and time grow with the node count).
MAX_NODES = 1000
MAX_TETHER_LENGTH_M = 2000.0
RIGID_TOLERANCE = 1e-6  # orthonormality and det of a pose's rotation
KNOWN_KEYS = ("schema", "length_m", "spacing_m", "camera", "images", "world_from_base", "node_design",
              "node_specs", "aiding", "capture_times_s", "sequence", "description")
ALLOW_HINT = "; pass --allow-outside to allow it"


@dataclass
class Manifest:
    """A parsed manifest. ``images`` is a folder to scan for node_NNN images or, from a
    hand-written mapping, node id -> file; ``defaults`` says which defaults were taken."""

    path: Path
    length_m: float
    spacing_m: float
    node_count: int
    camera_file: Path
    world_from_base: np.ndarray
    design: str
    node_spec_files: dict[int, Path]
    images: Path | dict[int, Path]
    aiding: Any = None
    defaults: list[str] = field(default_factory=list)
    capture_times_s: dict[int, float] = field(default_factory=dict)
    # A sequence's frame sets, oldest first: (images, capture times) each; empty for one set.
    sequence: list[tuple[Path | dict[int, Path], dict[int, float]]] = field(default_factory=list)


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


def member_path(root: Path, value: Any, key: str, *, allow_outside: bool = False) -> Path:
    """The file or folder ``value`` (from the manifest's ``key``) names, relative to
    ``root``; `ConfigError` for a non-string, an absolute path, a ``..`` component or a
    symlink leading out of ``root`` (unless ``allow_outside``)."""
    if not isinstance(value, str) or not value.strip() or "\0" in value:
        raise ConfigError(f"{key} must be a relative path (a non-empty string), got {str(value)[:40]!r}")
    relative = Path(value)
    if not allow_outside:
        if relative.is_absolute() or relative.drive:
            raise ConfigError(f"{key} {value!r} is an absolute path; paths in a dataset are relative to its "
                              f"folder{ALLOW_HINT}")
        if ".." in relative.parts:
            raise ConfigError(f"{key} {value!r} leads out of the dataset folder ('..'){ALLOW_HINT}")
    full = root / relative
    if not allow_outside and not inside(full, root):
        raise ConfigError(f"{key} {value!r} leads out of the dataset folder (through a symlink){ALLOW_HINT}")
    return full


def inside(path: Path, root: Path) -> bool:
    """True if ``path``, symlinks resolved, lies in ``root``."""
    real_root = os.path.realpath(root)
    return os.path.commonpath([os.path.realpath(path), real_root]) == real_root


# --- reading -----------------------------------------------------------------------------
def find_manifest(root: Path) -> Path:
    """DIR's manifest file; `ConfigError` when there is none or more than one."""
    found = [root / name for name in MANIFEST_NAMES if (root / name).exists() or (root / name).is_symlink()]
    if not found:
        if not root.is_dir():
            raise ConfigError(f"{str(root)!r} is not a dataset folder")
        raise ConfigError(f"{str(root)!r} is not a dataset: no dataset.json (or dataset.yaml) in it")
    if len(found) > 1:
        raise ConfigError(f"{str(root)!r} has {len(found)} manifests ({', '.join(p.name for p in found)}); keep one")
    return found[0]


def read_manifest(root: Path, allow_outside: bool = False) -> tuple[dict[str, Any], Path]:
    """The manifest's plain data and its path (YAML or JSON by its name)."""
    path = find_manifest(root)
    if not allow_outside and not inside(path, root):
        raise ConfigError(f"{str(path)!r} is a symlink out of the dataset folder{ALLOW_HINT}")
    text = read_text_bounded(path, "dataset manifest", MAX_TEXT_FILE_BYTES)
    if path.suffix == ".json":
        try:
            meta = json.loads(text)
        except (ValueError, RecursionError) as exc:
            raise ConfigError(f"{str(path)!r} is not valid JSON: {str(exc)[:80]}") from None
    else:
        import yaml

        try:
            meta = yaml.safe_load(text)
        except (yaml.YAMLError, RecursionError) as exc:
            raise ConfigError(f"{str(path)!r} is not valid YAML: {' '.join(str(exc).split())[:120]}") from None
    if not isinstance(meta, dict):
        raise ConfigError(f"{str(path)!r} must be a mapping of keys (length_m, spacing_m, camera, images, ...), "
                          f"got a {type(meta).__name__}")
    return meta, path


def load_manifest(root: str | os.PathLike[str], *, allow_outside: bool = False) -> Manifest:
    """The manifest of dataset folder ``root``; `ConfigError` naming the file, with every
    problem found."""
    manifest, problems, path = parse_manifest(Path(root), allow_outside=allow_outside, strict=False)
    if problems or manifest is None:
        raise ConfigError(f"{str(path)!r}: " + "; ".join(problems))
    return manifest


def parse_manifest(root: Path, *, allow_outside: bool = False,
                   strict: bool = True) -> tuple[Manifest | None, list[str], Path]:
    """(manifest or None, every problem found, the manifest's path). `ConfigError` only
    when there is no manifest to read at all. A key the format does not have is a
    problem; unless ``strict``, only when it looks like a misspelt known key (others,
    say another tool's notes, are logged and ignored)."""
    meta, path = read_manifest(root, allow_outside)
    problems: list[str] = []
    defaults: list[str] = []

    def take(parse: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return parse(*args, **kwargs)
        except ConfigError as exc:
            problems.append(str(exc))
            return None

    for key in (k for k in meta if k not in KNOWN_KEYS):
        if strict or difflib.get_close_matches(str(key), KNOWN_KEYS, n=1):
            problems.append(_unknown_key(key))
        else:
            log.warning("%s: ignoring key %r, which the dataset format does not have", path.name, str(key)[:30])
    schema = meta.get("schema")
    if schema is None:
        defaults.append(f"schema {DATASET_SCHEMA}")
    elif schema != DATASET_SCHEMA:
        problems.append(f"expected schema {DATASET_SCHEMA!r}, got {str(schema)[:40]!r}")
    length, spacing = take(_number, meta, "length_m"), take(_number, meta, "spacing_m")
    count = take(check_chain_size, length, spacing) if length is not None and spacing is not None else None
    camera = take(member_path, root, _given(meta, "camera", "camera.yaml", defaults), "camera", allow_outside=allow_outside)
    base_value = meta.get("world_from_base")
    if base_value is None:
        defaults.append("world_from_base the identity (node 0 at the world's origin)")
    base = np.eye(4) if base_value is None else take(check_rigid_pose, base_value, "world_from_base")
    design = _given(meta, "node_design", LEGACY_DESIGN, defaults, "the LED layout of every node")
    if not isinstance(design, str) or design not in NODE_DESIGNS:
        problems.append(f"unknown node design {str(design)[:20]!r}; choose one of {', '.join(NODE_DESIGNS)}")
    specs = take(node_spec_files, root, meta.get("node_specs"), count, allow_outside)
    if meta.get("node_specs") is None:
        defaults.append("node_specs none (every node built to the design)")
    images = take(images_entry, root, _given(meta, "images", "images", defaults, "node_NNN.png / .jpg"), count,
                  allow_outside)
    times = take(capture_times, meta.get("capture_times_s"), count)
    sequence = take(sequence_entry, root, meta.get("sequence"), count, allow_outside)
    if problems:
        return None, problems, path
    return Manifest(path, length, spacing, count, camera, base, design, specs, images, meta.get("aiding"),
                    defaults, times or {}, sequence or []), [], path


def sequence_entry(root: Path, value: Any, node_count: int | None,
                   allow_outside: bool) -> list[tuple[Path | dict[int, Path], dict[int, float]]]:
    """The optional ``sequence``: a list of frame sets, oldest first, each a mapping with
    ``images`` (as the top-level key) and optional ``capture_times_s``."""
    if value is None:
        return []
    if not isinstance(value, list) or not value:
        raise ConfigError(f"sequence must be a non-empty list of frame sets, got {str(value)[:40]!r}")
    out = []
    for k, entry in enumerate(value):
        if not isinstance(entry, dict) or "images" not in entry or set(entry) - {"images", "capture_times_s"}:
            raise ConfigError(f"sequence[{k}] must be a mapping with 'images' and optional 'capture_times_s', "
                              f"got {str(entry)[:60]!r}")
        try:
            out.append((images_entry(root, entry["images"], node_count, allow_outside),
                        capture_times(entry.get("capture_times_s"), node_count)))
        except ConfigError as exc:
            raise ConfigError(f"sequence[{k}]: {exc}") from None
    return out


def capture_times(value: Any, node_count: int | None) -> dict[int, float]:
    """node id -> capture time, s, from the manifest's optional ``capture_times_s``."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"capture_times_s must be a mapping of node id to seconds, got a {type(value).__name__}")
    times = {}
    for key, seconds in value.items():
        node = node_id(key, "capture_times_s", node_count)
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not math.isfinite(seconds):
            raise ConfigError(f"capture_times_s[{key}] must be a finite number of seconds, got {str(seconds)[:20]!r}")
        times[node] = float(seconds)
    return times


def _given(meta: dict[str, Any], key: str, default: str, defaults: list[str], note: str = "") -> Any:
    if key in meta and meta[key] is not None:
        return meta[key]
    defaults.append(f"{key} {default}" + (f" ({note})" if note else ""))
    return default


def _unknown_key(key: Any) -> str:
    near = difflib.get_close_matches(str(key), KNOWN_KEYS, n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    return f"unknown key {str(key)[:30]!r}{hint}; the keys are {', '.join(KNOWN_KEYS)}"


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


def node_id(key: Any, what: str, node_count: int | None) -> int:
    """A node id from a manifest key (a YAML int or a JSON digit string), in the chain."""
    text = str(key) if isinstance(key, int) and not isinstance(key, bool) else key
    if not isinstance(text, str) or not NODE_KEY.match(text):
        raise ConfigError(f"{what} key {str(key)[:20]!r} is not a node id")
    node = int(text)
    if node_count is not None and not 0 <= node < node_count:
        raise ConfigError(f"{what} for node {node}, which the chain (0..{node_count - 1}) does not have")
    return node


def node_spec_files(root: Path, specs: Any, node_count: int | None, allow_outside: bool) -> dict[int, Path]:
    """node id -> node spec file from the manifest's ``node_specs`` mapping."""
    if specs is None:
        return {}
    if not isinstance(specs, dict):
        raise ConfigError(f"node_specs must be a mapping of node id to file, got a {type(specs).__name__}")
    files: dict[int, Path] = {}
    for key, file in specs.items():
        node = node_id(key, "node_specs", node_count)
        files[node] = member_path(root, file, f"node_specs[{key}]", allow_outside=allow_outside)
    return files


def images_entry(root: Path, value: Any, node_count: int | None, allow_outside: bool) -> Path | dict[int, Path]:
    """The manifest's ``images``: a folder (a string) or node id -> file (a mapping)."""
    if isinstance(value, dict):
        files: dict[int, Path] = {}
        for key, file in value.items():
            node = node_id(key, "images", node_count)
            if node in files:
                raise ConfigError(f"images names node {node} twice")
            files[node] = member_path(root, file, f"images[{key}]", allow_outside=allow_outside)
        if not files:
            raise ConfigError("images is an empty mapping; name one image per node camera")
        return files
    if not isinstance(value, str):
        raise ConfigError(f"images must be a folder (a string) or a mapping of node id to image file, "
                          f"got a {type(value).__name__}")
    return member_path(root, value, "images", allow_outside=allow_outside)


def scan_image_folder(folder: Path) -> dict[int, Path]:
    """node id -> its node_NNN.png / .jpg in ``folder``; `ConfigError` when two files
    claim one node or the folder cannot be listed."""
    if not folder.is_dir():
        raise ConfigError(f"no image folder {str(folder)!r}")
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


def node_image_files(root: str | os.PathLike[str]) -> dict[int, Path]:
    """node id -> image file of dataset folder ``root`` (its manifest's ``images``),
    without checking the rest of the manifest; `ConfigError` when there is none."""
    meta, _ = read_manifest(Path(root))
    entry = images_entry(Path(root), meta.get("images", "images"), None, False)
    return dict(entry) if isinstance(entry, dict) else scan_image_folder(entry)
