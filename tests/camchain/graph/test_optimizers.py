import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import L, X

from camchain.graph.optimizers import dogleg_optimize, lm_optimize
from camchain.graph.tether_prior import BendBatch, smooth_bend_factor


def _graph_and_start(seed: int) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """A small chain with robust between-factors, bend factors and points: far from its optimum."""
    rng = np.random.default_rng(seed)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)))
    step = gtsam.Pose3(gtsam.Rot3.Rz(0.1), gtsam.Point3(1.0, 0.0, 0.0))
    huber = gtsam.noiseModel.mEstimator.Huber.Create(1.345)
    batch = BendBatch()
    for k in range(10):
        values.insert(X(k), gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(0, 0.3, 3)), rng.normal(k, 0.5, 3)))
        values.insert(L(k), rng.normal(k, 0.5, 3))
        graph.add(gtsam.PriorFactorPoint3(L(k), np.array([k, 0.5, 0.0]), gtsam.noiseModel.Isotropic.Sigma(3, 0.05)))
        graph.add(gtsam.BetweenFactorPoint3(L(k), L(k), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
        if k:
            noise = gtsam.noiseModel.Robust.Create(huber, gtsam.noiseModel.Isotropic.Sigma(6, 0.05))
            graph.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), step, noise))
            graph.add(smooth_bend_factor(X(k - 1), X(k), 0.02, 5.0, batch))
    return graph, values


def _assert_same_run(run, result, theirs, expected):
    """Ours took as many iterations as gtsam's optimiser (more than one) to the same poses."""
    assert run.iterations() == theirs.iterations() > 1
    for k in range(10):
        np.testing.assert_allclose(result.atPose3(X(k)).matrix(), expected.atPose3(X(k)).matrix(), atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("relative_tol", [1e-3, 1e-7])
def test_the_same_iterates_as_gtsams_dogleg(seed, relative_tol):
    graph, start = _graph_and_start(seed)
    params = gtsam.DoglegParams()
    params.setMaxIterations(400)
    params.setRelativeErrorTol(relative_tol)
    params.setAbsoluteErrorTol(1e-12)
    theirs = gtsam.DoglegOptimizer(graph, start, params)
    expected = theirs.optimize()
    run, result = dogleg_optimize(graph, start, max_iterations=400, relative_tol=relative_tol, absolute_tol=1e-12)
    _assert_same_run(run, result, theirs, expected)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("relative_tol", [1e-3, 1e-10])
def test_the_same_iterates_as_gtsams_levenberg_marquardt(seed, relative_tol):
    graph, start = _graph_and_start(seed)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    params.setRelativeErrorTol(relative_tol)
    params.setAbsoluteErrorTol(1e-12)
    theirs = gtsam.LevenbergMarquardtOptimizer(graph, start, params)
    expected = theirs.optimize()
    run, result = lm_optimize(graph, start, max_iterations=100, relative_tol=relative_tol, absolute_tol=1e-12)
    _assert_same_run(run, result, theirs, expected)
