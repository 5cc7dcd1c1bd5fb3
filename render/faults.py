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

import enum
from dataclasses import dataclass

from camchain.errors import ConfigError, parse_choice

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
