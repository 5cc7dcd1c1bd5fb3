"""The streaming smoother's convergence guard (`camchain.streaming.Localiser`): iSAM2's
estimate checked against a trust-region solve of the same window.

iSAM2 takes Gauss–Newton steps (Kaess et al., IJRR 31, 2012), and Gauss–Newton is not
globally convergent: where the window's linear system is near-singular (a node held only
by a far, oblique view, whose mirror pose fits its pixels almost alike; a node seen only
through a partial view and the bend prior), its step along that direction is large and
the nonlinear error grows. Measured on the dynamic scenario (10 m, 8 frame sets 2.5 s
apart, default hardware error): the window's error after an epoch's iSAM2 steps was
1e2–1e11 where a trust-region solve of the same factors from the same start reached
40–260 (χ² of a few hundred measurements); each further Gauss–Newton step made it grow,
even from the trust-region optimum (52 → 2779: the linear step there is 0.9 m along the
near-null direction). So, after each epoch, the window is solved by Powell's dogleg (the
batch refinement's optimiser, `camchain.graph.bundle`), and iSAM2 is rebuilt at that
optimum when it is better: its Bayes tree is then linearised where the estimate is, so
the marginal covariances are the estimate's (Laplace) covariance, not that of a point
the estimate has left. A window iSAM2 already solved costs one error evaluation and a
dogleg run that stops at once; one that diverged, a batch solve (median update 0.13 →
0.45 s there). `benchmarks/stream_vs_batch.py`, robot RMS (median) and NEES smoothed,
before → after: seeds 11–20 2.41 m (0.69 m), 56.8 → 0.60 m (0.53 m), 4.0 (frame by
frame 1.53 m); fresh seeds 21–30 1.73 m, 45.1 → 0.65 m, 5.5 (frame by frame 1.60 m).
"""

from __future__ import annotations

import logging

import gtsam

from camchain.graph.optimizers import dogleg_optimize

log = logging.getLogger(__name__)

#: A dogleg optimum replaces iSAM2's estimate when its error is lower by this fraction:
#: the batch refinement's own convergence tolerance (`camchain.graph.bundle._optimizer`),
#: so a converged iSAM2 estimate is kept as it is.
RELATIVE_TOL = 1e-7


def window_graph(smoother: gtsam.IncrementalFixedLagSmoother) -> gtsam.NonlinearFactorGraph:
    """The smoother's factors (the window's and the marginal priors of epochs that left
    it), without the slots of removed factors."""
    factors, graph = smoother.getFactors(), gtsam.NonlinearFactorGraph()
    for i in range(factors.size()):
        if factors.at(i) is not None:
            graph.push_back(factors.at(i))
    return graph


def _dogleg(graph: gtsam.NonlinearFactorGraph, start: gtsam.Values) -> gtsam.Values | None:
    """As the batch refinement (`camchain.graph.bundle._optimise`): gtsam's Cholesky
    dogleg driven from Python (`camchain.graph.optimizers`: the same iterates), then
    gtsam's QR dogleg."""
    try:
        return dogleg_optimize(graph, start, max_iterations=400, relative_tol=RELATIVE_TOL, absolute_tol=1e-12)[1]
    except RuntimeError:
        log.debug("the window's dogleg solve with MULTIFRONTAL_CHOLESKY failed")
    params = gtsam.DoglegParams()
    params.setLinearSolverType("MULTIFRONTAL_QR")
    params.setMaxIterations(400)
    params.setRelativeErrorTol(RELATIVE_TOL)
    params.setAbsoluteErrorTol(1e-12)
    try:
        return gtsam.DoglegOptimizer(graph, start, params).optimize()
    except RuntimeError:
        log.debug("the window's dogleg solve with MULTIFRONTAL_QR failed")
    return None


def converged(smoother: gtsam.IncrementalFixedLagSmoother, previous: gtsam.Values, new: gtsam.Values,
              check: bool = True) -> tuple[gtsam.Values, gtsam.IncrementalFixedLagSmoother]:
    """The window's estimate after an update, and the smoother that holds it: iSAM2's
    own (always, with ``check`` False), or the dogleg optimum of the window started from
    the better (lower error) of iSAM2's estimate and ``previous`` (the last estimate)
    with ``new`` (the epoch's initial values), with iSAM2 rebuilt there (same
    parameters, lag and timestamps)."""
    estimate = smoother.calculateEstimate()
    if not check:
        return estimate, smoother
    graph = window_graph(smoother)
    own_error = graph.error(estimate)
    start = gtsam.Values()
    for key in estimate.keys():
        source = previous if previous.exists(key) else (new if new.exists(key) else estimate)
        _copy(start, source, key)
    first = start if graph.error(start) < own_error else estimate
    solved = _dogleg(graph, first)
    if solved is None or not graph.error(solved) < own_error * (1.0 - RELATIVE_TOL):
        return estimate, smoother
    stamps = smoother.timestamps()
    rebuilt = gtsam.IncrementalFixedLagSmoother(smoother.smootherLag(), smoother.params())
    try:
        rebuilt.update(graph, solved, {key: stamps[key] for key in solved.keys()})
    except RuntimeError as exc:  # its elimination failed: keep the optimum, iSAM2 as it was
        log.warning("the smoother could not be rebuilt at the window's optimum: %s",
                    str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__)
        return solved, smoother
    return solved, rebuilt


def _copy(target: gtsam.Values, source: gtsam.Values, key: int) -> None:
    """target[key] = source[key]: a pose (X, C, M), a calibration (K) or a point."""
    kind = chr(gtsam.Symbol(key).chr())
    if kind in "xcm":
        target.insert(key, source.atPose3(key))
    elif kind == "k":
        target.insert(key, source.atCal3DS2(key))
    else:
        target.insertPoint3(key, source.atPoint3(key))
