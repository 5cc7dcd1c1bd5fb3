"""Sensor count, parts cost and power of a flex-sensor (or strain-gauge) chain along a
tether (thesis eqs. 4.1 and 4.19), next to the camera-node chain's (eq. 5.1).

Eq. 4.1: ``N_sensors = L_T Φ / (L + s)`` for a 2D system, with Φ = 2 for flex sensors
(they read one bending direction each, so two per sampling point) and Φ = 1 for strain
gauges; a 3D system needs three bending axes, so three times as many.
Eq. 4.19: ``power = (P_m + k P_s) N_nodes`` with one microcontroller per sampling point
and k sensors on it (k = 6 for 3D flex, the thesis's case).
Eq. 5.1: ``(P_pi + P_cam + 3 P_led) N`` for the camera chain.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

from camchain import constants
from camchain.errors import FlexError
from camchain.flex.model import parse_choice


class SensorType(str, enum.Enum):
    """Bending sensor along the tether; Φ of eq. 4.1 is `per_axis`."""

    FLEX = "flex"
    STRAIN_GAUGE = "strain-gauge"

    @classmethod
    def parse(cls, value: str | SensorType) -> SensorType:
        return parse_choice(cls, value, "sensor type")  # type: ignore[no-any-return]

    @property
    def per_axis(self) -> int:
        return 2 if self is SensorType.FLEX else 1

    @property
    def cost_gbp(self) -> float:
        return constants.FLEX_SENSOR_COST_GBP if self is SensorType.FLEX else constants.STRAIN_GAUGE_COST_GBP

    @property
    def power_w(self) -> float | None:
        """P_s per sensor; the thesis gives none for strain gauges."""
        return constants.FLEX_SENSOR_POWER_W if self is SensorType.FLEX else None


@dataclass(frozen=True)
class ChainBudget:
    """Count, parts cost and power of one localisation chain along a tether.

    ``cost_gbp`` is the sensors alone for a flex or strain-gauge chain (the thesis
    prices no microcontroller) and whole nodes (£40 each) for the camera chain.
    ``power_w`` is None when the thesis gives no figure for the part.
    """

    system: str
    tether_length_m: float
    interval_m: float
    nodes: int
    sensors: int
    cost_gbp: float
    power_w: float | None

    def to_json(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise FlexError(f"{name} must be finite and > 0, got {value}")
    return value


def flex_budget(
    *,
    tether_length_m: float,
    interval_m: float,
    sensor_type: SensorType | str = SensorType.FLEX,
    dimensions: int = 3,
    sensor_power_w: float | None = None,
    mcu_power_w: float = constants.FLEX_MCU_POWER_W,
) -> ChainBudget:
    """Eqs. 4.1 and 4.19 for a tether sampled every ``interval_m`` (= L + s).

    Parameters
    ----------
    tether_length_m : L_T, m
    interval_m : sampling interval L + s, m
    sensor_type : flex (Φ = 2, £8.51) or strain gauge (Φ = 1, £70)
    dimensions : 2 (one bending axis) or 3 (three axes)
    sensor_power_w : P_s override, W (default: the type's figure, 0.6 mW for flex)
    mcu_power_w : P_m, W (ATtiny26, 5 mW)
    """
    length = _positive("tether length", tether_length_m)
    interval = _positive("sampling interval", interval_m)
    sensor_type = SensorType.parse(sensor_type)
    if dimensions not in (2, 3):
        raise FlexError(f"dimensions must be 2 or 3, got {dimensions}")
    axes = 1 if dimensions == 2 else 3
    nodes = int(round(length / interval))  # eq. 4.1 without Φ: sampling points
    per_node = sensor_type.per_axis * axes
    sensors = nodes * per_node  # eq. 4.1 (times 3 for 3D)
    p_s = sensor_type.power_w if sensor_power_w is None else _positive("sensor power", sensor_power_w)
    power = None if p_s is None else (mcu_power_w + per_node * p_s) * nodes  # eq. 4.19
    return ChainBudget(
        system=f"{sensor_type.value} {dimensions}D",
        tether_length_m=length,
        interval_m=interval,
        nodes=nodes,
        sensors=sensors,
        cost_gbp=sensors * sensor_type.cost_gbp,
        power_w=power,
    )


def camera_budget(*, tether_length_m: float, spacing_m: float = constants.DEFAULT_SPACING_M) -> ChainBudget:
    """Eq. 5.1: ``(P_pi + P_cam + 3 P_led) N`` with N = L_T / spacing camera nodes."""
    length = _positive("tether length", tether_length_m)
    spacing = _positive("node spacing", spacing_m)
    nodes = int(round(length / spacing))
    per_node = constants.POWER_PI_W + constants.POWER_CAMERA_W + 3 * constants.POWER_LED_W
    return ChainBudget(
        system="camera nodes",
        tether_length_m=length,
        interval_m=spacing,
        nodes=nodes,
        sensors=nodes,
        cost_gbp=nodes * constants.NODE_COST_GBP,
        power_w=per_node * nodes,
    )
