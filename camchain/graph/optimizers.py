"""gtsam's Powell dogleg and Levenberg–Marquardt, step for step as its `DoglegOptimizer`
(multifrontal Cholesky, one trust-region step per iteration) and
`LevenbergMarquardtOptimizer` (default parameters) take them, driven from Python.

Inside gtsam's own optimisers each call of a Python factor (the smooth-bend prior) costs
far more than the same call from Python: on a 121-node LED graph a dogleg iteration
took 19 ms against 7 ms for its parts (linearise, eliminate, Newton and steepest-descent
points, the trial's error), an LM iteration of the coarse chain 15 ms against 4 ms.
Calling the parts directly gives the same iterates (`tests/camchain/graph/test_optimizers.py`)
in less time.

Dogleg (gtsam
`DoglegOptimizerImpl::Iterate`, `ComputeDoglegPoint`, `ComputeBlend`; Nocedal & Wright,
*Numerical Optimization*, 2nd ed., §4.1): with the Gauss–Newton point x_n and the
steepest-descent (Cauchy) point x_u of the linearised graph, the step is x_n if
‖x_n‖ ≤ Δ, Δ·x_u/‖x_u‖ if ‖x_u‖ ≥ Δ, else the blend (1 − τ)x_u + τx_n on the trust
region's boundary; with the gain ratio ρ = (f(x) − f(x + step)) / (M(0) − M(step)) the
region grows to max(Δ, 3‖step‖) if ρ ≥ 0.75, halves if ρ < 0.25, and a step that raises
the error is retried at half the radius (down to 1e-5).

Levenberg–Marquardt (gtsam `LevenbergMarquardtOptimizer::tryLambda`,
`LevenbergMarquardtState`; Nocedal & Wright §10.3): solve the linearised graph damped by
λ‖δ‖² (a unit prior of σ = 1/√λ on every variable); a step whose model fidelity
(actual decrease / linearised decrease) exceeds 1e-3 is taken and λ divided by 10,
else λ is multiplied by 10 and the step retried, up to λ = 1e5; the search also stops
when the error changes by less than the relative tolerance.
"""

from __future__ import annotations

import math

import gtsam
import numpy as np

from camchain.graph.tether_prior import evaluating

DELTA_MIN = 1e-5  # gtsam's smallest trust region


LAMBDA_INITIAL, LAMBDA_FACTOR, LAMBDA_UPPER = 1e-5, 10.0, 1e5  # gtsam's LM defaults
MIN_MODEL_FIDELITY = 1e-3


class OptimiserRun:
    """A finished run: its iterations (as `gtsam.NonlinearOptimizer.iterations`)."""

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
) -> tuple[OptimiserRun, gtsam.Values]:
    """Optimise ``graph`` from ``values`` (gtsam `NonlinearOptimizer::defaultOptimize`
    around `DoglegOptimizer::iterate`); raises RuntimeError where gtsam would (an
    indeterminate system)."""
    ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    error = graph.error(values)
    iterations = 0
    zeros: gtsam.VectorValues | None = None
    while iterations < max_iterations and math.isfinite(error) and error > 0.0:
        with evaluating(values):
            linear = graph.linearize(values)
        bayes_tree = linear.eliminateMultifrontal(ordering)
        dx_u, dx_n = bayes_tree.optimizeGradientSearch(), bayes_tree.optimize()
        if zeros is None:  # the same variables every iteration: one zero vector
            zeros = gtsam.VectorValues.Zero(dx_u)
        m_error = bayes_tree.error(zeros)
        while True:
            step = dogleg_point(delta, dx_u, dx_n)
            trial = values.retract(step)
            with evaluating(trial):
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
    return OptimiserRun(iterations), values


def _converged(before: float, after: float, relative_tol: float, absolute_tol: float) -> bool:
    """gtsam `checkConvergence` (error threshold 0)."""
    decrease = before - after
    return after <= 0.0 or (relative_tol > 0 and decrease / before <= relative_tol) or decrease <= absolute_tol


def lm_optimize(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, *, max_iterations: int, relative_tol: float,
    absolute_tol: float,
) -> tuple[OptimiserRun, gtsam.Values]:
    """Optimise ``graph`` from ``values`` as gtsam's `LevenbergMarquardtOptimizer` with
    default parameters (fixed λ factor, no diagonal damping) does."""
    ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    error = graph.error(values)
    lam, iterations = LAMBDA_INITIAL, 0
    if error <= 0.0 or max_iterations <= 0:
        return OptimiserRun(0), values
    zeros = values.zeroVectors()  # the zero step
    dims = [(key, len(zeros.at(key))) for key in values.keys()]  # gtsam damps every variable, in key order
    while True:
        before = error
        with evaluating(values):
            linear = graph.linearize(values)
        while True:  # tryLambda until it gives a step or gives up
            damped = gtsam.GaussianFactorGraph()
            damped.push_back(linear)
            noise = {dim: gtsam.noiseModel.Isotropic.Sigma(dim, 1.0 / math.sqrt(lam)) for dim in {d for _, d in dims}}
            for key, dim in dims:
                damped.push_back(gtsam.JacobianFactor(key, np.eye(dim), np.zeros(dim), noise[dim]))
            step_ok = stop = False
            try:
                delta = damped.eliminateMultifrontal(ordering).optimize()
            except RuntimeError as exc:  # indeterminate at this λ: damp harder (gtsam catches only that)
                if "ndetermina" not in str(exc):
                    raise
                delta = None
            if delta is not None:
                old_linear = linear.error(zeros)
                linear_change = old_linear - linear.error(delta)
                if linear_change >= 0:
                    trial = values.retract(delta)
                    with evaluating(trial):
                        trial_error = graph.error(trial)
                    change = error - trial_error
                    if linear_change > np.finfo(float).eps * old_linear:
                        step_ok = change / linear_change > MIN_MODEL_FIDELITY
                    stop = abs(change) < relative_tol * error
            if step_ok:
                lam /= LAMBDA_FACTOR
                values, error, iterations = trial, trial_error, iterations + 1
                break
            if stop:
                break
            lam *= LAMBDA_FACTOR
            if lam >= LAMBDA_UPPER:
                break
        if iterations >= max_iterations or _converged(before, error, relative_tol, absolute_tol) \
                or not math.isfinite(before):
            return OptimiserRun(iterations), values
