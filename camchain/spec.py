"""The hardware data model: LED colours and codes, node specs, the chain spec.

LED code design (why these colours)
-----------------------------------
A camera must tell the next four nodes apart and know which LED is which. Each node
carries three LEDs on its back face, on a 28 mm circle at 20°, 90° and 160° about the
node's x axis (0° = the node's y axis, 90° = up): an isosceles triangle 53 mm wide and
18 mm high, all of it *above* the tether's exit. The camera of the node behind sits
above its own tether exit, so it looks at these LEDs over the tether: the tether, which
in that camera's image runs from the bottom edge up to the centre of the next node's
face, never covers them, even where the tether bends between the nodes (an equilateral
triangle round the centre lost its lower LEDs behind a bending tether in about half of
the nearest-node views). Each LED is a *pure* primary
(red, green or blue). Per-channel attenuation e^(−c_ch z) dims a pure colour but does
not change which channel it lives in, so classifying an LED by its dominant channel
survives any water type without knowing c; mixtures (white, cyan) would drift in hue
with range and be confused.

Red fades fastest in clear and fresh water (pure-water absorption, c_R ≈ 0.3–0.5 /m
even with no particles) and blue fades fastest in sediment- and CDOM-laden coastal water;
green is never the weakest. So the code is mostly green, uses red in only two of the
twelve LEDs, and never relies on two reds.

The camera sees the back face from behind, so the *cyclic order* of the three colours
in the image is fixed by the layout (no mirror images). The four codes, indexed by
``node_id % 4``, are cyclic sequences with no rotational symmetry, and all four are
different necklaces: any three detected colours in their image order identify the node
among the next four and fix which detected blob is which LED.

    id % 4 == 0: G G B      id % 4 == 2: G G R
    id % 4 == 1: G B B      id % 4 == 3: G R B

Node designs
------------
The layout above is the design ``ring28`` (the thesis's node; a dataset that names
no design was built to it). `NODE_DESIGNS` names others (``ChainSpec(design=...)``,
``camchain run --node-design``), and `DEFAULT_DESIGN` is ``ring70-up30`` (the 70 mm
ring with its side LEDs at +30°/150°, above the camera; see the README's "Node designs"
for why): ``ring70`` (LEDs on
standoffs on a 70 mm ring, outside the body's silhouette, so a node behind the next
one peeks past it), ``ring70-peek`` (``ring70`` with its side LEDs raised to −10°, so
on a straight run all three LEDs of the node two ahead clear the next node's body),
``axial`` and ``ring70-axial`` (the top LED 10 cm forward, so the triplet is not
face-on and a tilt moves it to first order). Every LED of a design lies
within 70 mm of the tether axis (the 150 mm port). The colour multisets of the four
codes all differ, so the colours alone name the node; the cyclic order only says which
of two same-coloured LEDs is which, and for a triplet that is not face-on the
localiser tries both orders (`camchain.vision.triplets.image_order_signs`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from camchain import constants
from camchain.camera import CameraModel, rpi_v2_camera
from camchain.errors import ConfigError
from camchain.geometry import check_pose, make_pose


class LedColour(enum.Enum):
    """LED colours; the value is the relative radiant intensity seen in (R, G, B).

    The small off-channel terms model the LEDs' spectral tails and the Bayer filters'
    crosstalk.
    """

    RED = (1.0, 0.04, 0.02)
    GREEN = (0.03, 1.0, 0.12)
    BLUE = (0.02, 0.10, 1.0)

    @property
    def rgb(self) -> np.ndarray:
        return np.array(self.value, dtype=float)

    @property
    def letter(self) -> str:
        return self.name[0]

    @property
    def channel(self) -> int:
        """Index of the dominant channel (0 = R, 1 = G, 2 = B)."""
        return _CHANNELS[self.name]


_CHANNELS = {colour.name: int(np.argmax(colour.value)) for colour in LedColour}  # read per blob per frame
G, B, R = LedColour.GREEN, LedColour.BLUE, LedColour.RED
LED_CODES: tuple[tuple[LedColour, LedColour, LedColour], ...] = (
    (G, G, B),
    (G, B, B),
    (G, G, R),
    (G, R, B),
)
LED_ANGLES_RAD = np.deg2rad([20.0, 90.0, 160.0])


def code_for_node(node_id: int) -> tuple[LedColour, LedColour, LedColour]:
    """The colour code of node ``node_id``, in LED order (increasing angle about +x)."""
    return LED_CODES[node_id % len(LED_CODES)]


def canonical_rotation(letters: str) -> tuple[str, int]:
    """Smallest cyclic rotation of a colour string and the shift that produces it.

    ``letters[shift:] + letters[:shift]`` is the canonical form.
    """
    rotations = [(letters[k:] + letters[:k], k) for k in range(len(letters))]
    return min(rotations)


def _check_codes() -> None:
    seen = set()
    for code in LED_CODES:
        letters = "".join(c.letter for c in code)
        rotations = {letters[k:] + letters[:k] for k in range(3)}
        if len(rotations) != 3:
            raise AssertionError(f"LED code {letters} has a rotational symmetry")
        canonical = canonical_rotation(letters)[0]
        if canonical in seen:
            raise AssertionError(f"LED code {letters} repeats another code")
        seen.add(canonical)


_check_codes()


MIN_SPACING_M = 0.25  # a node (0.12 m) plus clear water for the next one to be seen


def default_node_from_cam() -> np.ndarray:
    """Camera on the front face, above the tether exit, looking along the node's +x.

    Node frame (REP-103): x forward along the tether towards the robot, y left, z up.
    Optical frame: z forward = node x, x right = node −y, y down = node −z.
    """
    rotation = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    position = [constants.NODE_BODY_LENGTH_M / 2.0, 0.0, constants.CAMERA_OFFSET_UP_M]
    return make_pose(rotation, position)


def default_led_positions(
    ring_radius_m: float = constants.LED_RING_RADIUS_M,
    back_face_x_m: float = -constants.NODE_BODY_LENGTH_M / 2.0,
) -> np.ndarray:
    """(3, 3) LED positions in the node frame, on the back face, in code order."""
    x = back_face_x_m - constants.LED_PROUD_M
    return np.array(
        [[x, ring_radius_m * np.cos(a), ring_radius_m * np.sin(a)] for a in LED_ANGLES_RAD]
    )


def led_axis_distance_m(led_positions_in_node: np.ndarray) -> np.ndarray:
    """(3,) distance of each LED from the tether axis (the node's x axis), metres."""
    leds = np.asarray(led_positions_in_node, dtype=float)
    return np.hypot(leds[:, 1], leds[:, 2])


def check_led_reach(led_positions_in_node: np.ndarray, limit_m: float, what: str) -> None:
    """`ConfigError` unless every LED lies within ``limit_m`` of the tether axis."""
    reach = led_axis_distance_m(led_positions_in_node)
    worst = int(np.argmax(reach))
    if not reach[worst] <= limit_m + 1e-9:
        raise ConfigError(
            f"{what}: LED {worst} is {reach[worst] * 1000:.1f} mm from the tether axis; every LED must be "
            f"within {limit_m * 1000:g} mm so the node passes the {2 * constants.PORT_RADIUS_M * 1000:g} mm port"
        )


@dataclass(frozen=True)
class NodeDesign:
    """A named LED layout: where a node's three LEDs sit (the colours come from the
    node's id, `code_for_node`).

    Parameters
    ----------
    name : the name the CLI and `ChainSpec.design` use
    led_positions_in_node : (3, 3) float, metres, node frame, in code order (LED 1 is
        the middle, top one)
    description : one line for ``--help``
    """

    name: str
    led_positions_in_node: np.ndarray
    description: str = ""

    def __post_init__(self) -> None:
        leds = np.asarray(self.led_positions_in_node, dtype=float)
        if leds.shape != (3, 3) or not np.all(np.isfinite(leds)):
            raise ConfigError(f"node design {self.name!r}: LED positions must be a finite (3, 3) array")
        check_led_reach(leds, constants.MAX_LED_AXIS_DISTANCE_M, f"node design {self.name!r}")
        object.__setattr__(self, "led_positions_in_node", leds)


def _wide_ring(radius_m: float, side_angle_rad: float = -np.pi / 6) -> np.ndarray:
    """An equilateral triangle on a ring of ``radius_m`` on the back face, LED 1 on top
    and LEDs 0, 2 at −30° and 210°.

    Not the 20°/160° of the 28 mm ring: at 70 mm those LEDs sit 24 mm up, level with the
    camera (20 mm up), so on a straight run the side LEDs of every node ahead line up on
    the horizon and merge. 35 mm below the axis they stand apart (by ~55 mm / k at k
    spans), still 60 mm to the side of the tether, which runs up the image's middle.
    ``side_angle_rad`` moves LEDs 0 and 2 (and mirror): `PEEK_SIDE_ANGLE_RAD` for ring70-peek."""
    leds = default_led_positions(radius_m)
    for k, angle in ((0, side_angle_rad), (2, np.pi - side_angle_rad)):
        leds[k, 1:] = radius_m * np.cos(angle), radius_m * np.sin(angle)
    return leds


def _axial_leds(ring_radius_m: float, top_radius_m: float, forward_m: float, wide: bool = False) -> np.ndarray:
    """LEDs 0 and 2 on the back face (ring at 20° and 160°), LED 1 on top, moved
    ``forward_m`` along the node axis on a standoff, ``top_radius_m`` above the axis.

    Out of the face-on plane a tilt θ moves LED 1's image by ~forward·θ (first order)
    instead of ~r·θ²/2 (DOMAIN.md, "Observability of a node")."""
    leds = _wide_ring(ring_radius_m) if wide else default_led_positions(ring_radius_m)
    leds[1] = [leds[1, 0] + forward_m, 0.0, top_radius_m]
    return leds


AXIAL_FORWARD_M = 0.10
#: ring70-peek's side LEDs, 12 mm below the axis: on a straight run the ray from a camera
#: (20 mm above its axis) to the side LEDs of the node two ahead passes the next node's
#: 30 mm body by ≥ 2.6 mm; ring70's at −30° graze it and are hidden (only its top LED peeks).
PEEK_SIDE_ANGLE_RAD = np.deg2rad(-10.0)
#: ring70-up30's side LEDs, 35 mm above the axis: above the camera (20 mm up), so the ray
#: from a camera to the side LEDs of a node ahead rises away from the tether between them,
#: which hides ring70-peek's on the bends (`benchmarks/side_leds.py`), and stays off the
#: horizon where the nodes' LEDs line up; past the next node's body it clears at a radial
#: 41 mm.
UP30_SIDE_ANGLE_RAD = np.deg2rad(30.0)
AXIAL_TOP_RADIUS_M = 0.045
NODE_DESIGNS: dict[str, NodeDesign] = {
    d.name: d
    for d in (
        NodeDesign("ring28", default_led_positions(), "28 mm ring on the back face, face-on (the thesis's node, and what a dataset naming no design was built to)"),
        NodeDesign("ring70", _wide_ring(0.070),
                   "70 mm ring on standoffs round the back face, face-on, outside the body's silhouette"),
        NodeDesign("axial", _axial_leds(constants.LED_RING_RADIUS_M, AXIAL_TOP_RADIUS_M, AXIAL_FORWARD_M),
                   "28 mm ring, the top LED 10 cm forward on a standoff, 45 mm off the axis"),
        NodeDesign("ring70-axial", _axial_leds(0.070, 0.070, AXIAL_FORWARD_M, wide=True),
                   "ring70 with its top LED 10 cm forward on a standoff"),
        NodeDesign("ring70-peek", _wide_ring(0.070, PEEK_SIDE_ANGLE_RAD),
                   "ring70 with its side LEDs at −10°/190°: the node two ahead peeks past the next one whole"),
        NodeDesign("ring70-up30", _wide_ring(0.070, UP30_SIDE_ANGLE_RAD),
                   "ring70 with its side LEDs at +30°/150°, above the camera: no ray to them grazes the tether (the default)"),
    )
}
DEFAULT_DESIGN = "ring70-up30"
#: The design of a dataset that names none: the thesis's 28 mm ring, whatever the
#: default becomes (a dataset written by `camchain run` always names its design).
LEGACY_DESIGN = "ring28"


def node_design(name: str) -> NodeDesign:
    """The registered design ``name``, or `ConfigError` listing the designs."""
    design = NODE_DESIGNS.get(name) if isinstance(name, str) else None
    if design is None:
        raise ConfigError(f"unknown node design {name!r}; choose one of {', '.join(NODE_DESIGNS)}")
    return design


@dataclass(frozen=True)
class NodeSpec:
    """One node's hardware: its LED triplet, its camera pose, its body.

    Parameters
    ----------
    led_positions_in_node : (3, 3) float, metres, node frame
    led_colours : three `LedColour`, in the same order
    node_from_cam : (4, 4) pose of the camera optical frame in the node frame, or None
        (the robot carries LEDs only)
    body_radius_m, body_length_m : the enclosure cylinder, coaxial with the tether
    led_intensity : radiant intensity scale (1.0 = the default LED)
    led_sigma_m, mount_sigma_rad, mount_sigma_m : the stated 1-σ per axis of the LED
        positions and of the camera mount's rotation and offset: how well this spec is
        known (a calibration's uncertainty, or the manufacturing tolerance of a nominal
        spec); the localiser weighs the spec by them (camchain.graph.bundle)
    focal_sigma_frac, principal_sigma_px : the stated 1-σ of this node camera's focal
        length (a fraction of it) and principal point (px) about the chain's camera
        model; a single frame's solve folds them into the mount's rotation σ
        (`mount_rotation_sigma_rad`), the streaming smoother self-calibrates them
    """

    led_positions_in_node: np.ndarray
    led_colours: tuple[LedColour, LedColour, LedColour]
    node_from_cam: np.ndarray | None = field(default_factory=default_node_from_cam)
    body_radius_m: float = constants.NODE_BODY_RADIUS_M
    body_length_m: float = constants.NODE_BODY_LENGTH_M
    led_intensity: float = constants.LED_INTENSITY
    led_sigma_m: float = constants.LED_CALIBRATION_SIGMA_M
    mount_sigma_rad: float = 0.0
    mount_sigma_m: float = 0.0
    focal_sigma_frac: float = 0.0
    principal_sigma_px: float = 0.0

    def __post_init__(self) -> None:
        leds = np.asarray(self.led_positions_in_node, dtype=float)
        if leds.shape != (3, 3):
            raise ConfigError(f"led_positions_in_node must be (3, 3), got {leds.shape}")
        object.__setattr__(self, "led_positions_in_node", leds)
        if len(self.led_colours) != 3 or not all(isinstance(c, LedColour) for c in self.led_colours):
            raise ConfigError("led_colours must be three LedColour values")
        if self.node_from_cam is not None:
            object.__setattr__(self, "node_from_cam", check_pose(self.node_from_cam, "node_from_cam"))
        if self.body_radius_m <= 0 or self.body_length_m <= 0:
            raise ConfigError("node body radius and length must be positive")
        for name, value, top in (("LED position σ", self.led_sigma_m, 0.05), ("mount rotation σ", self.mount_sigma_rad,
                                 0.5), ("mount offset σ", self.mount_sigma_m, 0.05),
                                 ("focal length σ", self.focal_sigma_frac, 0.2),
                                 ("principal point σ", self.principal_sigma_px, 200.0)):
            if not (np.isfinite(value) and 0 <= value <= top):
                raise ConfigError(f"{name} must be in [0, {top:g}], got {value!r}")
        # A node as built or measured may stray off its design, but must fit the port.
        check_led_reach(leds, constants.PORT_RADIUS_M, "node spec")

    @property
    def has_camera(self) -> bool:
        return self.node_from_cam is not None

    def mount_rotation_sigma_rad(self, camera: "CameraModel") -> float:
        """The mount's rotation σ with the intrinsics' folded in, for a solve that holds
        the camera model fixed: a principal point σ_c px off turns every ray by σ_c/f, as
        a mount error does; a focal error σ_f turns a ray θ off the axis by σ_f·θ, at most
        at the half field of view — a bound, not a model, since the turn varies across
        the image."""
        if self.focal_sigma_frac == 0 and self.principal_sigma_px == 0:
            return float(self.mount_sigma_rad)
        half_fov = float(np.arctan(0.5 * np.hypot(camera.width, camera.height) / camera.fx))
        return float(np.sqrt(self.mount_sigma_rad**2 + (self.principal_sigma_px / camera.fx) ** 2
                             + (self.focal_sigma_frac * half_fov) ** 2))

    @property
    def code_letters(self) -> str:
        return "".join(c.letter for c in self.led_colours)


def default_node_spec(node_id: int, is_robot: bool = False, design: str = DEFAULT_DESIGN) -> NodeSpec:
    """The node of the named design (or, for the robot, its LED plate without a camera)."""
    return NodeSpec(
        led_positions_in_node=node_design(design).led_positions_in_node.copy(),
        led_colours=code_for_node(node_id),
        node_from_cam=None if is_robot else default_node_from_cam(),
    )


@dataclass(frozen=True)
class ChainSpec:
    """A tether with camera + LED nodes clamped along it.

    Node 0 is the base (known pose ``world_from_base``); nodes sit every ``spacing_m``
    of arc length; the last node is the robot, at the tether's far end, carrying the
    last LED triplet and no camera.

    Parameters
    ----------
    length_m : tether length in metres
    spacing_m : arc length between nodes in metres
    camera : the node cameras' model (all nodes share it unless per-node models are given)
    world_from_base : (4, 4) pose of node 0
    nodes : optional explicit NodeSpec per node (len == node count)
    design : the `NodeDesign` name the nodes are built to (`NODE_DESIGNS`) when
        ``nodes`` is not given; the reference a calibrated node is compared with
    """

    length_m: float = constants.DEFAULT_TETHER_LENGTH_M
    spacing_m: float = constants.DEFAULT_SPACING_M
    camera: CameraModel = field(default_factory=rpi_v2_camera)
    world_from_base: np.ndarray = field(default_factory=lambda: np.eye(4))
    nodes: tuple[NodeSpec, ...] = ()
    design: str = DEFAULT_DESIGN

    def __post_init__(self) -> None:
        node_design(self.design)  # ConfigError for an unknown name
        if not (np.isfinite(self.length_m) and self.length_m > 0):
            raise ConfigError(f"tether length must be positive, got {self.length_m}")
        if not (np.isfinite(self.spacing_m) and self.spacing_m > 0):
            raise ConfigError(f"node spacing must be positive, got {self.spacing_m}")
        if self.spacing_m < MIN_SPACING_M:
            raise ConfigError(
                f"node spacing {self.spacing_m:g} m is too short: nodes are "
                f"{constants.NODE_BODY_LENGTH_M * 100:g} cm long and need clear water between them "
                f"(use at least {MIN_SPACING_M:g} m)"
            )
        if self.spacing_m > self.length_m + 1e-9:
            raise ConfigError(
                f"node spacing {self.spacing_m:g} m is longer than the tether {self.length_m:g} m"
            )
        object.__setattr__(self, "world_from_base", check_pose(self.world_from_base, "world_from_base"))
        count = len(self.arc_lengths_m)
        if not self.nodes:
            nodes = tuple(default_node_spec(k, is_robot=(k == count - 1), design=self.design) for k in range(count))
            object.__setattr__(self, "nodes", nodes)
        elif len(self.nodes) != count:
            raise ConfigError(f"{len(self.nodes)} node specs given for {count} nodes")

    @property
    def arc_lengths_m(self) -> np.ndarray:
        """(N,) arc length of every node from the base; the last is the robot at length_m."""
        inner = int(np.ceil(self.length_m / self.spacing_m - 1e-9))
        return np.append(np.arange(inner) * self.spacing_m, self.length_m)

    @property
    def node_count(self) -> int:
        return len(self.arc_lengths_m)

    @property
    def robot_id(self) -> int:
        return self.node_count - 1

    def camera_ids(self) -> list[int]:
        return [k for k, node in enumerate(self.nodes) if node.has_camera]
