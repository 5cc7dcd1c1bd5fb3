"""Physical parameters of the lumped-mass tether model, with units and defaults.

Defaults describe a typical small ROV umbilical: 16 mm across, neutrally buoyant in
fresh water, an aramid strength member (breaking load about 4 kN at 3-4 % strain, so
EA ≈ 1e5 N) under a polyurethane jacket (EI ≈ 0.1 N m², i.e. E ≈ 30 MPa on the
16 mm section). Hydrodynamic coefficients follow MoorDyn's conventions (Hall &
Goupee 2015): Cdn on the frontal area d·l, Cdt on the surface area π·d·l, added mass
on the displaced volume.

The node bodies (camera + LED nodes, thesis ch. 5) are lumps clamped on the tether:
mass, displaced volume, isotropic drag area, added mass and a contact radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from camchain import constants
from camchain.errors import TetherModelError

FRESH_WATER_DENSITY_KG_M3 = 1000.0
AIR_DENSITY_KG_M3 = 1.225
STANDARD_GRAVITY_M_S2 = 9.80665

_TETHER_DIAMETER_M = 2.0 * constants.TETHER_RADIUS_M
# neutrally buoyant in fresh water: mass per length = displaced water per length
NEUTRAL_MASS_PER_LENGTH_KG_M = FRESH_WATER_DENSITY_KG_M3 * math.pi * _TETHER_DIAMETER_M**2 / 4.0
_NODE_VOLUME_M3 = math.pi * constants.NODE_BODY_RADIUS_M**2 * constants.NODE_BODY_LENGTH_M


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise TetherModelError(f"{name} must be finite and {bound}, got {value}")


@dataclass(frozen=True)
class TetherParams:
    """Cross-section properties of the tether (uniform along it).

    Parameters
    ----------
    diameter_m : outer (volume-equivalent) diameter, m
    mass_per_length_kg_m : mass per unit length in air, kg/m (default: neutrally
        buoyant in fresh water, 0.201 kg/m for 16 mm)
    axial_stiffness_n : EA, N; the axial springs carry tension only
    axial_damping_n_s : BA, internal damping of the strain rate, N s (force =
        BA · d(strain)/dt, applied while the segment is taut)
    bending_stiffness_n_m2 : EI, N m²
    drag_normal : Cdn, on the frontal area d·l
    drag_tangential : Cdt, on the surface area π·d·l
    added_mass_normal : Can, on the displaced volume
    added_mass_tangential : Cat, on the displaced volume
    slack_damping : apply BA also while a segment is slack (MoorDyn's convention);
        False keeps the thesis's tension-only segments exactly force-free when slack
    """

    diameter_m: float = _TETHER_DIAMETER_M
    mass_per_length_kg_m: float = NEUTRAL_MASS_PER_LENGTH_KG_M
    axial_stiffness_n: float = 1.0e5
    axial_damping_n_s: float = 5.0
    bending_stiffness_n_m2: float = 0.1
    drag_normal: float = 1.2
    drag_tangential: float = 0.008
    added_mass_normal: float = 1.0
    added_mass_tangential: float = 0.0
    slack_damping: bool = False

    def __post_init__(self) -> None:
        _check_positive("diameter_m", self.diameter_m)
        _check_positive("mass_per_length_kg_m", self.mass_per_length_kg_m)
        _check_positive("axial_stiffness_n", self.axial_stiffness_n)
        for name in (
            "axial_damping_n_s",
            "bending_stiffness_n_m2",
            "drag_normal",
            "drag_tangential",
            "added_mass_normal",
            "added_mass_tangential",
        ):
            _check_positive(name, getattr(self, name), allow_zero=True)

    @property
    def area_m2(self) -> float:
        return math.pi * self.diameter_m**2 / 4.0


@dataclass(frozen=True)
class Medium:
    """The fluid the tether moves in, and gravity.

    Parameters
    ----------
    density_kg_m3 : fluid density (buoyancy, drag, added mass)
    gravity_m_s2 : (3,) gravity vector in the world frame (z up), m/s²
    linear_damping_n_s_m2 : extra viscous damping per unit tether length on each
        node's absolute velocity, N s/m per m of tether: the C·v term of thesis eq. 3.1
        (zero for a physical water model; the thesis used it in air)
    current_m_s : (3,) uniform current velocity in the world frame, m/s
    """

    density_kg_m3: float = FRESH_WATER_DENSITY_KG_M3
    gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, -STANDARD_GRAVITY_M_S2)
    linear_damping_n_s_m2: float = 0.0
    current_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _check_positive("density_kg_m3", self.density_kg_m3, allow_zero=True)
        _check_positive("linear_damping_n_s_m2", self.linear_damping_n_s_m2, allow_zero=True)
        for name in ("gravity_m_s2", "current_m_s"):
            vec = getattr(self, name)
            if len(vec) != 3 or not all(math.isfinite(float(c)) for c in vec):
                raise TetherModelError(f"{name} must be three finite numbers, got {vec!r}")

    @classmethod
    def water(cls, **overrides: object) -> Medium:
        """Still fresh water (the flooded vessel)."""
        return cls(**overrides)  # type: ignore[arg-type]

    @classmethod
    def air(cls, **overrides: object) -> Medium:
        """Still air at sea level (the thesis's 2D experiments)."""
        return cls(density_kg_m3=AIR_DENSITY_KG_M3, **overrides)  # type: ignore[arg-type]


@dataclass(frozen=True)
class NodeBody:
    """A lump clamped on the tether at arc length ``arc_m`` (a camera node, the robot).

    Its mass and volume are shared between the two nearest model nodes (linear
    weights); its contact radius applies to the nearest model node.

    Parameters
    ----------
    arc_m : arc length from the base, m
    mass_kg : mass in air, kg
    volume_m3 : displaced volume, m³ (buoyancy, added mass)
    drag_area_m2 : Cd·A for an isotropic quadratic drag, m²
    added_mass_coefficient : Ca on the displaced volume (isotropic)
    radius_m : contact radius, m
    """

    arc_m: float
    mass_kg: float = FRESH_WATER_DENSITY_KG_M3 * _NODE_VOLUME_M3  # neutrally buoyant
    volume_m3: float = _NODE_VOLUME_M3
    drag_area_m2: float = 1.0 * 2 * constants.NODE_BODY_RADIUS_M * constants.NODE_BODY_LENGTH_M
    added_mass_coefficient: float = 1.0
    radius_m: float = constants.NODE_BODY_RADIUS_M

    def __post_init__(self) -> None:
        for name in ("arc_m", "mass_kg", "volume_m3", "drag_area_m2", "added_mass_coefficient", "radius_m"):
            _check_positive(name, getattr(self, name), allow_zero=True)


def camera_node_bodies(length_m: float, spacing_m: float = constants.DEFAULT_SPACING_M) -> tuple[NodeBody, ...]:
    """Default node bodies every ``spacing_m`` along the tether, the base excluded."""
    _check_positive("length_m", length_m)
    _check_positive("spacing_m", spacing_m)
    count = int(math.floor(length_m / spacing_m + 1e-9))
    return tuple(NodeBody(arc_m=k * spacing_m) for k in range(1, count + 1))


@dataclass(frozen=True)
class ContactParams:
    """Penalty contact with the floor, walls and pillars.

    Forces are per unit tether length so that they do not depend on the segment
    count: normal force (k·p − c·ṗ)·l per node (p the penetration, never pulling),
    regularised Coulomb friction μ·N·v_t / sqrt(|v_t|² + ε²).

    Parameters
    ----------
    stiffness_n_m2 : normal stiffness per unit length, N/m per m
    damping_n_s_m2 : normal damping per unit length, N s/m per m
    friction : Coulomb coefficient μ
    friction_velocity_m_s : regularisation ε, m/s
    """

    stiffness_n_m2: float = 1.0e4
    damping_n_s_m2: float = 50.0
    friction: float = 0.3
    friction_velocity_m_s: float = 0.01

    def __post_init__(self) -> None:
        _check_positive("stiffness_n_m2", self.stiffness_n_m2, allow_zero=True)
        _check_positive("damping_n_s_m2", self.damping_n_s_m2, allow_zero=True)
        _check_positive("friction", self.friction, allow_zero=True)
        _check_positive("friction_velocity_m_s", self.friction_velocity_m_s)


@dataclass(frozen=True)
class ModelConfig:
    """Everything the model needs besides geometry and boundary conditions."""

    tether: TetherParams = field(default_factory=TetherParams)
    medium: Medium = field(default_factory=Medium.water)
    contact: ContactParams = field(default_factory=ContactParams)
    bodies: tuple[NodeBody, ...] = ()
