"""The separation-angle error γ of the flex chain (thesis §4.3.3, eqs. 4.14–4.18).

The separations between sensors carry no sensor, so a bend γ there is invisible. Plane
frame and heading convention as in `camchain.flex.model` (y along the deployment, headings
clockwise from +y, radians).

- One section (eqs. 4.14–4.17): a straight sensor (c = L) followed by a separation s
  that is really at γ; the model puts the section's end at (0, L + s), the tether has
  it at (s sin γ, L + s cos γ).
- The inward spiral (fig. 4.25): every separation of a straight-reading chain is bent
  by the same γ, so the true tether curls while the model stays on the y axis; the
  mean squared error (eq. 4.18) is taken over all 2N piece ends (the thesis's 600
  points for 300 sections).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from camchain.errors import FlexError


def _gammas(gamma_rad: Any) -> np.ndarray:
    gamma = np.atleast_1d(np.asarray(gamma_rad, dtype=np.float64))
    if gamma.ndim != 1 or gamma.size == 0:
        raise FlexError("give at least one separation angle gamma")
    if not np.all(np.isfinite(gamma)):
        raise FlexError("separation angles gamma must be finite")
    return gamma


def _lengths(sensor_length_m: float, separation_m: float) -> tuple[float, float]:
    big_l, s = float(sensor_length_m), float(separation_m)
    if not (math.isfinite(big_l) and big_l > 0):
        raise FlexError(f"sensor length must be finite and > 0, got {sensor_length_m}")
    if not (math.isfinite(s) and s >= 0):
        raise FlexError(f"separation must be finite and >= 0, got {separation_m}")
    return big_l, s


def single_section_error_m(gamma_rad: Any, *, sensor_length_m: float, separation_m: float) -> np.ndarray:
    """Actual minus modelled end of one straight section whose separation is at γ.

    Eqs. 4.16–4.17 with α_0 = 0: (s sin γ, s cos γ − s). At γ = 90° this is (s, −s),
    the thesis's (4.463, −4.463) cm (figs. 4.22–4.23).

    Parameters
    ----------
    gamma_rad : (G,) separation angles, rad

    Returns
    -------
    (G, 2) x and y deviation, m
    """
    gamma = _gammas(gamma_rad)
    _, s = _lengths(sensor_length_m, separation_m)
    return np.column_stack([s * np.sin(gamma), s * np.cos(gamma) - s])


@dataclass(frozen=True)
class SpiralResult:
    """The inward-spiral worst case for a range of γ.

    Attributes
    ----------
    gamma_rad : (G,) separation bend applied to every section, rad
    mse_x_m2, mse_y_m2 : (G,) mean squared error over the 2N piece ends (eq. 4.18), m²
    end_error_m : (G, 2) modelled minus actual end point, m
    n_points : number of points in the MSE (2N)
    """

    gamma_rad: np.ndarray
    mse_x_m2: np.ndarray
    mse_y_m2: np.ndarray
    end_error_m: np.ndarray
    n_points: int
    n_sections: int
    sensor_length_m: float
    separation_m: float

    def to_json(self) -> dict[str, Any]:
        return {
            "gamma_deg": np.degrees(self.gamma_rad).tolist(),
            "mse_x_m2": self.mse_x_m2.tolist(),
            "mse_y_m2": self.mse_y_m2.tolist(),
            "end_error_x_m": self.end_error_m[:, 0].tolist(),
            "end_error_y_m": self.end_error_m[:, 1].tolist(),
            "n_points": self.n_points,
            "n_sections": self.n_sections,
            "sensor_length_m": self.sensor_length_m,
            "separation_m": self.separation_m,
        }


def spiral_points_m(gamma_rad: float, *, n_sections: int, sensor_length_m: float, separation_m: float) -> np.ndarray:
    """(2N, 2) actual piece ends (sensor end, separation end, ...) of the spiral, m.

    Section k's sensor lies at heading kγ and its separation at (k+1)γ: each
    separation turns the tether by γ and the next sensor follows it (eqs. 4.16–4.17
    applied section after section, fig. 4.25).
    """
    big_l, s = _lengths(sensor_length_m, separation_m)
    if int(n_sections) != n_sections or n_sections < 1:
        raise FlexError(f"the spiral needs at least one section, got {n_sections}")
    k = np.arange(int(n_sections))
    heading = np.column_stack([k * gamma_rad, (k + 1) * gamma_rad]).ravel()
    step = np.tile([big_l, s], int(n_sections))
    return np.cumsum(np.column_stack([step * np.sin(heading), step * np.cos(heading)]), axis=0)


def spiral_mse(gamma_rad: Any, *, n_sections: int, sensor_length_m: float, separation_m: float) -> SpiralResult:
    """MSE in x and y (eq. 4.18) of the straight model against the γ spiral.

    The model reads 0 everywhere, so its piece ends sit on the y axis at the same arc
    lengths as the spiral's.
    """
    gamma = _gammas(gamma_rad)
    big_l, s = _lengths(sensor_length_m, separation_m)
    model = spiral_points_m(0.0, n_sections=n_sections, sensor_length_m=big_l, separation_m=s)
    mse_x, mse_y, end = [], [], []
    for g in gamma:
        actual = spiral_points_m(float(g), n_sections=n_sections, sensor_length_m=big_l, separation_m=s)
        d = actual - model
        mse_x.append(float(np.mean(d[:, 0] ** 2)))
        mse_y.append(float(np.mean(d[:, 1] ** 2)))
        end.append(model[-1] - actual[-1])
    return SpiralResult(
        gamma_rad=gamma,
        mse_x_m2=np.array(mse_x),
        mse_y_m2=np.array(mse_y),
        end_error_m=np.array(end),
        n_points=len(model),
        n_sections=int(n_sections),
        sensor_length_m=big_l,
        separation_m=s,
    )
