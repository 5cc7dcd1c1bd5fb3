"""Aiding sensors beyond the cameras (data model): what each reads and how well.

``camchain run --aiding accel,depth,heading,chord`` (default: none, cameras only). The
localiser gets `AidingReadings` (no truth) and knows each sensor's stated 1-σ, the
quadrature sum of its noise and the spread of its per-node bias (it does not know the
bias itself). The simulator (`render.sensors`) draws the readings with the noise and
bias figures below; `camchain.graph.aiding.aiding_factors` turns them into factors.

Sensor figures (1-σ; our choices, each for a part one would buy):
- accel: a MEMS accelerometer per node (e.g. ADXL355 / BMI088 class), tilt from the
  static gravity direction. Noise 0.2° per axis (the averaged reading's white noise
  is < 0.01°; the rest is the tether's sway while the frame is taken); per-node bias
  0.25° per axis (≈ 4.4 mg residual offset and sensor-to-node misalignment after a
  six-position calibration, with temperature drift). Stated 0.32°.
- depth: a pressure sensor per node and on the robot (MS5837-30BA class: 0.2 mbar ≈
  2 mm resolution). Depth below the surveyed base, Δz = Δp/(ρ·g), ρ = 1000 kg/m³
  (the vessel holds fresh water; temperature and boron change ρ by < 0.5 %), g =
  9.81 m/s². Noise 3 mm (resolution, surface waves, flow); per-node bias 10 mm (offset
  left after zeroing all sensors together before deployment, and drift); scale 0.5 %
  of the depth difference (the unknown ρ). Stated ≈ 1.04 cm plus the scale term.
- heading: the robot's own gyro heading, aligned with the base at deployment
  (a magnetometer is useless in a steel vessel). Noise 0.2°; drift since alignment,
  drawn once per run, 1.5° (a tactical-grade MEMS gyro, ~ 3°/h bias instability
  for half an hour). Stated 1.51°.
- chord: no sensor, physics: the tether between two nodes is not longer than their
  arc length, so their distance is ≤ it. Softness 7 mm: two clamps placed to 5 mm
  each (√2·5 mm) and < 1 mm of stretch per metre.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camchain.errors import ConfigError, parse_choice


class AidingKind(str, enum.Enum):
    ACCEL = "accel"
    DEPTH = "depth"
    HEADING = "heading"
    CHORD = "chord"


def parse_aiding(text: str | Iterable[str | AidingKind] | None) -> tuple[AidingKind, ...]:
    """"accel,depth" (or a sequence of names) -> the kinds, in the canonical order;
    "", "none" or None -> (); "all" -> every kind. Unknown names: `ConfigError`."""
    if text is None:
        return ()
    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else list(text)
    names = [n for n in names if not (isinstance(n, str) and n.lower() in ("", "none"))]
    if any(isinstance(n, str) and n.lower() == "all" for n in names):
        return tuple(AidingKind)
    kinds = {parse_choice(AidingKind, n, "aiding sensor", normalise=lambda v: str(v).lower()) for n in names}
    return tuple(k for k in AidingKind if k in kinds)


@dataclass(frozen=True)
class SensorModel:
    """Each sensor's noise and per-node (per-run for heading) bias, 1-σ, SI units."""

    accel_noise_rad: float = math.radians(0.2)
    accel_bias_rad: float = math.radians(0.25)
    depth_noise_m: float = 0.003
    depth_bias_m: float = 0.010
    depth_scale: float = 0.005  # relative error of ρ·g: Δz_read = Δz·(1 + ε)
    heading_noise_rad: float = math.radians(0.2)
    heading_bias_rad: float = math.radians(1.5)
    chord_sigma_m: float = 0.007

    def __post_init__(self) -> None:
        for name in ("accel_noise_rad", "accel_bias_rad", "depth_noise_m", "depth_bias_m", "depth_scale",
                     "heading_noise_rad", "heading_bias_rad"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"sensor model: {name} must be ≥ 0, got {value!r}")
        if not (np.isfinite(self.chord_sigma_m) and self.chord_sigma_m > 0):
            raise ConfigError(f"sensor model: chord_sigma_m must be > 0, got {self.chord_sigma_m!r}")

    @property
    def accel_sigma_rad(self) -> float:
        return math.hypot(self.accel_noise_rad, self.accel_bias_rad)

    def depth_sigma_m(self, depth_below_base_m: float) -> float:
        return math.sqrt(self.depth_noise_m**2 + self.depth_bias_m**2 + (self.depth_scale * depth_below_base_m) ** 2)

    @property
    def heading_sigma_rad(self) -> float:
        return math.hypot(self.heading_noise_rad, self.heading_bias_rad)

    def to_json(self, kinds: Sequence[AidingKind]) -> dict[str, dict[str, float]]:
        """The stated σ of each kind used (degrees and millimetres, as named)."""
        out: dict[str, dict[str, float]] = {}
        if AidingKind.ACCEL in kinds:
            out["accel"] = {"noise_deg": math.degrees(self.accel_noise_rad), "bias_deg": math.degrees(self.accel_bias_rad),
                            "stated_sigma_deg": math.degrees(self.accel_sigma_rad)}
        if AidingKind.DEPTH in kinds:
            out["depth"] = {"noise_mm": self.depth_noise_m * 1e3, "bias_mm": self.depth_bias_m * 1e3,
                            "scale_percent": self.depth_scale * 100, "stated_sigma_mm_at_0m": self.depth_sigma_m(0) * 1e3}
        if AidingKind.HEADING in kinds:
            out["heading"] = {"noise_deg": math.degrees(self.heading_noise_rad),
                              "bias_deg": math.degrees(self.heading_bias_rad),
                              "stated_sigma_deg": math.degrees(self.heading_sigma_rad)}
        if AidingKind.CHORD in kinds:
            out["chord"] = {"stated_sigma_mm": self.chord_sigma_m * 1e3}
        return out


SENSOR_MODEL = SensorModel()

AIDING_HELP = (
    "aiding sensors besides the cameras, comma-separated (default: none, cameras only; 'all' = every one). "
    f"accel: a MEMS accelerometer per node gives its tilt (noise {math.degrees(SENSOR_MODEL.accel_noise_rad):.2g}°, "
    f"per-node bias {math.degrees(SENSOR_MODEL.accel_bias_rad):.2g}°: stated σ "
    f"{math.degrees(SENSOR_MODEL.accel_sigma_rad):.2g}° per axis); "
    f"depth: a pressure sensor per node and on the robot gives its depth below the base (noise "
    f"{SENSOR_MODEL.depth_noise_m * 1e3:.0f} mm, per-node bias {SENSOR_MODEL.depth_bias_m * 1e3:.0f} mm, "
    f"water density known to {SENSOR_MODEL.depth_scale * 100:.1f} %%); "
    f"heading: the robot's gyro heading, drifted since alignment at the base (noise "
    f"{math.degrees(SENSOR_MODEL.heading_noise_rad):.2g}°, drift {math.degrees(SENSOR_MODEL.heading_bias_rad):.2g}°); "
    f"chord: no sensor, the tether: consecutive nodes are at most their arc length apart (a hinge, softness "
    f"{SENSOR_MODEL.chord_sigma_m * 1e3:.0f} mm)"
)


@dataclass(frozen=True)
class AidingReadings:
    """One frame's aiding readings (what the sensors say; no truth).

    up_in_node : node id -> (3,) unit world-up direction in the node frame (accelerometer)
    depth_below_base_m : node id -> depth of the node below the base, m (z_base − z)
    robot_heading_rad : the robot's yaw ψ = atan2(R₁₀, R₀₀) in the world frame, or None
    """

    up_in_node: dict[int, np.ndarray] = field(default_factory=dict)
    depth_below_base_m: dict[int, float] = field(default_factory=dict)
    robot_heading_rad: float | None = None

    def __post_init__(self) -> None:
        for node, up in self.up_in_node.items():
            vec = np.asarray(up, dtype=float)
            if vec.shape != (3,) or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) < 1e-9:
                raise ConfigError(f"accelerometer reading of node {node} must be a finite non-zero (3,), got {up!r}")
        for node, depth in self.depth_below_base_m.items():
            if not np.isfinite(depth):
                raise ConfigError(f"depth reading of node {node} must be finite, got {depth!r}")
        if self.robot_heading_rad is not None and not np.isfinite(self.robot_heading_rad):
            raise ConfigError(f"robot heading must be finite, got {self.robot_heading_rad!r}")


def readings_to_json(readings: AidingReadings) -> dict[str, Any]:
    """The readings as plain JSON (node ids as strings), for dataset.json."""
    return {
        "up_in_node": {str(k): [float(v) for v in up] for k, up in sorted(readings.up_in_node.items())},
        "depth_below_base_m": {str(k): float(d) for k, d in sorted(readings.depth_below_base_m.items())},
        "robot_heading_rad": None if readings.robot_heading_rad is None else float(readings.robot_heading_rad),
    }


def readings_from_json(record: Any, node_count: int) -> AidingReadings:
    """`readings_to_json`'s output back, checked: node ids 1..node_count−1, finite
    numbers of the right shape; `ConfigError` naming what is wrong."""
    if not isinstance(record, dict):
        raise ConfigError(f"aiding readings must be a mapping, got {type(record).__name__}")
    unknown = set(record) - {"up_in_node", "depth_below_base_m", "robot_heading_rad"}
    if unknown:
        raise ConfigError(f"aiding readings: unknown field(s) {sorted(unknown)}")

    def by_node(name: str) -> dict[int, Any]:
        items = record.get(name) or {}
        if not isinstance(items, dict):
            raise ConfigError(f"aiding readings: {name} must map node ids to readings")
        out: dict[int, Any] = {}
        for key, value in items.items():
            if not (isinstance(key, str) and key.isdigit() and 0 < int(key) < node_count):
                raise ConfigError(f"aiding readings: {name} has node {key!r}, not one of 1..{node_count - 1}")
            out[int(key)] = value
        return out

    try:
        ups = {k: np.asarray(v, dtype=float) for k, v in by_node("up_in_node").items()}
        depths = {k: float(v) for k, v in by_node("depth_below_base_m").items()}
        heading = record.get("robot_heading_rad")
        heading = None if heading is None else float(heading)
    except (TypeError, ValueError):
        raise ConfigError("aiding readings: not numbers") from None
    return AidingReadings(up_in_node=ups, depth_below_base_m=depths, robot_heading_rad=heading)
