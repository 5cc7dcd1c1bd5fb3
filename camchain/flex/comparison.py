"""The flex-sensor chain beside the camera chain, as a Monte-Carlo figure.

One noisy draw of the flex chain is not a figure: over noise seeds 1–40 on the
s-curve its end-point error ranges 0.96–29 m. `flex_monte_carlo` lays the thesis's
chain along the true tether (`readings.simulate_readings`), draws the reading noise
``draws`` times (the same draws for every separation method: common random numbers),
runs each method's forward kinematics (eq. 4.10, batched), and reports the RMS
end-point error of the best method on that shape, with its spread and the model
error alone (noise-free readings).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from camchain import constants
from camchain.errors import FlexError
from camchain.flex.model import Junction, Method, NoiseModel, draw_noise, end_point, joint_points
from camchain.flex.readings import simulate_readings

DEFAULT_DRAWS = 400
MIN_DRAWS = 200


def _stats(errors_m: np.ndarray) -> dict[str, float]:
    """RMS, median, 10th and 90th percentile, min and max of (K,) errors, m."""
    return {
        "rms_error_m": float(np.sqrt(np.mean(errors_m**2))),
        "median_error_m": float(np.median(errors_m)),
        "p10_error_m": float(np.percentile(errors_m, 10)),
        "p90_error_m": float(np.percentile(errors_m, 90)),
        "min_error_m": float(errors_m.min()),
        "max_error_m": float(errors_m.max()),
    }


def flex_monte_carlo(
    centreline_m: Any,
    arc_m: Any,
    *,
    rng: np.random.Generator,
    draws: int = DEFAULT_DRAWS,
    sigma_deg: float = constants.FLEX_SIGMA_DEG,
    noise: str | NoiseModel = NoiseModel.GAUSSIAN,
    junction: str | Junction = Junction.TANGENT,
) -> dict[str, Any]:
    """Monte-Carlo end-point error of the flex chain on this tether, per method.

    Parameters
    ----------
    centreline_m : (M, 3) true centreline, world frame, base first, m
    arc_m : (M,) arc length of each point, m
    rng : seeded generator (the reading noise)
    draws : noise draws (at least MIN_DRAWS)

    Returns
    -------
    dict, JSON-ready: ``error_m`` (the headline: RMS 3D end-point error of the best
    method), ``method`` / ``method_name`` (the best, by RMS), its ``median_error_m``,
    ``p10_error_m``, ``p90_error_m``, ``min_error_m``, ``max_error_m``,
    ``model_error_m`` (noise-free readings), ``draws``, ``sigma_deg``, ``noise``,
    ``junction``, ``n_sensors``, ``per_method`` (the same figures for each), and
    ``chain_world_m``: the best method's chain (its joint points, world frame, mm) on the
    noise-free readings (``noise_free``) and on the first noisy draw (``one_draw``), for
    pictures.
    """
    if int(draws) != draws or draws < MIN_DRAWS:
        raise FlexError(f"the flex Monte Carlo needs at least {MIN_DRAWS} draws, got {draws}")
    if not (math.isfinite(sigma_deg) and sigma_deg >= 0):
        raise FlexError(f"sigma must be finite and >= 0 degrees, got {sigma_deg}")
    junction = Junction.parse(junction)
    noise = NoiseModel.parse(noise)
    readings = simulate_readings(centreline_m, arc_m, rng=rng, sigma_rad=0.0, noise=noise)
    theta_true = readings.theta_true_rad
    theta = theta_true + draw_noise(rng, (int(draws), theta_true.size), math.radians(sigma_deg), noise)
    per_method: dict[str, dict[str, Any]] = {}
    for method in Method:
        ends = end_point(theta, readings.layout, method=method, junction=junction)
        errors = np.linalg.norm(readings.plane.to_world(ends) - readings.true_end_world_m, axis=1)
        noise_free = end_point(theta_true, readings.layout, method=method, junction=junction)
        model_error = float(np.linalg.norm(readings.plane.to_world(noise_free[None])[0] - readings.true_end_world_m))
        per_method[method.name.lower().replace("_", "-")] = {
            "method": int(method), **_stats(errors), "model_error_m": model_error,
        }
    best_name = min(per_method, key=lambda name: per_method[name]["rms_error_m"])
    best = per_method[best_name]

    def chain(angles: np.ndarray) -> list[list[float]]:
        points = joint_points(angles, readings.layout, method=best["method"], junction=junction)
        return np.round(readings.plane.to_world(points), 3).tolist()

    return {
        "error_m": best["rms_error_m"],
        "method": best["method"],
        "method_name": best_name,
        **{k: v for k, v in best.items() if k != "method"},
        "draws": int(draws),
        "sigma_deg": float(sigma_deg),
        "noise": noise.value,
        "junction": junction.value,
        "n_sensors": int(readings.layout.n_sensors),
        "per_method": per_method,
        "chain_world_m": {"noise_free": chain(theta_true), "one_draw": chain(theta[0])},
    }
