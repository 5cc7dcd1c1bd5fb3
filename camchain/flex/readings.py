"""Flex readings simulated from a tether centreline, and the flex chain scored against it.

The flex chain is planar (thesis ch. 4), so a 3D centreline is projected onto its
best-fit plane (least squares, through the centroid). Plane frame, as in
`camchain.flex.model`: origin at the base, y along the base's tangent (the deployment
direction, known to the flex chain as on the thesis's rig), x = y × n across, with the
normal n pointing to world +z where it can (so for a horizontal tether leaving along
world +x, plane x is world −y). A reading is the true central angle over a sensor's
active length: the change of the projected tangent's heading (clockwise from +y)
between the sensor's two ends, located by the tether's own arc length; then noise.

This module takes a plain (M, 3) polyline and its (M,) arc lengths: camchain's core
never imports the simulator (`render`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from camchain import constants
from camchain.errors import FlexError
from camchain.flex.model import FlexLayout, Junction, Method, NoiseModel, draw_noise, end_point

# Below this ratio of the second to the first singular value the polyline is a line
# and its best-fit plane is chosen to contain world z (or world y for a vertical line).
_LINE_RATIO = 1e-9


@dataclass(frozen=True)
class PlaneFrame:
    """The best-fit plane of a centreline, with its in-plane axes in world coordinates.

    Attributes
    ----------
    origin_world_m : (3,) the tether's base, world frame, m
    world_from_plane : (3, 3) columns: plane x (across), plane y (deployment), normal
    rms_out_of_plane_m : RMS distance of the centreline from the plane, m
    """

    origin_world_m: np.ndarray
    world_from_plane: np.ndarray
    rms_out_of_plane_m: float

    def to_plane(self, points_world_m: np.ndarray) -> np.ndarray:
        """(K, 3) world points -> (K, 2) plane coordinates (x, y), m."""
        return (np.asarray(points_world_m, dtype=float) - self.origin_world_m) @ self.world_from_plane[:, :2]

    def to_world(self, points_plane_m: np.ndarray) -> np.ndarray:
        """(K, 2) plane coordinates -> (K, 3) world points on the plane through the base, m."""
        return self.origin_world_m + np.asarray(points_plane_m, dtype=float) @ self.world_from_plane[:, :2].T


def _check_centreline(centreline_m: Any, arc_m: Any) -> tuple[np.ndarray, np.ndarray]:
    points = np.asarray(centreline_m, dtype=np.float64)
    arc = np.asarray(arc_m, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
        raise FlexError(f"centreline must be an (M, 3) polyline with M >= 2, got shape {points.shape}")
    if arc.shape != (points.shape[0],):
        raise FlexError(f"arc lengths must be ({points.shape[0]},) to match the centreline, got shape {arc.shape}")
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(arc))):
        raise FlexError("centreline and arc lengths must be finite")
    if np.any(np.diff(arc) <= 0):
        raise FlexError("arc lengths must increase strictly along the centreline")
    return points, arc - arc[0]


def best_fit_plane(centreline_m: Any, arc_m: Any) -> PlaneFrame:
    """The plane frame of a centreline (see the module docstring).

    Parameters
    ----------
    centreline_m : (M, 3) world positions from the base to the end, m
    arc_m : (M,) arc length of each point, m, strictly increasing
    """
    points, arc = _check_centreline(centreline_m, arc_m)
    centred = points - points.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    tangent0 = _base_tangent(points, arc)
    if sv[0] == 0:
        raise FlexError("centreline has zero extent")
    if sv[1] <= _LINE_RATIO * sv[0]:  # a straight tether: any plane through it fits
        helper = np.array([0.0, 0.0, 1.0]) if abs(tangent0[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
        normal = helper - (helper @ tangent0) * tangent0
    else:
        normal = vt[2]
    normal = normal / np.linalg.norm(normal)
    for axis in (2, 1, 0):  # orient the normal deterministically, preferably to world up
        if abs(normal[axis]) > 1e-12:
            normal = normal * np.sign(normal[axis])
            break
    y_axis = tangent0 - (tangent0 @ normal) * normal
    if np.linalg.norm(y_axis) < 1e-9:
        raise FlexError("the tether leaves the base perpendicular to its best-fit plane; no planar deployment direction")
    y_axis /= np.linalg.norm(y_axis)
    x_axis = np.cross(y_axis, normal)
    rms = float(np.sqrt(np.mean((centred @ normal) ** 2)))
    return PlaneFrame(points[0].copy(), np.column_stack([x_axis, y_axis, normal]), rms)


def _tangents(points: np.ndarray, arc: np.ndarray) -> np.ndarray:
    """(M, k) derivative of the points by arc length (second order, also at the ends)."""
    if len(arc) < 3:
        return np.repeat((points[1:] - points[:1]) / (arc[1] - arc[0]), 2, axis=0)
    return np.gradient(points, arc, axis=0, edge_order=2)


def _base_tangent(points: np.ndarray, arc: np.ndarray) -> np.ndarray:
    d = _tangents(points, arc)[0]
    return d / np.linalg.norm(d)


def _heading_at(plane_xy: np.ndarray, arc: np.ndarray, s_m: np.ndarray) -> np.ndarray:
    """Unwrapped heading (clockwise from plane +y) of the projected tangent at arc s, rad.

    Vertex tangents by second-order differences in arc length, interpolated linearly.
    """
    tangent = _tangents(plane_xy, arc)
    heading = np.unwrap(np.arctan2(tangent[:, 0], tangent[:, 1]))
    return np.interp(s_m, arc, heading)


@dataclass(frozen=True)
class FlexReadings:
    """Simulated readings of a flex chain laid along a centreline.

    Attributes
    ----------
    layout : where the sensors sit (N sensors)
    theta_true_rad : (N,) true central angle of each sensor's active length, rad
    theta_measured_rad : (N,) the same plus noise, rad
    plane : the projection plane
    true_end_plane_m : (2,) the centreline's end projected into the plane frame, m
    """

    layout: FlexLayout
    theta_true_rad: np.ndarray
    theta_measured_rad: np.ndarray
    sigma_rad: float
    noise: NoiseModel
    plane: PlaneFrame
    true_end_plane_m: np.ndarray
    true_end_world_m: np.ndarray


def simulate_readings(
    centreline_m: Any,
    arc_m: Any,
    *,
    rng: np.random.Generator,
    sensor_length_m: float = constants.FLEX_SENSOR_LENGTH_M,
    separation_m: float = constants.FLEX_SEPARATION_M,
    lead_in_m: float = constants.FLEX_LEAD_IN_M,
    sigma_rad: float = math.radians(constants.FLEX_SIGMA_DEG),
    noise: NoiseModel | str = NoiseModel.GAUSSIAN,
) -> FlexReadings:
    """Lay a flex chain along the centreline and read it.

    The layout is `FlexLayout.for_tether`: as many whole sections (sensor +
    separation) as fit after the lead-in; the rest is a straight lead-out.

    Parameters
    ----------
    centreline_m : (M, 3) world positions from the base to the end, m
    arc_m : (M,) arc length of each point, m
    rng : seeded generator for the reading noise
    """
    points, arc = _check_centreline(centreline_m, arc_m)
    layout = FlexLayout.for_tether(arc[-1], sensor_length_m=sensor_length_m, separation_m=separation_m, lead_in_m=lead_in_m)
    plane = best_fit_plane(points, arc)
    plane_xy = plane.to_plane(points)
    spans = layout.sensor_spans_m()
    heading = _heading_at(plane_xy, arc, spans.ravel()).reshape(spans.shape)
    theta_true = heading[:, 1] - heading[:, 0]
    noise = NoiseModel.parse(noise)
    theta_measured = theta_true + draw_noise(rng, theta_true.shape, sigma_rad, noise)
    return FlexReadings(
        layout=layout,
        theta_true_rad=theta_true,
        theta_measured_rad=theta_measured,
        sigma_rad=float(sigma_rad),
        noise=noise,
        plane=plane,
        true_end_plane_m=plane_xy[-1].copy(),
        true_end_world_m=points[-1].copy(),
    )


def _vec(v: np.ndarray) -> list[float]:
    return [float(x) for x in v]


def _check_sigma_deg(sigma_deg: float) -> float:
    """The reading noise as a float, degrees; `FlexError` unless it is finite and >= 0."""
    sigma_deg = float(sigma_deg)
    if not (math.isfinite(sigma_deg) and sigma_deg >= 0):
        raise FlexError(f"sigma must be finite and >= 0 degrees, got {sigma_deg}")
    return sigma_deg


def _plane_json(plane: PlaneFrame) -> dict[str, Any]:
    """The ``plane`` entry of `compare_flex`'s result: origin (3,) m, unit axes (3,), RMS m."""
    return {
        "origin_world_m": _vec(plane.origin_world_m),
        "x_axis_world": _vec(plane.world_from_plane[:, 0]),
        "y_axis_world": _vec(plane.world_from_plane[:, 1]),
        "normal_world": _vec(plane.world_from_plane[:, 2]),
        "rms_out_of_plane_m": plane.rms_out_of_plane_m,
    }


def _compare_json(
    readings: FlexReadings,
    estimate: np.ndarray,
    noise_free: np.ndarray,
    *,
    method: Method,
    junction: Junction,
    sigma_deg: float,
) -> dict[str, Any]:
    """`compare_flex`'s JSON-ready result from the (2,) plane-frame end points (m) of the
    chain on the measured (``estimate``) and the true (``noise_free``) readings."""
    layout = readings.layout
    plane = readings.plane
    estimate_world = plane.to_world(estimate[None])[0]
    error_plane = estimate - readings.true_end_plane_m
    error_world = estimate_world - readings.true_end_world_m
    return {
        "layout": layout.to_json(),
        "method": int(method),
        "method_name": method.name.lower().replace("_", "-"),
        "junction": junction.value,
        "noise": {"model": readings.noise.value, "sigma_deg": sigma_deg},
        "plane": _plane_json(plane),
        "true_end_plane_m": _vec(readings.true_end_plane_m),
        "estimated_end_plane_m": _vec(estimate),
        "error_plane_m": _vec(error_plane),
        "error_plane_norm_m": float(np.linalg.norm(error_plane)),
        "noise_free_end_plane_m": _vec(noise_free),
        "model_error_plane_m": _vec(noise_free - readings.true_end_plane_m),
        "true_end_world_m": _vec(readings.true_end_world_m),
        "estimated_end_world_m": _vec(estimate_world),
        "error_world_m": _vec(error_world),
        "error_world_norm_m": float(np.linalg.norm(error_world)),
        "error_m": float(np.linalg.norm(error_world)),
        "theta_true_deg": _vec(np.degrees(readings.theta_true_rad)),
        "theta_measured_deg": _vec(np.degrees(readings.theta_measured_rad)),
    }


def compare_flex(
    centreline_m: Any,
    arc_m: Any,
    *,
    rng: np.random.Generator,
    sensor_length_m: float = constants.FLEX_SENSOR_LENGTH_M,
    separation_m: float = constants.FLEX_SEPARATION_M,
    method: int | str | Method = Method.TIP_TANGENT,
    sigma_deg: float = constants.FLEX_SIGMA_DEG,
    lead_in_m: float = constants.FLEX_LEAD_IN_M,
    noise: str | NoiseModel = NoiseModel.GAUSSIAN,
    junction: str | Junction = Junction.TANGENT,
) -> dict[str, Any]:
    """The flex-sensor chain's estimate of the tether's end, scored against the truth.

    Simulates one set of noisy readings from the true centreline (`simulate_readings`),
    runs the flex chain's forward kinematics on them, and compares its end point with
    the centreline's end. The ground truth is used only to make the readings and to
    score. The junction defaults to TANGENT (the next sensor starts along the tip's
    tangent): with the default method 3 and s > 0 the thesis's CHORD junction gives
    the same chain.

    Parameters
    ----------
    centreline_m : (M, 3) true tether centreline, world frame, base first, m
    arc_m : (M,) arc length of each point, m, strictly increasing
    rng : seeded generator (reading noise)
    sensor_length_m, separation_m, lead_in_m : layout, m
    method : separation method 1-4 (or its name)
    sigma_deg : reading noise, degrees (σ for gaussian, half-width for uniform), >= 0
    noise : "gaussian" or "uniform"
    junction : "tangent" or "chord"

    Returns
    -------
    dict, JSON-ready (plain floats, ints, strings and lists):

    - ``layout``: ``n_sensors``, ``sensor_length_m``, ``separation_m``,
      ``sampling_interval_m``, ``lead_in_m``, ``lead_out_m``, ``length_m``
    - ``method`` (1-4), ``method_name``, ``junction``
    - ``noise``: ``{"model": "gaussian"|"uniform", "sigma_deg": float}``
    - ``plane``: ``origin_world_m`` (3), ``x_axis_world``, ``y_axis_world``,
      ``normal_world`` (unit 3-vectors), ``rms_out_of_plane_m``
    - ``true_end_plane_m`` (2): the true end projected into the plane (x across, y along)
    - ``estimated_end_plane_m`` (2), ``error_plane_m`` (2) = estimate − true,
      ``error_plane_norm_m``
    - ``noise_free_end_plane_m`` (2), ``model_error_plane_m`` (2): the chain on the true
      readings minus the true end (the error of the model alone, without noise)
    - ``true_end_world_m`` (3), ``estimated_end_world_m`` (3): the planar estimate lifted
      back to 3D on the plane through the base, ``error_world_m`` (3) = estimate − true,
      ``error_world_norm_m`` (it includes the end's distance from the plane, which a
      planar chain cannot see)
    - ``error_m``: the headline figure, equal to ``error_world_norm_m`` (the flex
      chain's 3D end-point error, to sit beside the camera chain's robot error)
    - ``theta_true_deg``, ``theta_measured_deg`` (N): the readings, degrees
    """
    sigma_deg = _check_sigma_deg(sigma_deg)
    method = Method.parse(method)
    junction = Junction.parse(junction)
    readings = simulate_readings(
        centreline_m, arc_m, rng=rng, sensor_length_m=sensor_length_m, separation_m=separation_m,
        lead_in_m=lead_in_m, sigma_rad=math.radians(sigma_deg), noise=noise,
    )
    layout = readings.layout
    estimate = end_point(readings.theta_measured_rad, layout, method=method, junction=junction)
    noise_free = end_point(readings.theta_true_rad, layout, method=method, junction=junction)
    return _compare_json(readings, estimate, noise_free, method=method, junction=junction, sigma_deg=sigma_deg)
