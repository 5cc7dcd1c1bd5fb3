"""Imperfect hardware: every simulated node differs from its design (or calibration) by
manufacturing and calibration error, drawn per node; the localiser keeps the nominal
spec. ``camchain run --hardware-error
LED_MM,MOUNT_DEG,MOUNT_MM[,CLAMP_MM,ROLL_DEG[,FOCAL_PCT,PRINCIPAL_PX]]`` (0 = perfect).

Defaults (the accuracy issue's realistic figures where it gives them): each LED 0.5 mm
(per axis), each camera mount 0.2° (per axis, a rotation vector) and 0.5 mm (per
axis); and, our own guesses for a hand-fitted clamp, the node's position along the
tether 5 mm and its roll about the tether 1°; each camera's focal length 0.3 % and
principal point 1 px (per axis) off the calibration every frame claims
(`built_cameras`; the renderer draws each node through its own). The base node's clamp
is surveyed, so it has no clamp or roll error.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from camchain.camera import CameraModel
from camchain.errors import ConfigError
from camchain.geometry import make_pose, rotation_from_rotvec
from camchain.spec import ChainSpec

MAX_LED_MM, MAX_MOUNT_DEG, MAX_MOUNT_MM, MAX_CLAMP_MM, MAX_ROLL_DEG = 20.0, 10.0, 20.0, 100.0, 30.0
MAX_FOCAL_PCT, MAX_PRINCIPAL_PX = 5.0, 20.0


@dataclass(frozen=True)
class HardwareError:
    """1-σ per axis of each node's deviation from its spec."""

    led_mm: float = 0.5
    mount_deg: float = 0.2
    mount_mm: float = 0.5
    clamp_mm: float = 5.0
    roll_deg: float = 1.0
    focal_pct: float = 0.3
    principal_px: float = 1.0

    def __post_init__(self) -> None:
        for name, value, top in (("LED", self.led_mm, MAX_LED_MM), ("mount angle", self.mount_deg, MAX_MOUNT_DEG),
                                 ("mount offset", self.mount_mm, MAX_MOUNT_MM), ("clamp", self.clamp_mm, MAX_CLAMP_MM),
                                 ("roll", self.roll_deg, MAX_ROLL_DEG), ("focal length", self.focal_pct, MAX_FOCAL_PCT),
                                 ("principal point", self.principal_px, MAX_PRINCIPAL_PX)):
            if not (np.isfinite(value) and 0 <= value <= top):
                raise ConfigError(f"--hardware-error: the {name} σ must be in [0, {top:g}], got {value:g}")

    @classmethod
    def parse(cls, text: str) -> HardwareError:
        """"0.5,0.2,0.5[,5,1[,0.3,1]]" (LED mm, mount °, mount mm[, clamp mm, roll °[, focal
        %, principal point px]]; what is left out is 0), "default", or "0" (perfect)."""
        text = str(text).strip().lower()
        if text == "default":
            return cls()
        if text in ("0", "none", "perfect"):
            return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        parts = text.split(",")
        if len(parts) not in (3, 5, 7):
            raise ConfigError("--hardware-error must be LED_MM,MOUNT_DEG,MOUNT_MM[,CLAMP_MM,ROLL_DEG[,FOCAL_PCT,"
                              f"PRINCIPAL_PX]], 'default' or 0, got {text!r}")
        parts += ["0"] * (7 - len(parts))
        try:
            return cls(*(float(p) for p in parts))
        except ValueError:
            raise ConfigError(f"--hardware-error: not numbers: {text!r}") from None

    @property
    def perfect(self) -> bool:
        return all(v == 0 for v in dataclasses.astuple(self))

    def to_json(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def built_chain(chain: ChainSpec, error: HardwareError, rng: np.random.Generator) -> ChainSpec:
    """The chain as built: each node's LEDs moved and camera mount turned and shifted by
    a draw of ``error`` (from ``rng``, node by node); the base node included, the
    design kept for everything else."""
    if error.led_mm == 0 and error.mount_deg == 0 and error.mount_mm == 0:
        return chain
    nodes = []
    for spec in chain.nodes:
        leds = spec.led_positions_in_node + rng.normal(0.0, error.led_mm * 1e-3, size=(3, 3))
        mount = spec.node_from_cam
        turn = rng.normal(0.0, np.deg2rad(error.mount_deg), size=3)
        shift = rng.normal(0.0, error.mount_mm * 1e-3, size=3)
        if mount is not None:
            mount = mount @ make_pose(rotation_from_rotvec(turn), shift)
        nodes.append(dataclasses.replace(spec, led_positions_in_node=leds, node_from_cam=mount))
    return dataclasses.replace(chain, nodes=tuple(nodes))


def clamp_errors(node_count: int, error: HardwareError, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(N,) each node's true position along the tether minus its design, m, and (N,) its
    roll about the tether, rad; zero for the surveyed base."""
    offsets = rng.normal(0.0, error.clamp_mm * 1e-3, size=node_count)
    roll = rng.normal(0.0, np.deg2rad(error.roll_deg), size=node_count)
    offsets[0] = roll[0] = 0.0
    return offsets, roll


def built_cameras(chain: ChainSpec, error: HardwareError, rng: np.random.Generator) -> dict[int, CameraModel]:
    """Node id -> that node's camera as built: ``chain.camera`` with its focal length
    scaled by 1 + δ (δ ~ N(0, focal %), fx and fy alike: one lens) and its principal
    point moved by N(0, principal px) per axis, drawn node by node from ``rng``; empty
    when both σ are 0."""
    if error.focal_pct == 0 and error.principal_px == 0:
        return {}
    camera = chain.camera
    cameras = {}
    for node_id in chain.camera_ids():
        scale = 1.0 + rng.normal(0.0, error.focal_pct / 100.0)
        du, dv = rng.normal(0.0, error.principal_px, size=2)
        cameras[node_id] = dataclasses.replace(
            camera, fx=camera.fx * scale, fy=camera.fy * scale, cx=camera.cx + du, cy=camera.cy + dv,
            name=f"{camera.name} (node {node_id} as built)")
    return cameras
