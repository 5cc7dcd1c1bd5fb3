"""Powell's dogleg, step for step as gtsam's `DoglegOptimizer` takes it (multifrontal
Cholesky, one trust-region step per iteration), driven from Python.

gtsam's optimiser spends about twice the work of its parts per iteration on a 121-node
LED graph (19 ms against 7 ms: linearise, eliminate, Newton and steepest-descent
points, the trial's error); calling the parts directly gives the same iterates
(`tests/camchain/graph/test_dogleg.py`) in less time. The algorithm (gtsam
`DoglegOptimizerImpl::Iterate`, `ComputeDoglegPoint`, `ComputeBlend`; Nocedal & Wright,
*Numerical Optimization*, 2nd ed., §4.1): with the Gauss–Newton point x_n and the
steepest-descent (Cauchy) point x_u of the linearised graph, the step is x_n if
‖x_n‖ ≤ Δ, Δ·x_u/‖x_u‖ if ‖x_u‖ ≥ Δ, else the blend (1 − τ)x_u + τx_n on the trust
region's boundary; with the gain ratio ρ = (f(x) − f(x + step)) / (M(0) − M(step)) the
region grows to max(Δ, 3‖step‖) if ρ ≥ 0.75, halves if ρ < 0.25, and a step that raises
the error is retried at half the radius (down to 1e-5).
"""

from __future__ import annotations

import math

import gtsam
import numpy as np

DELTA_MIN = 1e-5  # gtsam's smallest trust region


class DoglegRun:
    """The finished run: its iterations (as `gtsam.NonlinearOptimizer.iterations`)."""

    def __init__(self, iterations: int) -> None:
        self._iterations = iterations

    def iterations(self) -> int:
        return self._iterations


def dogleg_point(delta: float, dx_u: gtsam.VectorValues, dx_n: gtsam.VectorValues) -> gtsam.VectorValues:
    """The dogleg step for trust region ``delta`` (gtsam `ComputeDoglegPoint`)."""
    uu, nn = dx_u.squaredNorm(), dx_n.squaredNorm()
    if delta * delta < uu:
        return dx_u.scale(math.sqrt(delta * delta / uu))
    if delta * delta < nn:
        # ‖(1 − τ)x_u + τx_n‖ = Δ for τ in [0, 1] (gtsam `ComputeBlend`)
        un = dx_u.dot(dx_n)
        a, b, c = uu - 2.0 * un + nn, 2.0 * (un - uu), uu - delta * delta
        root = math.sqrt(b * b - 4.0 * a * c)
        eps = np.finfo(float).eps
        tau1, tau2 = (-b + root) / (2.0 * a), (-b - root) / (2.0 * a)
        if -eps < tau1 < 1.0 + eps:
            tau = tau1
        elif -eps < tau2 < 1.0 + eps:
            tau = tau2
        else:
            raise RuntimeError(f"dogleg blend: the quadratic formula failed (τ = {tau1}, {tau2})")
        blend = dx_u.scale(1.0 - tau)
        blend.addInPlace(dx_n.scale(tau))  # type: ignore[attr-defined]
        return blend
    return dx_n


def dogleg_optimize(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, *, max_iterations: int, relative_tol: float,
    absolute_tol: float, delta: float = 1.0,
) -> tuple[DoglegRun, gtsam.Values]:
    """Optimise ``graph`` from ``values`` (gtsam `NonlinearOptimizer::defaultOptimize`
    around `DoglegOptimizer::iterate`); raises RuntimeError where gtsam would (an
    indeterminate system)."""
    ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    error = graph.error(values)
    iterations = 0
    while iterations < max_iterations and math.isfinite(error) and error > 0.0:
        bayes_tree = graph.linearize(values).eliminateMultifrontal(ordering)
        dx_u, dx_n = bayes_tree.optimizeGradientSearch(), bayes_tree.optimize()
        m_error = bayes_tree.error(gtsam.VectorValues.Zero(dx_u))
        while True:
            step = dogleg_point(delta, dx_u, dx_n)
            trial = values.retract(step)
            trial_error = graph.error(trial)
            new_m_error = bayes_tree.error(step)
            if abs(error - trial_error) < 1e-15 or abs(m_error - new_m_error) < 1e-15:
                rho = 0.5
            else:
                rho = (error - trial_error) / (m_error - new_m_error)
            if rho >= 0.75:
                delta = max(delta, 3.0 * step.norm())
            elif not rho >= 0.0:  # the error rose (or is NaN): retry with a smaller region
                if delta > DELTA_MIN:
                    delta *= 0.5
                    continue
                trial, trial_error = values, error  # no step at the smallest region
            elif rho < 0.25 and delta > DELTA_MIN:
                delta *= 0.5
            break
        iterations += 1
        values, decrease = trial, error - trial_error
        converged = decrease <= absolute_tol or decrease / error <= relative_tol
        error = trial_error
        if converged:
            break
    return DoglegRun(iterations), values
