"""What a recording shows of one localised frame set (`SceneFrame`), as plain arrays,
and the geometry both viewers' writers share (`camchain.io.rerun_log`,
`camchain.io.mcap_log`).

The writers know nothing of the localiser's types: the CLI fills a `SceneFrame` from a
`camchain.Localisation` (`camchain.cli.recordings`), so this module and the writers
stay in the io layer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from camchain.errors import ConfigError
from camchain.geometry import quat_wxyz_from_matrix
from camchain.spec import ChainSpec, LedColour

#: The covariance ellipsoids are drawn at this many σ (as chain.png's 2-σ ellipses).
ELLIPSOID_SIGMAS = 2.0

#: Display colours (RGB, 0-255) shared by both viewers.
COLOURS = {
    "estimate": (40, 120, 230),
    "truth": (120, 120, 120),
    "link_used": (40, 190, 70),
    "link_unused": (220, 60, 40),
    "triplet": (255, 220, 0),
    "ellipsoid": (40, 120, 230),
    LedColour.RED.name: (255, 40, 40),
    LedColour.GREEN.name: (40, 255, 40),
    LedColour.BLUE.name: (60, 120, 255),
    "": (255, 255, 255),
}


@dataclass(frozen=True)
class CameraView:
    """One node camera's frame as the localiser saw it, and what it found in it.

    node_id : the node whose camera took it
    image_rgb : (H, W, 3) uint8, RGB
    blobs_uv_px : (K, 2) float, the detected LED centroids, pixels (u right, v down)
    blob_colours : K `LedColour` names ("RED", "GREEN", "BLUE"; "" when unread)
    triplets : (identified node id, (3, 2) float pixel centroids) per identified triplet
    """

    node_id: int
    image_rgb: np.ndarray
    blobs_uv_px: np.ndarray
    blob_colours: tuple[str, ...] = ()
    triplets: tuple[tuple[int, np.ndarray], ...] = ()

    def __post_init__(self) -> None:
        uv = np.asarray(self.blobs_uv_px, dtype=float).reshape(-1, 2)
        object.__setattr__(self, "blobs_uv_px", uv)
        if self.blob_colours and len(self.blob_colours) != len(uv):
            raise ConfigError(f"camera view of node {self.node_id}: {len(self.blob_colours)} colours "
                              f"for {len(uv)} blobs")


@dataclass(frozen=True)
class SceneFrame:
    """One localised frame set, for a recording.

    index : the frame's index in the sequence (the ``frame`` timeline)
    chain : the chain spec the localiser used (node specs, camera model)
    result : the frame's camchain.result/1 record (links with reasons, robot error, σ)
    world_from_node : node id -> (4, 4) estimated pose, metres (placed nodes only)
    position_cov_world : node id -> (3, 3) position covariance in the world frame, m²
    views : every camera's frame with its detections and triplets
    capture_time_s : when the frames were taken, s, if known (the ``capture_time`` timeline)
    truth_world_from_node : (N, 4, 4) the simulator's true poses, or None
    tether_points_m : (M, 3) the true tether centreline, or None
    """

    index: int
    chain: ChainSpec
    result: dict[str, Any]
    world_from_node: dict[int, np.ndarray]
    position_cov_world: dict[int, np.ndarray]
    views: tuple[CameraView, ...] = ()
    capture_time_s: float | None = None
    truth_world_from_node: np.ndarray | None = None
    tether_points_m: np.ndarray | None = None

    @property
    def robot(self) -> dict[str, Any]:
        return self.result["robot"]


def node_name(node_id: int) -> str:
    """The name of a node's entity (rerun) and frame (Foxglove): ``node_007``."""
    return f"node_{node_id:03d}"


def quat_xyzw(rotation: np.ndarray) -> list[float]:
    """(3, 3) rotation -> [x, y, z, w], the order both viewers take."""
    w, x, y, z = quat_wxyz_from_matrix(rotation)
    return [float(x), float(y), float(z), float(w)]


def covariance_ellipsoid(cov_m2: np.ndarray, sigmas: float = ELLIPSOID_SIGMAS) -> tuple[np.ndarray, list[float]]:
    """The ellipsoid xᵀ Σ⁻¹ x = sigmas² of a (3, 3) position covariance: its half-axes (3,)
    in metres and its orientation as a quaternion [x, y, z, w].

    Σ = V Λ Vᵀ (eigen-decomposition of the symmetric covariance): the half-axis along
    eigenvector vᵢ is sigmas·√λᵢ (e.g. Bar-Shalom, Li & Kirubarajan 2001, §1.4.15)."""
    cov = np.asarray(cov_m2, dtype=float)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        raise ConfigError(f"a position covariance must be a finite (3, 3) array, got shape {cov.shape}")
    eigenvalues, vectors = np.linalg.eigh(0.5 * (cov + cov.T))
    if np.linalg.det(vectors) < 0:  # a proper rotation: flip one axis
        vectors[:, 0] = -vectors[:, 0]
    return sigmas * np.sqrt(np.clip(eigenvalues, 0.0, None)), quat_xyzw(vectors)


def leds_in_world(frame: SceneFrame, node_id: int) -> np.ndarray:
    """(3, 3) the node's LEDs in the world at its estimated pose, metres."""
    pose = frame.world_from_node[node_id]
    leds = frame.chain.nodes[node_id].led_positions_in_node
    return leds @ pose[:3, :3].T + pose[:3, 3]


def link_segments(frame: SceneFrame) -> dict[bool, list[tuple[dict[str, Any], np.ndarray]]]:
    """The result's links drawable in 3D (both ends placed), by used / unused: each as
    (link record, (2, 3) endpoints: the camera node's and the seen node's positions)."""
    out: dict[bool, list[tuple[dict[str, Any], np.ndarray]]] = {True: [], False: []}
    for link in frame.result["links"]:
        a, b = frame.world_from_node.get(link["from"]), frame.world_from_node.get(link["to"])
        if a is not None and b is not None:
            out[bool(link["used"])].append((link, np.stack([a[:3, 3], b[:3, 3]])))
    return out


def links_markdown(frame: SceneFrame) -> str:
    """Every candidate link of the frame as a markdown table (camera, node, used, reason)."""
    lines = ["| camera | node | used | LEDs | reason |", "|---:|---:|:---:|---:|---|"]
    for link in frame.result["links"]:
        reason = str(link.get("reason", "")).replace("|", "/")
        lines.append(f"| {link['from']} | {link['to']} | {'yes' if link['used'] else 'no'} | "
                     f"{link.get('leds_detected', 0)} | {reason} |")
    return "\n".join(lines)


def encode_png(image_rgb: np.ndarray) -> bytes:
    """The frame as PNG bytes (lossless: what the localiser saw)."""
    import cv2

    ok, png = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ConfigError("could not encode a frame as PNG")
    return png.tobytes()
