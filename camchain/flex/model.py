"""The flex-sensor chain of the thesis (ch. 4): planar forward kinematics, the four ways
of bridging the gaps between sensors (noise propagation: `camchain.flex.montecarlo`).

Plane frame (thesis §4.2–4.3): the chain starts at the origin and is deployed along
+y; x is across the deployment. A heading ``psi`` is measured *clockwise* from +y, so a
positive reading bends the chain towards +x, and a straight piece of length ``l`` at
heading ``psi`` moves by ``l * (sin psi, cos psi)`` (eqs. 4.7–4.8). All angles are
radians.

One sensor (eqs. 4.4–4.8): it reads the central angle ``theta`` of its active length
``L``; its chord is ``c = L sin(theta/2) / (theta/2)`` (eq. 4.5 in a form that is exact
at ``theta = 0``), at ``alpha = theta/2`` from the sensor's y axis.

Chaining (eqs. 4.9–4.11). The thesis composes homogeneous transforms
``H_n = [[R(-alpha_n), p_n], [0, 1]]``. Planar rotations commute, so the product
``H_0 H_1 ... H_{n-1} P_n`` is ``sum_n R(-psi_n) p_n`` with ``psi_n`` the running sum of
the frame rotations before piece n, and ``R(-psi) (c sin a, c cos a) = c (sin(psi + a),
cos(psi + a))``. The end point is therefore a sum of chords at cumulative headings: one
``cumsum`` over the sensors instead of a product of 3x3 matrices, which is how the
vectorised code below works. `end_point_by_transforms` is the literal matrix product,
kept as the reference the tests compare against.

Junctions. Eq. 4.9 assumes that "the y-axis of the sensor is at the same angle as the
chord of the previous sensor": the next frame turns by ``alpha`` (``Junction.CHORD``,
the thesis as written; it reproduces the hand check of §4.3 and the figures of §4.3.2).
A real tether has a continuous tangent, which turns by the full ``theta`` over a sensor
(``Junction.TANGENT``); only then does a constant-curvature chain lie on its circle.

Separations ``s`` between sensors (§4.3, figs. 4.11–4.14), ``Method``:

1. ``ARC``: the sensor's arc continues over ``L + s`` (central angle ``theta (L+s)/L``);
   the next frame follows that arc's chord (CHORD) or its end tangent (TANGENT).
2. ``CHORD``: the separation is straight, extending the chord; the next frame is the
   chord (both junctions: the modelled tether arrives along the chord).
3. ``TIP_TANGENT``: straight along the tip's tangent: a separation frame rotated by
   ``phi = alpha`` after the chord frame, i.e. at ``theta`` from the sensor's start; the
   next frame follows it (both junctions agree).
4. ``MEAN``: straight, a separation frame rotated by ``phi = (alpha_n + alpha_{n+1})/2``
   after the chord frame (the mean of the neighbouring readings; the last separation
   uses ``alpha_n``); the next frame follows it (both junctions agree).

With ``s = 0`` there is nothing to bridge and the method is ignored: the chain is
eqs. 4.9–4.11 (CHORD) or the tangent-continuous arc chain (TANGENT). A straight
lead-in (the rig's 7.2 cm, §4.3) precedes the first sensor and an optional straight
lead-out follows the last section along the final heading.

Two consequences worth knowing. (a) The s = 0 chain is the limit of the s > 0 one only
where the junctions agree: methods 3 and 4 tend to the TANGENT chain, method 2 to the
CHORD chain, method 1 to the chain of its junction. (b) Methods 2–4 see only the turn
over the active lengths; a bent tether also turns over every separation, which only
method 1 extrapolates (the γ error of §4.3.3): for a 30 m arc of curvature 0.15 /m
sampled every 10 cm, method 3's noise-free end is about 19 m off, method 1's 0.1 m.
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from camchain import errors
from camchain.errors import FlexError

log = logging.getLogger(__name__)

# A section has at most two straight pieces (the sensor's chord and the separation).
_PIECES = 2


class Method(enum.IntEnum):
    """How the separation between two sensors is modelled (thesis §4.3)."""

    ARC = 1
    CHORD = 2
    TIP_TANGENT = 3
    MEAN = 4

    @classmethod
    def parse(cls, value: int | str | Method) -> Method:
        if isinstance(value, Method):
            return value
        text = str(value).strip().lower().replace("_", "-")
        for m in cls:
            if text in (str(m.value), m.name.lower().replace("_", "-")):
                return m
        known = ", ".join(f"{m.value} ({m.name.lower().replace('_', '-')})" for m in cls)
        raise FlexError(f"unknown separation method {value!r}; choose one of: {known}")


def parse_choice(cls: Any, value: Any, what: str) -> Any:
    """A str-valued Enum member from its value (case-insensitive, '_' or '-'); `FlexError` otherwise."""
    return errors.parse_choice(cls, value, what, error=FlexError,
                               normalise=lambda v: str(v).strip().lower().replace("_", "-"))


class Junction(str, enum.Enum):
    """Where the next frame points after a sensor: the thesis's chord or the tangent."""

    CHORD = "chord"
    TANGENT = "tangent"

    @classmethod
    def parse(cls, value: str | Junction) -> Junction:
        return parse_choice(cls, value, "junction")  # type: ignore[no-any-return]


class NoiseModel(str, enum.Enum):
    """Reading noise: Gaussian with standard deviation sigma, or uniform in +-sigma."""

    GAUSSIAN = "gaussian"
    UNIFORM = "uniform"

    @classmethod
    def parse(cls, value: str | NoiseModel) -> NoiseModel:
        return parse_choice(cls, value, "noise model")  # type: ignore[no-any-return]


def draw_noise(rng: np.random.Generator, shape: tuple[int, ...], sigma_rad: float, noise: NoiseModel | str) -> np.ndarray:
    """Reading noise of the given shape: N(0, sigma^2), or U(-sigma, sigma) (§4.3.2)."""
    sigma_rad = check_sigma_rad(sigma_rad)
    if NoiseModel.parse(noise) is NoiseModel.GAUSSIAN:
        return rng.standard_normal(shape) * sigma_rad
    return rng.uniform(-sigma_rad, sigma_rad, shape)


def check_sigma_rad(sigma_rad: float) -> float:
    sigma_rad = float(sigma_rad)
    if not math.isfinite(sigma_rad) or sigma_rad < 0:
        raise FlexError(f"noise sigma must be finite and >= 0, got {sigma_rad}")
    return sigma_rad


def check_length(name: str, value: float, *, positive: bool) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        need = "> 0" if positive else ">= 0"
        raise FlexError(f"{name} must be finite and {need}, got {value}")
    return value


@dataclass(frozen=True)
class FlexLayout:
    """Where the sensors sit along the tether.

    Parameters
    ----------
    n_sensors : number of sensors, >= 1
    sensor_length_m : active length L of each sensor, m, > 0
    separation_m : gap s after each sensor (the last one included), m, >= 0
    lead_in_m : straight piece from the base to the first sensor, m, >= 0
    lead_out_m : straight piece after the last section, m, >= 0
    """

    n_sensors: int
    sensor_length_m: float
    separation_m: float = 0.0
    lead_in_m: float = 0.0
    lead_out_m: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.n_sensors, bool) or int(self.n_sensors) != self.n_sensors or self.n_sensors < 1:
            raise FlexError(f"the chain needs at least one sensor, got n_sensors={self.n_sensors}")
        object.__setattr__(self, "n_sensors", int(self.n_sensors))
        object.__setattr__(self, "sensor_length_m", check_length("sensor length", self.sensor_length_m, positive=True))
        object.__setattr__(self, "separation_m", check_length("separation", self.separation_m, positive=False))
        object.__setattr__(self, "lead_in_m", check_length("lead-in", self.lead_in_m, positive=False))
        object.__setattr__(self, "lead_out_m", check_length("lead-out", self.lead_out_m, positive=False))

    @property
    def pitch_m(self) -> float:
        """Sampling interval L + s, m."""
        return self.sensor_length_m + self.separation_m

    @property
    def length_m(self) -> float:
        """Tether length the layout covers, m."""
        return self.lead_in_m + self.n_sensors * self.pitch_m + self.lead_out_m

    def sensor_spans_m(self) -> np.ndarray:
        """(N, 2) arc length of each sensor's start and end along the tether, m."""
        start = self.lead_in_m + self.pitch_m * np.arange(self.n_sensors)
        return np.column_stack([start, start + self.sensor_length_m])

    @classmethod
    def for_tether(
        cls, tether_length_m: float, *, sensor_length_m: float, separation_m: float = 0.0, lead_in_m: float = 0.0
    ) -> FlexLayout:
        """As many whole sections (sensor + separation) as fit after the lead-in; the
        remainder becomes a straight lead-out, so the layout is as long as the tether."""
        total = check_length("tether length", tether_length_m, positive=True)
        pitch = check_length("sensor length", sensor_length_m, positive=True) + check_length(
            "separation", separation_m, positive=False
        )
        room = total - check_length("lead-in", lead_in_m, positive=False)
        n = int(math.floor(room / pitch + 1e-9))
        if n < 1:
            raise FlexError(f"no sensor of {pitch:.4g} m pitch fits in a {total:.4g} m tether after a {lead_in_m:.4g} m lead-in")
        return cls(n, sensor_length_m, separation_m, lead_in_m, max(0.0, room - n * pitch))

    def to_json(self) -> dict[str, Any]:
        return {
            "n_sensors": self.n_sensors,
            "sensor_length_m": self.sensor_length_m,
            "separation_m": self.separation_m,
            "sampling_interval_m": self.pitch_m,
            "lead_in_m": self.lead_in_m,
            "lead_out_m": self.lead_out_m,
            "length_m": self.length_m,
        }


def chord_m(theta_rad: np.ndarray, length_m: float) -> np.ndarray:
    """Chord of an arc of length ``length_m`` and central angle ``theta_rad`` (eq. 4.5).

    ``c = L sin(theta/2)/(theta/2)``, equal to ``sqrt(2 r^2 (1 - cos theta))`` with
    ``r = L/theta`` (eq. 4.4) but exact at ``theta = 0`` (where ``c = L``).
    """
    return _chord_from_half(0.5 * np.asarray(theta_rad, dtype=np.float64), length_m)


def _chord_from_half(half_rad: np.ndarray, length_m: float) -> np.ndarray:
    """``L sin(h)/h`` for ``h = theta/2``, equal to L where h = 0."""
    half = np.asarray(half_rad, dtype=np.float64)
    if half.ndim == 0:
        h = float(half)
        return np.float64(length_m * (math.sin(h) / h if h != 0.0 else 1.0))
    ratio = np.sin(half)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio /= half
    zero = half == 0.0
    if zero.any():
        ratio[zero] = 1.0
    ratio *= length_m
    return ratio


def check_angles(theta_rad: Any, n_sensors: int | None = None) -> np.ndarray:
    theta = np.asarray(theta_rad, dtype=np.float64)
    if theta.ndim == 0 or theta.shape[-1] == 0:
        raise FlexError("no sensor angles given")
    if n_sensors is not None and theta.shape[-1] != n_sensors:
        raise FlexError(f"got {theta.shape[-1]} angles for a layout of {n_sensors} sensors")
    if not np.all(np.isfinite(theta)):
        raise FlexError("sensor angles must be finite")
    return theta


def section_pieces(
    theta_rad: np.ndarray, layout: FlexLayout, *, method: Method | int = Method.TIP_TANGENT, junction: Junction | str = Junction.CHORD
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The straight pieces of every section in its own start frame, and its turn.

    Parameters
    ----------
    theta_rad : (..., N) sensor readings (central angles), rad
    layout : the sensor layout (N sensors)
    method, junction : see the module docstring

    Returns
    -------
    lengths_m : (P, ..., N) length of piece 0 (the chord) and, when the method adds a
        straight separation (methods 2-4 with s > 0), piece 1 (P = 2; otherwise P = 1), m
    angles_rad : (P, ..., N) heading of each piece relative to the section's start frame,
        clockwise from its y axis, rad
    turn_rad : (..., N) rotation from this section's start frame to the next's, rad
    """
    theta = check_angles(theta_rad, layout.n_sensors)
    method = Method.parse(method)
    junction = Junction.parse(junction)
    big_l, s = layout.sensor_length_m, layout.separation_m
    alpha = 0.5 * theta  # eq. 4.6a
    if s == 0.0:
        turn = alpha if junction is Junction.CHORD else theta.copy()  # eq. 4.9
        return _chord_from_half(alpha, big_l)[None], alpha[None], turn
    if method is Method.ARC:  # fig. 4.11: one arc of the same curvature over L + s
        theta_ext = theta * ((big_l + s) / big_l)
        half_ext = 0.5 * theta_ext
        turn = half_ext if junction is Junction.CHORD else theta_ext
        return _chord_from_half(half_ext, big_l + s)[None], half_ext[None], turn
    lengths = np.empty((_PIECES,) + theta.shape)
    angles = np.empty((_PIECES,) + theta.shape)
    lengths[0] = _chord_from_half(alpha, big_l)
    angles[0] = alpha
    lengths[1] = s
    if method is Method.CHORD:  # fig. 4.12
        angles[1] = alpha
        return lengths, angles, alpha.copy()
    if method is Method.TIP_TANGENT:  # fig. 4.13: phi = alpha after the chord frame
        phi = alpha
    else:  # fig. 4.14 with phi_1 = (alpha_0 + alpha_2) / 2
        following = np.concatenate([alpha[..., 1:], alpha[..., -1:]], axis=-1)
        phi = 0.5 * (alpha + following)
    angles[1] = alpha + phi
    return lengths, angles, alpha + phi


def _headings(turn_rad: np.ndarray) -> np.ndarray:
    """(..., N) section turns -> (..., N) start heading of each section (exclusive cumsum)."""
    return np.cumsum(turn_rad, axis=-1) - turn_rad


def end_point(
    theta_rad: np.ndarray, layout: FlexLayout, *, method: Method | int = Method.TIP_TANGENT, junction: Junction | str = Junction.CHORD
) -> np.ndarray:
    """End point of the chain in the plane frame (eq. 4.10, as a cumulative sum).

    Parameters
    ----------
    theta_rad : (..., N) sensor readings, rad; leading axes are a batch (iterations)
    layout : the sensor layout

    Returns
    -------
    (..., 2) end point (x across, y along the deployment), m
    """
    lengths, angles, turn = section_pieces(theta_rad, layout, method=method, junction=junction)
    psi = _headings(turn)
    final = psi[..., -1] + turn[..., -1]
    x = layout.lead_out_m * np.sin(final)
    y = layout.lead_in_m + layout.lead_out_m * np.cos(final)
    for length, angle in zip(lengths, angles):
        heading = angle + psi
        x = x + np.einsum("...n,...n->...", length, np.sin(heading))
        y = y + np.einsum("...n,...n->...", length, np.cos(heading))
    return np.stack([x, y], axis=-1)


def joint_points(
    theta_rad: np.ndarray, layout: FlexLayout, *, method: Method | int = Method.TIP_TANGENT, junction: Junction | str = Junction.CHORD
) -> np.ndarray:
    """Every piece end of one chain: base, lead-in end, sensor ends, separation ends, end.

    Parameters
    ----------
    theta_rad : (N,) sensor readings, rad

    Returns
    -------
    (K, 2) points in the plane frame, m, in order along the tether; zero-length
    pieces are skipped, so K <= 2N + 3.
    """
    theta = check_angles(theta_rad, layout.n_sensors)
    if theta.ndim != 1:
        raise FlexError(f"joint_points takes one chain of (N,) angles, got shape {theta.shape}")
    lengths, angles, turn = section_pieces(theta, layout, method=method, junction=junction)
    psi = _headings(turn)
    heading = (psi[None] + angles).T.ravel()  # section-major order: chord, separation
    step = np.broadcast_to(lengths, angles.shape).T.ravel()
    final = psi[-1] + turn[-1]
    heading = np.concatenate([[0.0], heading, [final]])
    step = np.concatenate([[layout.lead_in_m], step, [layout.lead_out_m]])
    keep = step != 0  # a chord is signed: past half a turn it points backwards
    delta = np.column_stack([step * np.sin(heading), step * np.cos(heading)])[keep]
    return np.vstack([np.zeros((1, 2)), np.cumsum(delta, axis=0)])


def modelled_shape(
    theta_rad: np.ndarray,
    layout: FlexLayout,
    *,
    method: Method | int = Method.TIP_TANGENT,
    junction: Junction | str = Junction.CHORD,
    samples_per_arc: int = 12,
) -> np.ndarray:
    """A dense polyline of the tether as the model sees it (for plots).

    Sensors (and method 1's extended arcs) are drawn as circular arcs through their
    chord's end points; with the CHORD junction these arcs meet at kinks, as in the
    thesis's fig. 4.8. Returns (K, 2) points in the plane frame, m.
    """
    theta = check_angles(theta_rad, layout.n_sensors)
    method = Method.parse(method)
    big_l = layout.sensor_length_m
    lengths, angles, turn = section_pieces(theta, layout, method=method, junction=junction)
    psi = _headings(turn)
    t = np.linspace(0.0, 1.0, samples_per_arc + 1)[1:]
    points = [np.zeros(2), np.array([0.0, layout.lead_in_m])]
    here = points[-1]
    for n in range(layout.n_sensors):
        # piece 0 is an arc of central angle 2*half; a sub-arc of fraction t has the
        # chord chord_m(2 half t, arc t) at half*t from the section frame
        half = angles[0, n]
        arc_len = big_l + (layout.separation_m if method is Method.ARC and layout.separation_m > 0 else 0.0)
        sub = chord_m(2.0 * half * t, 1.0) * arc_len * t
        h = psi[n] + half * t
        local = np.column_stack([sub * np.sin(h), sub * np.cos(h)])
        points.extend(here + local)
        here = points[-1]
        if len(lengths) > 1:
            h = psi[n] + angles[1, n]
            here = here + lengths[1, n] * np.array([math.sin(h), math.cos(h)])
            points.append(here)
    final = psi[-1] + turn[-1]
    if layout.lead_out_m > 0:
        points.append(here + layout.lead_out_m * np.array([math.sin(final), math.cos(final)]))
    return np.vstack(points)


def _frame(rotation_rad: float, x: float, y: float) -> np.ndarray:
    """Eq. 4.9: ``H = [[cos(-a), -sin(-a), x], [sin(-a), cos(-a), y], [0, 0, 1]]``."""
    c, s = math.cos(-rotation_rad), math.sin(-rotation_rad)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def end_point_by_transforms(
    theta_rad: np.ndarray, layout: FlexLayout, *, method: Method | int = Method.TIP_TANGENT, junction: Junction | str = Junction.CHORD
) -> np.ndarray:
    """The end point as the literal product of 3x3 homogeneous transforms (eq. 4.10).

    Slow (a Python loop over frames); the reference `end_point` is tested against.
    Each sensor is a frame at its chord's end, rotated by ``alpha`` (CHORD) or
    ``theta`` (TANGENT); methods 3 and 4 add a separation frame rotated by ``phi``
    (fig. 4.14). Returns (2,) end point in the plane frame, m.
    """
    theta = check_angles(theta_rad, layout.n_sensors)
    if theta.ndim != 1:
        raise FlexError(f"end_point_by_transforms takes (N,) angles, got shape {theta.shape}")
    method, junction = Method.parse(method), Junction.parse(junction)
    big_l, s = layout.sensor_length_m, layout.separation_m
    g = _frame(0.0, 0.0, layout.lead_in_m)  # the lead-in: rotation 0, translation (0, 7.2 cm)
    for n, th in enumerate(theta):
        alpha = 0.5 * th
        if s > 0 and method is Method.ARC:
            th_ext = th * (big_l + s) / big_l
            c = float(chord_m(th_ext, big_l + s))
            rot = 0.5 * th_ext if junction is Junction.CHORD else th_ext
            g = g @ _frame(rot, c * math.sin(0.5 * th_ext), c * math.cos(0.5 * th_ext))
            continue
        c = float(chord_m(th, big_l))
        if s == 0:
            rot = alpha if junction is Junction.CHORD else th
            g = g @ _frame(rot, c * math.sin(alpha), c * math.cos(alpha))
        elif method is Method.CHORD:
            g = g @ _frame(alpha, (c + s) * math.sin(alpha), (c + s) * math.cos(alpha))
        else:
            g = g @ _frame(alpha, c * math.sin(alpha), c * math.cos(alpha))
            if method is Method.TIP_TANGENT:
                phi = alpha
            else:
                phi = 0.5 * (alpha + 0.5 * theta[min(n + 1, len(theta) - 1)])
            g = g @ _frame(phi, s * math.sin(phi), s * math.cos(phi))
    p_end = g @ np.array([0.0, layout.lead_out_m, 1.0])  # eq. 4.11: the last point in the last frame
    return p_end[:2]
