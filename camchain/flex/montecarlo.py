"""Monte Carlo and first-order propagation of flex-sensor reading noise to the chain's
end point (thesis §4.3.2, eqs. 4.12–4.13, figs. 4.17–4.19).

Error = estimated end point minus the noise-free one, in the plane frame of
`camchain.flex.model` (x across, y along the deployment), metres.

The thesis's text says the readings were ``θ_n ± rand·3.10°`` with rand uniform in
[-1, 1], but its figures (σ_x 9.68 m, y bias −2.79 m, σ_y 3.00 m for 541 sensors) are
what *Gaussian* noise of σ = 3.10° gives with the eq. 4.10 (chord-junction) chain; the
uniform noise of the text gives σ_x ≈ 6.0 m and a bias of ≈ −0.97 m. The thesis's
"absolute average error" is the magnitude of the mean error, not the mean absolute
error. Both statistics are reported here.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camchain.errors import FlexError
from camchain.flex.model import (
    FlexLayout,
    Junction,
    Method,
    NoiseModel,
    check_angles,
    check_length,
    check_sigma_rad,
    draw_noise,
    end_point,
)

log = logging.getLogger(__name__)

# Elements per Monte Carlo chunk (iterations x sensors): ~8 MB per float64 temporary.
DEFAULT_CHUNK_ELEMENTS = 1 << 20


@dataclass(frozen=True)
class AxisStats:
    """Error statistics of one coordinate of the end point, m (error = estimate - truth).

    ``std_m`` is the population standard deviation (eq. 4.3).
    """

    mean_error_m: float
    mean_abs_error_m: float
    std_m: float


@dataclass(frozen=True)
class MonteCarloResult:
    """End-point errors of a noisy flex chain, relative to its noise-free end point.

    Attributes
    ----------
    x, y : error statistics across (x) and along (y) the deployment
    iterations : number of noisy chains drawn
    seconds : wall time of the draw
    nominal_end_m : (2,) noise-free end point, plane frame, m
    samples_error_m : (S, 2) the first S errors (S <= keep_samples), for histograms
    """

    x: AxisStats
    y: AxisStats
    iterations: int
    seconds: float
    sigma_rad: float
    noise: NoiseModel
    method: Method
    junction: Junction
    layout: FlexLayout
    nominal_end_m: np.ndarray
    samples_error_m: np.ndarray = field(repr=False)

    def to_json(self) -> dict[str, Any]:
        return {
            "x_mean_error_m": self.x.mean_error_m,
            "x_mean_abs_error_m": self.x.mean_abs_error_m,
            "x_std_m": self.x.std_m,
            "y_mean_error_m": self.y.mean_error_m,
            "y_mean_abs_error_m": self.y.mean_abs_error_m,
            "y_std_m": self.y.std_m,
            "iterations": self.iterations,
            "seconds": self.seconds,
            "sigma_deg": math.degrees(self.sigma_rad),
            "noise": self.noise.value,
            "method": int(self.method),
            "junction": self.junction.value,
            "layout": self.layout.to_json(),
            "nominal_end_m": [float(v) for v in self.nominal_end_m],
        }


def _check_iterations(iterations: int) -> int:
    """The number of noisy chains as an int; `FlexError` unless it is a positive integer."""
    if isinstance(iterations, bool) or int(iterations) != iterations or iterations < 1:
        raise FlexError(f"iterations must be a positive integer, got {iterations}")
    return int(iterations)


def _chunk_size(chunk_iterations: int | None, n_sensors: int) -> int:
    """Chains per chunk: ``chunk_iterations``, or about 2^20 angles' worth if it is not given."""
    chunk = int(chunk_iterations) if chunk_iterations else max(1, DEFAULT_CHUNK_ELEMENTS // n_sensors)
    if chunk < 1:
        raise FlexError(f"chunk size must be >= 1, got {chunk_iterations}")
    return chunk


def _merge_moments(
    count: int, mean: np.ndarray, m2: np.ndarray, err: np.ndarray
) -> tuple[int, np.ndarray, np.ndarray]:
    """Merge a (k, 2) chunk of errors, m, into the running count, (2,) mean, m, and (2,) sum
    of squared deviations, m^2 (Chan et al.'s pairwise update)."""
    k = len(err)
    c_mean = err.mean(axis=0)
    c_m2 = ((err - c_mean) ** 2).sum(axis=0)
    delta = c_mean - mean
    total = count + k
    mean = mean + delta * (k / total)
    m2 = m2 + c_m2 + delta**2 * (count * k / total)
    count = total
    return count, mean, m2


def _draw_errors(
    theta0: np.ndarray,
    nominal: np.ndarray,
    layout: FlexLayout,
    *,
    sigma_rad: float,
    iterations: int,
    chunk: int,
    rng: np.random.Generator,
    noise: NoiseModel,
    method: Method,
    junction: Junction,
    keep_samples: int,
    progress: bool = False,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run the noisy chains chunk by chunk: count, (2,) mean error, m, (2,) sum of squared
    deviations, m^2, (2,) sum of absolute errors, m, and the (S, 2) first errors kept, m.

    After the first chunk the expected total time is logged (when it is over a few
    seconds); ``progress`` shows a tqdm bar."""
    from tqdm import tqdm

    n = layout.n_sensors
    count = 0
    mean = np.zeros(2)
    m2 = np.zeros(2)
    abs_sum = np.zeros(2)
    kept: list[np.ndarray] = []
    n_kept = 0
    done = 0
    start = time.perf_counter()
    bar = tqdm(total=iterations, desc="monte carlo", unit="chain", unit_scale=True, leave=False,
               disable=not progress)
    while done < iterations:
        k = min(chunk, iterations - done)
        theta = draw_noise(rng, (k, n), sigma_rad, noise)
        theta += theta0
        err = end_point(theta, layout, method=method, junction=junction) - nominal
        count, mean, m2 = _merge_moments(count, mean, m2, err)
        abs_sum += np.abs(err).sum(axis=0)
        if n_kept < keep_samples:
            take = err[: keep_samples - n_kept]
            kept.append(take)
            n_kept += len(take)
        if done == 0 and k < iterations:
            _log_estimate(time.perf_counter() - start, k, iterations, n)
        done += k
        bar.update(k)
    bar.close()
    samples = np.concatenate(kept) if kept else np.zeros((0, 2))
    return count, mean, m2, abs_sum, samples


def _log_estimate(first_chunk_s: float, chunk: int, iterations: int, n_sensors: int) -> None:
    """Log the expected wall time of the whole draw from its first chunk's."""
    total_s = first_chunk_s * iterations / chunk
    if total_s > 5.0:
        log.info("monte carlo: %d chains of %d sensors, about %.0f s (%.1f min) at %.2g chains/s",
                 iterations, n_sensors, total_s, total_s / 60.0, chunk / max(first_chunk_s, 1e-9))


def monte_carlo(
    theta_nominal_rad: np.ndarray,
    layout: FlexLayout,
    *,
    sigma_rad: float,
    iterations: int,
    rng: np.random.Generator,
    noise: NoiseModel | str = NoiseModel.GAUSSIAN,
    method: Method | int = Method.TIP_TANGENT,
    junction: Junction | str = Junction.CHORD,
    chunk_iterations: int | None = None,
    keep_samples: int = 100_000,
    progress: bool = False,
) -> MonteCarloResult:
    """Propagate reading noise to the end point by simulation (the thesis's §4.3.2 study).

    Each iteration reads ``theta_nominal + noise`` and runs the chain; the error is the
    estimated end point minus the noise-free one. Work is done in chunks of
    ``chunk_iterations`` chains (default: about 2^20 angles per chunk), so memory stays
    bounded for any number of iterations; statistics are merged chunk by chunk
    (Chan et al.'s pairwise update).

    Parameters
    ----------
    theta_nominal_rad : (N,) noise-free readings, rad
    layout : sensor layout (N sensors)
    sigma_rad : noise standard deviation (gaussian) or half-width (uniform), rad, >= 0
    iterations : number of noisy chains, >= 1
    rng : seeded generator
    progress : show a progress bar (the expected time is logged after the first chunk)
    """
    theta0 = check_angles(theta_nominal_rad, layout.n_sensors)
    if theta0.ndim != 1:
        raise FlexError(f"nominal angles must be (N,), got shape {theta0.shape}")
    sigma_rad = check_sigma_rad(sigma_rad)
    noise, method, junction = NoiseModel.parse(noise), Method.parse(method), Junction.parse(junction)
    iterations = _check_iterations(iterations)
    n = layout.n_sensors
    chunk = _chunk_size(chunk_iterations, n)
    nominal = end_point(theta0, layout, method=method, junction=junction)
    start = time.perf_counter()
    count, mean, m2, abs_sum, samples = _draw_errors(
        theta0, nominal, layout, sigma_rad=sigma_rad, iterations=iterations, chunk=chunk, rng=rng, noise=noise,
        method=method, junction=junction, keep_samples=keep_samples, progress=progress,
    )
    seconds = time.perf_counter() - start
    std = np.sqrt(m2 / count)
    mae = abs_sum / count
    log.debug("monte carlo: %d x %d sensors in %.2f s", iterations, n, seconds)
    return MonteCarloResult(
        x=AxisStats(float(mean[0]), float(mae[0]), float(std[0])),
        y=AxisStats(float(mean[1]), float(mae[1]), float(std[1])),
        iterations=iterations,
        seconds=seconds,
        sigma_rad=sigma_rad,
        noise=noise,
        method=method,
        junction=junction,
        layout=layout,
        nominal_end_m=nominal,
        samples_error_m=samples,
    )


def end_point_jacobian(
    theta_rad: np.ndarray, layout: FlexLayout, *, method: Method | int = Method.TIP_TANGENT, junction: Junction | str = Junction.CHORD, step_rad: float = 1e-6
) -> np.ndarray:
    """(2, N) partial derivatives of the end point with respect to each reading, m/rad
    (central differences, all N perturbations evaluated as one batch)."""
    theta = check_angles(theta_rad, layout.n_sensors)
    n = layout.n_sensors
    eye = np.eye(n) * step_rad
    batch = np.concatenate([theta[None] + eye, theta[None] - eye])
    ends = end_point(batch, layout, method=method, junction=junction)
    return ((ends[:n] - ends[n:]) / (2.0 * step_rad)).T


def linear_std_m(
    theta_rad: np.ndarray,
    layout: FlexLayout,
    *,
    sigma_rad: float,
    noise: NoiseModel | str = NoiseModel.GAUSSIAN,
    method: Method | int = Method.TIP_TANGENT,
    junction: Junction | str = Junction.CHORD,
) -> np.ndarray:
    """First-order end-point standard deviation (eqs. 4.12–4.13), (2,) m in x and y.

    ``sigma_G = sqrt(sum_i (df/dtheta_i sigma_theta)^2)``; for uniform noise in +-sigma
    the reading's standard deviation is sigma/sqrt(3). Valid while the heading error
    stays small; along the deployment of a straight chain the first-order term is zero.
    """
    sd = check_sigma_rad(sigma_rad) / (1.0 if NoiseModel.parse(noise) is NoiseModel.GAUSSIAN else math.sqrt(3.0))
    jac = end_point_jacobian(theta_rad, layout, method=method, junction=junction)
    return np.sqrt(np.sum((jac * sd) ** 2, axis=1))


def required_sigma_rad(
    target_std_m: float,
    theta_rad: np.ndarray,
    layout: FlexLayout,
    *,
    axis: int = 0,
    noise: NoiseModel | str = NoiseModel.GAUSSIAN,
    method: Method | int = Method.TIP_TANGENT,
    junction: Junction | str = Junction.CHORD,
) -> float:
    """Reading noise at which the first-order end-point σ along ``axis`` (0 = x across,
    1 = y along) equals ``target_std_m`` (the thesis's fig. 4.19 question), rad."""
    target = check_length("target standard deviation", target_std_m, positive=True)
    gain = float(linear_std_m(theta_rad, layout, sigma_rad=1.0, noise=noise, method=method, junction=junction)[axis])
    if gain <= 0:
        raise FlexError("the end point does not depend on the readings along that axis to first order")
    return target / gain
