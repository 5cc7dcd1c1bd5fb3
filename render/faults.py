"""Faults a real vessel throws at the chain, simulated: ``camchain run --fault SPEC``.

The simulator is the world: a fault changes what is rendered (or which frames arrive);
the localiser is told nothing about it and must cope — every affected link carries a
reason, and the robot is within its stated uncertainty or marked lost.

Specs (node ids are chain node ids; ranges ``A-B`` are inclusive):

====================  ==================================================================
``dead-camera:N``     node N's camera gives no frames
``dead-leds:N``       node N's three LEDs are dark
``dead-led:N:K``      LED K (0, 1, 2 in code order) of node N is dark
``reflections``       specular pipes and walls: false bright blobs near real LEDs, and
                      the robot's own lamps in view of the last cameras
``murky:A-B[:F]``     a plume: turbidity F× higher (default 4) around nodes A..B
``corrupt-frame:N``   node N's frame arrives corrupt (random bytes decoded as an image)
``black-frame:N``     node N's frame is black;  ``saturated-frame:N``: all white
``missing-frame:N``   node N's frame never arrives (same as a dead camera, for one frame)
``swapped-frames:A:B`` the frames of nodes A and B are swapped (a file swap)
``knock:N:DEG``       node N is knocked DEG degrees on its clamp: its camera mount no
                      longer matches its calibration
``sheath-hidden:N``   the tether beyond node N is hidden from node N's camera (half of
                      the sheath behind clutter), for the corner scenario
====================  ==================================================================
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass

import numpy as np

from camchain.camera import CameraModel
from camchain.errors import ConfigError, parse_choice
from camchain.frames import Frame
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec, transform_points
from camchain.spec import ChainSpec
from render.shapes import TetherShape
from render.water import WaterModel

FAULT_HELP = (
    "SPEC is dead-camera:N, dead-leds:N, dead-led:N:K, reflections, murky:A-B[:FACTOR], "
    "corrupt-frame:N, black-frame:N, saturated-frame:N, missing-frame:N, swapped-frames:A:B, "
    "knock:N:DEG or sheath-hidden:N (see render/faults.py)"
)


class FaultKind(str, enum.Enum):
    DEAD_CAMERA = "dead-camera"
    DEAD_LEDS = "dead-leds"
    DEAD_LED = "dead-led"
    REFLECTIONS = "reflections"
    MURKY = "murky"
    CORRUPT_FRAME = "corrupt-frame"
    BLACK_FRAME = "black-frame"
    SATURATED_FRAME = "saturated-frame"
    MISSING_FRAME = "missing-frame"
    SWAPPED_FRAMES = "swapped-frames"
    KNOCK = "knock"
    SHEATH_HIDDEN = "sheath-hidden"


#: kind -> (number of node-id fields (-1: a range), the extra field or None)
_FIELDS = {
    FaultKind.DEAD_CAMERA: (1, None), FaultKind.DEAD_LEDS: (1, None), FaultKind.DEAD_LED: (1, "led"),
    FaultKind.REFLECTIONS: (0, None), FaultKind.MURKY: (-1, "factor"), FaultKind.CORRUPT_FRAME: (1, None),
    FaultKind.BLACK_FRAME: (1, None), FaultKind.SATURATED_FRAME: (1, None), FaultKind.MISSING_FRAME: (1, None),
    FaultKind.SWAPPED_FRAMES: (2, None), FaultKind.KNOCK: (1, "degrees"), FaultKind.SHEATH_HIDDEN: (1, None),
}
MURKY_DEFAULT_FACTOR = 4.0
MAX_KNOCK_DEG = 45.0
MAX_MURKY_FACTOR = 50.0


@dataclass(frozen=True)
class Fault:
    """One simulated fault.

    nodes : the node ids it affects (a range for ``murky``, two for ``swapped-frames``)
    led : the dark LED's index for ``dead-led``
    value : degrees for ``knock``, the turbidity factor for ``murky``
    """

    kind: FaultKind
    nodes: tuple[int, ...] = ()
    led: int | None = None
    value: float | None = None

    @property
    def spec(self) -> str:
        """The fault as it is written on the command line (and in result.json)."""
        parts = [self.kind.value]
        if self.kind is FaultKind.MURKY:
            parts.append(f"{self.nodes[0]}-{self.nodes[-1]}")
        else:
            parts.extend(str(n) for n in self.nodes)
        if self.led is not None:
            parts.append(str(self.led))
        if self.value is not None:
            parts.append(f"{self.value:g}")
        return ":".join(parts)


def _int(text: str, what: str, spec: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise ConfigError(f"--fault {spec!r}: {what} must be a whole number, got {text!r}") from None
    if value < 0:
        raise ConfigError(f"--fault {spec!r}: {what} must be >= 0, got {value}")
    return value


def _float(text: str, what: str, spec: str, low: float, high: float) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"--fault {spec!r}: {what} must be a number, got {text!r}") from None
    if not low <= value <= high:
        raise ConfigError(f"--fault {spec!r}: {what} must be in [{low:g}, {high:g}], got {value:g}")
    return value


def parse_fault(spec: str) -> Fault:
    """``"knock:9:3"`` -> Fault(KNOCK, (9,), value=3.0); `ConfigError` on a bad spec."""
    name, *fields = str(spec).strip().split(":")
    kind = parse_choice(FaultKind, name, "fault", normalise=lambda v: v.strip().lower())
    count, extra = _FIELDS[kind]
    if kind is FaultKind.MURKY:
        if not 1 <= len(fields) <= 2:
            raise ConfigError(f"--fault {spec!r}: write murky:A-B or murky:A-B:FACTOR")
        first, sep, last = fields[0].partition("-")
        a = _int(first, "the first node", spec)
        b = _int(last, "the last node", spec) if sep else a
        if b < a:
            raise ConfigError(f"--fault {spec!r}: the range {a}-{b} is empty")
        factor = (_float(fields[1], "the factor", spec, 1.0, MAX_MURKY_FACTOR)
                  if len(fields) == 2 else MURKY_DEFAULT_FACTOR)
        return Fault(kind, tuple(range(a, b + 1)), value=factor)
    expected = count + (1 if extra else 0)
    if len(fields) != expected:
        form = FAULT_HELP.split("SPEC is ")[1]
        raise ConfigError(f"--fault {spec!r}: expected {expected} field(s) after {kind.value!r} ({form})")
    nodes = tuple(_int(f, "a node id", spec) for f in fields[:count])
    if kind is FaultKind.SWAPPED_FRAMES and nodes[0] == nodes[1]:
        raise ConfigError(f"--fault {spec!r}: swap two different nodes")
    if extra == "led":
        led = _int(fields[count], "the LED index", spec)
        if led > 2:
            raise ConfigError(f"--fault {spec!r}: a node has LEDs 0, 1 and 2, got {led}")
        return Fault(kind, nodes, led=led)
    if extra == "degrees":
        return Fault(kind, nodes, value=_float(fields[count], "the knock angle (degrees)", spec,
                                               -MAX_KNOCK_DEG, MAX_KNOCK_DEG))
    return Fault(kind, nodes)


def parse_faults(specs: list[str] | tuple[str, ...] | list[Fault], node_count: int) -> list[Fault]:
    """Every spec parsed and checked against the chain's node ids."""
    faults = [s if isinstance(s, Fault) else parse_fault(s) for s in specs]
    for fault in faults:
        for node in fault.nodes:
            if node >= node_count:
                raise ConfigError(f"--fault {fault.spec!r}: node {node} is not in this chain (0..{node_count - 1})")
    return faults


# --- what the faults do to the world ---------------------------------------------------
@dataclass(frozen=True)
class ViewFaults:
    """How faults change one camera's view.

    dark_leds : (node id, LED index) pairs that emit nothing
    water : the water this camera sees through (a plume), or None for the run's
    reflections : draw specular ghosts of the LEDs in view, and the robot's lamps
    hide_sheath : clutter near the camera hides the half of the view the tether runs into
    hidden_from_u : pixels with u >= this are hidden (set by the renderer, which knows
        where the tether projects), or None
    """

    dark_leds: frozenset[tuple[int, int]] = frozenset()
    water: WaterModel | None = None
    reflections: bool = False
    hide_sheath: bool = False
    hidden_from_u: float | None = None


@dataclass(frozen=True)
class FaultPlan:
    """The faults of a run, ready to apply: to the world's chain (`world_chain`), to
    each camera's view (`view`) and to the frames that arrive (`apply_to_frames`)."""

    faults: tuple[Fault, ...]

    def of(self, kind: FaultKind) -> list[Fault]:
        return [f for f in self.faults if f.kind is kind]

    @property
    def specs(self) -> list[str]:
        return [f.spec for f in self.faults]

    def world_chain(self, chain: ChainSpec) -> ChainSpec:
        """The chain as it really is: knocked camera mounts (the localiser keeps the
        calibrated ones). A knock turns the camera about its own x axis (pitch)."""
        knocks = self.of(FaultKind.KNOCK)
        if not knocks:
            return chain
        nodes = list(chain.nodes)
        for fault in knocks:
            node_id = fault.nodes[0]
            spec = nodes[node_id]
            if not spec.has_camera:
                raise ConfigError(f"--fault {fault.spec!r}: node {node_id} has no camera to knock")
            turn = make_pose(rotation_from_rotvec(np.array([np.deg2rad(fault.value), 0.0, 0.0])), np.zeros(3))
            nodes[node_id] = dataclasses.replace(spec, node_from_cam=spec.node_from_cam @ turn)
        return dataclasses.replace(chain, nodes=tuple(nodes))

    def view(self, cam_id: int, water: WaterModel) -> ViewFaults | None:
        """The faults of camera ``cam_id``'s view (None: none)."""
        dark = {(f.nodes[0], k) for f in self.of(FaultKind.DEAD_LEDS) for k in range(3)}
        dark |= {(f.nodes[0], f.led) for f in self.of(FaultKind.DEAD_LED)}
        plume = [f for f in self.of(FaultKind.MURKY) if cam_id in f.nodes]
        murky = (WaterModel(turbidity_per_m=water.turbidity_per_m * max(f.value for f in plume),
                            water_type=water.water_type) if plume else None)
        reflections = bool(self.of(FaultKind.REFLECTIONS))
        hidden = any(f.nodes[0] == cam_id for f in self.of(FaultKind.SHEATH_HIDDEN))
        if not (dark or murky or reflections or hidden):
            return None
        return ViewFaults(frozenset(dark), murky, reflections, hidden)

    def apply_to_frames(self, frames: list[Frame], rng: np.random.Generator) -> list[Frame]:
        """The frames that arrive: dead cameras and missing frames dropped, black,
        saturated and corrupt frames replaced, swapped frames relabelled."""
        gone = {f.nodes[0] for f in self.of(FaultKind.DEAD_CAMERA) + self.of(FaultKind.MISSING_FRAME)}
        swap: dict[int, int] = {}
        for f in self.of(FaultKind.SWAPPED_FRAMES):
            swap[f.nodes[0]], swap[f.nodes[1]] = f.nodes[1], f.nodes[0]
        out = []
        for frame in frames:
            if frame.node_id in gone:
                continue
            image = frame.image_rgb
            if any(f.nodes[0] == frame.node_id for f in self.of(FaultKind.BLACK_FRAME)):
                image = np.zeros_like(image)
            if any(f.nodes[0] == frame.node_id for f in self.of(FaultKind.SATURATED_FRAME)):
                image = np.full_like(image, 255)
            if any(f.nodes[0] == frame.node_id for f in self.of(FaultKind.CORRUPT_FRAME)):
                image = corrupt_image(image, rng)
            out.append(Frame(swap.get(frame.node_id, frame.node_id), image, frame.camera))
        return out


def plan_faults(specs: list[str] | tuple[str, ...] | list[Fault], node_count: int) -> FaultPlan:
    """Parse and check ``specs`` against the chain (see the module docstring)."""
    return FaultPlan(tuple(parse_faults(specs, node_count)))


def corrupt_image(image_rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The frame as a broken transfer leaves it: JPEG-encoded, its byte stream cut short
    and a few bytes flipped, decoded again (the lost part decodes grey or garbled)."""
    import cv2

    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
    data = bytearray(jpeg.tobytes()) if ok else bytearray()
    cut = len(data) // 2
    for k in rng.integers(600, max(cut, 601), size=8):  # past the headers
        if k < cut:
            data[k] ^= 0xFF
    broken = cv2.imdecode(np.frombuffer(bytes(data[:cut]) + b"\xff\xd9", np.uint8), cv2.IMREAD_COLOR)
    if broken is None or broken.shape != image_rgb.shape:
        out = image_rgb.copy()
        out[image_rgb.shape[0] // 2:] = 128  # what most decoders show for the lost half
        return out
    return cv2.cvtColor(broken, cv2.COLOR_BGR2RGB)


def add_reflections(
    radiance: np.ndarray,
    range_m: np.ndarray,
    leds_uv: np.ndarray,
    leds_range_m: np.ndarray,
    leds_rgb: np.ndarray,
    water: WaterModel,
    camera: CameraModel,
    rng: np.random.Generator,
) -> int:
    """Specular ghosts (a wet pipe or wall mirrors an LED: same colour, dimmer, a few
    tens of pixels away) and the robot's lamps reflected off the vessel (bright, near
    white) into ``radiance`` (in place). Returns how many spots were added.

    leds_uv : (K, 2) pixels of the LEDs in view; leds_range_m : (K,); leds_rgb : (K, 3)
    """
    from render.water import add_leds

    ghosts = rng.random(len(leds_uv)) < REFLECTION_PROBABILITY
    angle = rng.uniform(0, 2 * np.pi, size=len(leds_uv))
    offset_px = rng.uniform(*REFLECTION_OFFSET_PX, size=len(leds_uv))
    uv = leds_uv + offset_px[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    keep = ghosts & camera.in_image(uv)
    gain = rng.uniform(*REFLECTION_GAIN, size=len(leds_uv))
    lamps_uv = rng.uniform([0, 0], [camera.width - 1, camera.height - 1], size=(LAMP_SPOTS, 2))
    spots_uv = np.vstack([uv[keep], lamps_uv])
    spots_range = np.concatenate([leds_range_m[keep] * 1.3, np.full(LAMP_SPOTS, 2.0)])
    spots_rgb = np.vstack([leds_rgb[keep] * gain[keep, None], np.tile(LAMP_RGB, (LAMP_SPOTS, 1))])
    if len(spots_uv):
        add_leds(radiance, None, spots_uv, spots_range, spots_rgb, water, camera.fx)
    return int(len(spots_uv))


REFLECTION_PROBABILITY = 0.5  # of an LED in view having a ghost
REFLECTION_OFFSET_PX = (8.0, 60.0)
REFLECTION_GAIN = (0.15, 0.6)
LAMP_SPOTS = 2
LAMP_RGB = np.array([3.0, 2.8, 2.4])  # warm white, brighter than an LED: it clips


def sheath_split_u(shape: TetherShape, world_from_cam: np.ndarray, camera: CameraModel, s0_m: float, span_m: float) -> float:
    """The pixel column that splits camera's view of the tether over [s0, s0 + span]
    in two halves (the median u of its projected centreline); the image width if none
    of it is in view."""
    s = np.linspace(s0_m + 0.05, s0_m + span_m, 40)
    points_cam = transform_points(invert_pose(world_from_cam), shape.positions(s))
    front = points_cam[:, 2] > 0.05
    if not np.any(front):
        return float(camera.width)
    uv = camera.project(points_cam[front])
    uv = uv[camera.in_image(uv)]
    return float(np.median(uv[:, 0])) if len(uv) else float(camera.width)
