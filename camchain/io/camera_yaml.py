"""Read and write a `CameraModel` as OpenCV FileStorage YAML, ROS camera_info YAML or a
Kalibr camchain entry.

- ``opencv``: OpenCV's calibration-sample layout (``image_width``, ``image_height``,
  ``camera_matrix`` and ``distortion_coefficients`` as ``!!opencv-matrix``), read and
  written with `cv2.FileStorage` (PyYAML cannot parse ``%YAML:1.0`` files).
- ``ros``: the `camera_calibration_parsers` layout of ``sensor_msgs/CameraInfo``
  (``camera_matrix``, ``distortion_model: plumb_bob``, ``distortion_coefficients``,
  ``rectification_matrix``, ``projection_matrix``, each ``{rows, cols, data}``).
- ``kalibr``: a camchain YAML (``cam0: {camera_model: pinhole, intrinsics: [fu, fv, pu,
  pv], distortion_model: radtan, distortion_coeffs: [k1, k2, p1, p2], resolution: [w,
  h]}``). Kalibr's radtan has no k3; a non-zero k3 is kept in an extra key
  ``camchain_k3`` that Kalibr ignores (a warning says so).

`load_camera_model` recognises the format from the content. Readers take a path or a
text file object; a bad file raises `ConfigError` naming it.
"""

from __future__ import annotations

import io
import logging
import os
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from camchain.camera import CameraModel
from camchain.errors import CamchainError, ConfigError
from camchain.io.files import read_text_bounded, write_text_atomic

log = logging.getLogger(__name__)

FORMATS = ("opencv", "ros", "kalibr")
MAX_IMAGE_SIDE_PX = 16384  # a camera file claiming more is refused (a frame would not fit in memory)
PathOrFile = str | os.PathLike[str] | IO[str]


def _yaml() -> Any:
    try:
        import yaml
    except ImportError:  # pragma: no cover - depends on the environment
        raise ConfigError("reading/writing ROS and Kalibr YAML needs PyYAML: pip install pyyaml") from None
    return yaml


def _read_text(source: PathOrFile) -> tuple[str, str]:
    """(text, name) from a path or a file object."""
    if hasattr(source, "read"):
        text = source.read()  # type: ignore[union-attr]
        if isinstance(text, bytes):
            text = text.decode("utf-8", errors="replace")
        return text, str(getattr(source, "name", "<stream>"))
    name = os.fspath(source)  # type: ignore[arg-type]
    return read_text_bounded(name, "camera file"), name


# --- format detection -----------------------------------------------------------------
def infer_format(path: str | os.PathLike[str]) -> str:
    """Format from a file name: names with ``kalibr`` or ``camchain`` -> kalibr, with
    ``ros`` or ``camera_info`` -> ros, anything else (``.yaml``, ``.yml``, ``.xml``) ->
    opencv."""
    name = Path(path).name.lower()
    if "kalibr" in name or "camchain" in name:
        return "kalibr"
    if "camera_info" in name or "ros" in name.replace(".", "_").split("_"):
        return "ros"
    return "opencv"


def detect_format(text: str) -> str:
    """Format from the content of a camera file."""
    head = text.lstrip()[:200]
    if head.startswith("%YAML:1.0") or "!!opencv-matrix" in text or head.startswith("<?xml"):
        return "opencv"
    if "camera_matrix" in text and "image_width" in text:
        return "ros"
    if "intrinsics" in text and "camera_model" in text:
        return "kalibr"
    if "camera_matrix" in text:
        return "opencv"
    raise ConfigError("not a camera file in a known format (OpenCV FileStorage, ROS camera_info, Kalibr)")


# --- OpenCV FileStorage --------------------------------------------------------------
#: The 1-σ of each calibrated parameter, in the order calibrateCameraExtended gives them.
STD_KEYS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


def _std_vectors(std: dict[str, float]) -> tuple[list[float], list[float]]:
    """(fx, fy, cx, cy) and (k1, k2, p1, p2, k3) 1-σ from a calibration's ``std``."""
    values = [float(std.get(k, 0.0)) for k in STD_KEYS]
    return values[:4], values[4:]


def opencv_text(model: CameraModel, std: dict[str, float] | None = None) -> str:
    """The model as OpenCV FileStorage YAML text (with ``std``, the calibration's 1-σ as
    ``camera_matrix_std`` (fx fy cx cy) and ``distortion_coefficients_std``)."""
    fs = cv2.FileStorage(".yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("image_width", model.width)
    fs.write("image_height", model.height)
    fs.write("camera_name", model.name or "camera")
    fs.write("camera_matrix", model.K)
    fs.write("distortion_coefficients", model.dist.reshape(1, -1))
    if std:
        intrinsics, distortion = _std_vectors(std)
        fs.write("camera_matrix_std", np.array([intrinsics]))
        fs.write("distortion_coefficients_std", np.array([distortion]))
    return fs.releaseAndGetString()


def parse_opencv(text: str) -> dict[str, Any]:
    """OpenCV FileStorage text -> plain data (width, height, K, dist, name)."""
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except cv2.error as exc:
        raise ConfigError(f"unreadable OpenCV FileStorage: {exc.err}") from None
    try:
        K = fs.getNode("camera_matrix").mat()
        dist = fs.getNode("distortion_coefficients").mat()
        width = fs.getNode("image_width").real()
        height = fs.getNode("image_height").real()
        name_node = fs.getNode("camera_name")
        name = name_node.string() if not name_node.empty() else ""
    finally:
        fs.release()
    if K is None or np.asarray(K).shape != (3, 3):
        raise ConfigError("OpenCV file has no 3x3 camera_matrix")
    if not width or not height:
        raise ConfigError("OpenCV file has no image_width / image_height")
    dist = np.zeros(5) if dist is None else np.asarray(dist, dtype=float).ravel()
    return {"width": int(width), "height": int(height), "K": np.asarray(K, dtype=float), "dist": dist, "name": name}


# --- ROS camera_info -------------------------------------------------------------------
def _matrix(rows: int, cols: int, values: np.ndarray) -> dict[str, Any]:
    return {"rows": rows, "cols": cols, "data": [float(x) for x in np.asarray(values).ravel()]}


def ros_text(model: CameraModel, std: dict[str, float] | None = None) -> str:
    """The model as ROS camera_info YAML text (plumb_bob, monocular: R = I, P = [K | 0]);
    ``std`` adds ``camera_matrix_std`` / ``distortion_coefficients_std`` (camera_info has
    no field for them; ROS's parsers skip keys they do not know)."""
    projection = np.hstack([model.K, np.zeros((3, 1))])
    data = {
        "image_width": model.width,
        "image_height": model.height,
        "camera_name": model.name or "camera",
        "camera_matrix": _matrix(3, 3, model.K),
        "distortion_model": "plumb_bob",
        "distortion_coefficients": _matrix(1, 5, model.dist[:5]),
        "rectification_matrix": _matrix(3, 3, np.eye(3)),
        "projection_matrix": _matrix(3, 4, projection),
    }
    if std:
        intrinsics, distortion = _std_vectors(std)
        data["camera_matrix_std"] = _matrix(1, 4, np.array(intrinsics))
        data["distortion_coefficients_std"] = _matrix(1, 5, np.array(distortion))
    return _yaml().safe_dump(data, sort_keys=False, default_flow_style=None)


def _ros_matrix(data: dict[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        values = np.asarray(data[key]["data"], dtype=float)
        return values.reshape(shape) if shape else values
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"ROS camera_info: bad or missing {key}") from None


def parse_ros(text: str) -> dict[str, Any]:
    data = _yaml().safe_load(text)
    if not isinstance(data, dict):
        raise ConfigError("ROS camera_info: not a YAML mapping")
    model = data.get("distortion_model", "plumb_bob")
    if model not in ("plumb_bob", "rational_polynomial"):
        raise ConfigError(f"ROS camera_info: unsupported distortion_model {model!r}")
    try:
        width, height = int(data["image_width"]), int(data["image_height"])
    except (KeyError, TypeError, ValueError):
        raise ConfigError("ROS camera_info: bad or missing image_width / image_height") from None
    return {
        "width": width,
        "height": height,
        "K": _ros_matrix(data, "camera_matrix", (3, 3)),
        "dist": _ros_matrix(data, "distortion_coefficients", ()),
        "name": str(data.get("camera_name", "")),
    }


# --- Kalibr camchain ---------------------------------------------------------------------
def kalibr_text(model: CameraModel, camera: str = "cam0", rostopic: str = "/cam0/image_raw",
                std: dict[str, float] | None = None) -> str:
    """The model as a Kalibr camchain YAML with one entry ``camera`` (``std`` as
    ``camchain_intrinsics_std`` / ``camchain_distortion_std``, which Kalibr ignores)."""
    k1, k2, p1, p2, k3 = (float(x) for x in model.dist[:5])
    entry: dict[str, Any] = {
        "camera_model": "pinhole",
        "intrinsics": [float(model.fx), float(model.fy), float(model.cx), float(model.cy)],
        "distortion_model": "radtan",
        "distortion_coeffs": [k1, k2, p1, p2],
        "resolution": [model.width, model.height],
        "rostopic": rostopic,
    }
    if k3 != 0.0:
        log.warning("Kalibr radtan has no k3: k3 = %.6g is kept as camchain_k3, which Kalibr ignores", k3)
        entry["camchain_k3"] = k3
    if model.name:
        entry["camchain_name"] = model.name
    if std:
        entry["camchain_intrinsics_std"], entry["camchain_distortion_std"] = _std_vectors(std)
    return _yaml().safe_dump({camera: entry}, sort_keys=False, default_flow_style=None)


def parse_kalibr(text: str, camera: str | None = None) -> dict[str, Any]:
    data = _yaml().safe_load(text)
    if not isinstance(data, dict) or not data:
        raise ConfigError("Kalibr camchain: not a YAML mapping")
    if camera is None:
        camera = sorted(k for k in data if isinstance(data[k], dict))[0] if any(
            isinstance(v, dict) for v in data.values()
        ) else ""
    entry = data.get(camera)
    if not isinstance(entry, dict):
        raise ConfigError(f"Kalibr camchain: no camera entry {camera!r}")
    if entry.get("camera_model", "pinhole") != "pinhole":
        raise ConfigError(f"Kalibr camchain: unsupported camera_model {entry.get('camera_model')!r}")
    if entry.get("distortion_model", "radtan") not in ("radtan", "none"):
        raise ConfigError(f"Kalibr camchain: unsupported distortion_model {entry.get('distortion_model')!r}")
    try:
        fx, fy, cx, cy = (float(x) for x in entry["intrinsics"])
        width, height = (int(x) for x in entry["resolution"])
        coeffs = [float(x) for x in entry.get("distortion_coeffs", [0.0, 0.0, 0.0, 0.0])]
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"Kalibr camchain: bad intrinsics / resolution / distortion_coeffs in {camera}") from None
    if len(coeffs) != 4:
        raise ConfigError(f"Kalibr camchain: radtan needs 4 distortion_coeffs, got {len(coeffs)}")
    dist = np.array(coeffs + [float(entry.get("camchain_k3", 0.0))])
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return {"width": width, "height": height, "K": K, "dist": dist, "name": str(entry.get("camchain_name", ""))}


# --- public API ----------------------------------------------------------------------------
def _build(data: dict[str, Any]) -> CameraModel:
    """The one constructor every reader feeds."""
    K = np.asarray(data["K"], dtype=float)
    width, height = int(data["width"]), int(data["height"])
    if not (0 < width <= MAX_IMAGE_SIDE_PX and 0 < height <= MAX_IMAGE_SIDE_PX):
        raise ConfigError(f"image size {width}x{height} is out of range (1..{MAX_IMAGE_SIDE_PX} px per side)")
    if not np.all(np.isfinite(K)):
        raise ConfigError("camera matrix has a non-finite entry")
    if abs(K[0, 1]) > 1e-9 or not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise ConfigError("camera matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)")
    dist = np.asarray(data["dist"], dtype=float).ravel()
    if dist.size > 5 and np.any(dist[5:] != 0.0):
        raise ConfigError(f"only the 5-coefficient OpenCV model is supported, got {dist.size} non-zero terms")
    if dist.size > 5:
        dist = dist[:5]
    return CameraModel(
        width=width, height=height,
        fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
        dist=dist, name=data.get("name", ""),
    )


def camera_model_text(model: CameraModel, fmt: str, std: dict[str, float] | None = None) -> str:
    """The model as text in ``fmt`` (one of `FORMATS`), with the calibration's 1-σ per
    parameter (``std``: fx, fy, cx, cy, k1, k2, p1, p2, k3) if given."""
    writers = {"opencv": opencv_text, "ros": ros_text, "kalibr": kalibr_text}
    if fmt not in writers:
        raise ConfigError(f"camera file format must be one of {FORMATS}, got {fmt!r}")
    return writers[fmt](model, std=std)


def save_camera_model(model: CameraModel, path: PathOrFile, fmt: str | None = None,
                      std: dict[str, float] | None = None) -> str:
    """Write ``model`` (and ``std``, its calibration's 1-σ per parameter) to ``path`` (a
    path or a text file object); returns the format.

    ``fmt`` is "opencv", "ros" or "kalibr"; None infers it from the file name
    (`infer_format`; a file object without a name gets opencv).
    """
    if fmt is None:
        name = getattr(path, "name", None) if hasattr(path, "write") else path
        fmt = infer_format(name) if isinstance(name, (str, os.PathLike)) else "opencv"
    write_text_atomic(path, camera_model_text(model, fmt, std), "camera file")
    return fmt


def parse_camera_model(text: str, fmt: str | None = None, camera: str | None = None) -> CameraModel:
    """Camera file text -> `CameraModel` (``fmt`` detected when None)."""
    fmt = fmt or detect_format(text)
    if fmt == "opencv":
        data = parse_opencv(text)
    elif fmt == "ros":
        data = parse_ros(text)
    elif fmt == "kalibr":
        data = parse_kalibr(text, camera)
    else:
        raise ConfigError(f"camera file format must be one of {FORMATS}, got {fmt!r}")
    return _build(data)


def load_camera_model(path: PathOrFile, fmt: str | None = None, camera: str | None = None) -> CameraModel:
    """Read a camera model in any of the three formats (detected from the content).

    Parameters
    ----------
    path : a path or a text file object
    fmt : force a format instead of detecting it
    camera : Kalibr only: which entry (default the first ``camN``)

    Raises
    ------
    ConfigError
        naming the file, when it is missing, malformed or in an unknown format.
    """
    text, name = _read_text(path)
    try:
        return parse_camera_model(text, fmt, camera)
    except CamchainError as exc:
        raise ConfigError(f"{name}: {exc}") from None
    except Exception as exc:  # a YAML parser error, a cv2 error: still the file's fault
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"{name}: cannot parse camera file ({first})") from None


def roundtrip(model: CameraModel, fmt: str) -> CameraModel:
    """Write ``model`` in ``fmt`` to memory and read it back (for tests and checks)."""
    buffer = io.StringIO()
    save_camera_model(model, buffer, fmt)
    return parse_camera_model(buffer.getvalue(), fmt)
