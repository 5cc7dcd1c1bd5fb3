"""Read and write a `NodeSpec` (LED positions, colours, camera pose in the node frame).

The file is YAML (``.yaml``/``.yml``) or JSON (any other suffix), one mapping:

    format: camchain-node-spec
    version: 1
    led_positions_in_node_m: [[x, y, z], [x, y, z], [x, y, z]]   # metres, node frame
    led_colours: [GREEN, GREEN, BLUE]                           # LED order = code order
    node_from_cam: [[...4 values...], x4]   # optical frame in the node frame; null: none
    body_radius_m: 0.03
    body_length_m: 0.12
    led_intensity: 1.0
    calibration: {...}   # optional, free-form (how it was measured); ignored on reading

Readers take a path or a text file object; a bad file raises `ConfigError` naming it.
"""

from __future__ import annotations

import io
import json
import logging
import os
from pathlib import Path
from typing import IO, Any

import numpy as np

from camchain.errors import CamchainError, ConfigError
from camchain.io.files import read_text_bounded, write_text_atomic
from camchain.spec import ChainSpec, LedColour, NodeSpec

log = logging.getLogger(__name__)

FORMAT_NAME = "camchain-node-spec"
FORMAT_VERSION = 1
#: The stated 1-σ fields (`NodeSpec`); optional on reading (older files: the defaults).
SIGMA_KEYS = ("led_sigma_m", "mount_sigma_rad", "mount_sigma_m", "focal_sigma_frac", "principal_sigma_px")
PathOrFile = str | os.PathLike[str] | IO[str]


def node_spec_to_dict(spec: NodeSpec, calibration: dict[str, Any] | None = None) -> dict[str, Any]:
    """Plain data (JSON/YAML-ready) for ``spec``."""
    data: dict[str, Any] = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "led_positions_in_node_m": [[float(v) for v in row] for row in spec.led_positions_in_node],
        "led_colours": [c.name for c in spec.led_colours],
        "node_from_cam": None if spec.node_from_cam is None else [[float(v) for v in row] for row in spec.node_from_cam],
        "body_radius_m": float(spec.body_radius_m),
        "body_length_m": float(spec.body_length_m),
        "led_intensity": float(spec.led_intensity),
        # How well this spec is known (1-σ per axis): the localiser weighs it by these.
        **{k: float(getattr(spec, k)) for k in SIGMA_KEYS},
    }
    if calibration:
        data["calibration"] = calibration
    return data


def node_spec_from_dict(data: Any) -> NodeSpec:
    """The one constructor for file data; `ConfigError` on anything malformed."""
    if not isinstance(data, dict):
        raise ConfigError("node spec must be a mapping")
    if data.get("format", FORMAT_NAME) != FORMAT_NAME:
        raise ConfigError(f"not a node spec (format {data.get('format')!r})")
    version = data.get("version", FORMAT_VERSION)
    if isinstance(version, bool) or not isinstance(version, int):
        raise ConfigError(f"node spec version must be an integer, got {str(version)[:20]!r}")
    if version > FORMAT_VERSION:
        raise ConfigError(f"node spec version {data.get('version')} is newer than this reader ({FORMAT_VERSION})")
    try:
        leds = np.asarray(data["led_positions_in_node_m"], dtype=float)
        colours = tuple(LedColour[str(name).upper()] for name in data["led_colours"])
    except KeyError as exc:
        raise ConfigError(f"node spec: missing or unknown {exc}") from None
    except (TypeError, ValueError):
        raise ConfigError("node spec: led_positions_in_node_m must be 3 rows of 3 numbers") from None
    if not np.all(np.isfinite(leds)):
        raise ConfigError("node spec: led_positions_in_node_m has a non-finite entry")
    pose = data.get("node_from_cam")
    try:
        node_from_cam = None if pose is None else np.asarray(pose, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError("node spec: node_from_cam must be a 4x4 matrix") from None
    if node_from_cam is not None:
        if node_from_cam.shape != (4, 4):
            raise ConfigError(f"node spec: node_from_cam must be 4x4, got {node_from_cam.shape}")
        if not np.all(np.isfinite(node_from_cam)) or np.any(node_from_cam[3] != [0.0, 0.0, 0.0, 1.0]):
            raise ConfigError("node spec: node_from_cam must be finite with last row 0 0 0 1")
        rotation = node_from_cam[:3, :3]
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise ConfigError("node spec: node_from_cam rotation is not a rotation")
    numbers = ("body_radius_m", "body_length_m", "led_intensity") + SIGMA_KEYS
    try:
        kwargs = {k: float(data[k]) for k in numbers if k in data}
    except (TypeError, ValueError):
        raise ConfigError(f"node spec: {', '.join(numbers)} must be numbers") from None
    if not all(np.isfinite(v) and v >= 0 for v in kwargs.values()):
        raise ConfigError(f"node spec: {', '.join(numbers)} must be finite and >= 0")
    return NodeSpec(led_positions_in_node=leds, led_colours=colours, node_from_cam=node_from_cam, **kwargs)


def _is_yaml(name: str) -> bool:
    return Path(name).suffix.lower() in (".yaml", ".yml")


def node_spec_text(spec: NodeSpec, fmt: str = "yaml", calibration: dict[str, Any] | None = None) -> str:
    data = node_spec_to_dict(spec, calibration)
    if fmt == "json":
        return json.dumps(data, indent=2, allow_nan=False) + "\n"
    if fmt != "yaml":
        raise ConfigError(f"node spec format must be yaml or json, got {fmt!r}")
    try:
        import yaml
    except ImportError:  # pragma: no cover - depends on the environment
        raise ConfigError("writing YAML needs PyYAML (pip install pyyaml); or use a .json file") from None
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def save_node_spec(spec: NodeSpec, path: PathOrFile, *, fmt: str | None = None,
                   calibration: dict[str, Any] | None = None) -> None:
    """Write ``spec`` to a path (YAML for .yaml/.yml, else JSON) or a text file object
    (``fmt`` default yaml); ``calibration`` is stored as free-form metadata."""
    if hasattr(path, "write"):
        path.write(node_spec_text(spec, fmt or "yaml", calibration))  # type: ignore[union-attr]
        return
    name = os.fspath(path)  # type: ignore[arg-type]
    text = node_spec_text(spec, fmt or ("yaml" if _is_yaml(name) else "json"), calibration)
    write_text_atomic(name, text, "node spec")


def parse_node_spec(text: str) -> NodeSpec:
    """YAML or JSON text -> NodeSpec (YAML is a superset of JSON)."""
    try:
        data = json.loads(text)
    except ValueError:
        try:
            import yaml
        except ImportError:  # pragma: no cover
            raise ConfigError("reading YAML needs PyYAML (pip install pyyaml)") from None
        data = yaml.safe_load(text)
    return node_spec_from_dict(data)


def load_node_spec(path: PathOrFile) -> NodeSpec:
    """Read a node spec from a path or a text file object (YAML or JSON)."""
    if hasattr(path, "read"):
        text, name = path.read(), str(getattr(path, "name", "<stream>"))  # type: ignore[union-attr]
    else:
        name = os.fspath(path)  # type: ignore[arg-type]
        text = read_text_bounded(name, "node spec")
    try:
        return parse_node_spec(text)
    except CamchainError as exc:
        raise ConfigError(f"{name}: {exc}") from None
    except Exception as exc:  # a YAML syntax error: still the file's fault
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"{name}: cannot parse node spec ({first})") from None


def roundtrip(spec: NodeSpec, fmt: str = "yaml") -> NodeSpec:
    """Write to memory and read back (tests and checks)."""
    buffer = io.StringIO()
    save_node_spec(spec, buffer, fmt=fmt)
    return parse_node_spec(buffer.getvalue())


def chain_with_node_specs(chain: ChainSpec, files: dict[int, str | os.PathLike[str]]) -> ChainSpec:
    """``chain`` with the node specs read from ``files`` (node id -> file) replacing the
    design ones; `ConfigError` for a node id outside the chain."""
    nodes = list(chain.nodes)
    for node_id, path in files.items():
        if not 0 <= node_id < len(nodes):
            raise ConfigError(f"--node-spec: node {node_id} is not in this chain (0..{len(nodes) - 1})")
        spec = load_node_spec(path)
        if node_id == len(nodes) - 1 and spec.has_camera:
            log.info("node %d is the robot: its camera in %s is ignored", node_id, path)
        nodes[node_id] = spec
    return ChainSpec(chain.length_m, chain.spacing_m, chain.camera, chain.world_from_base, tuple(nodes),
                     chain.design)
