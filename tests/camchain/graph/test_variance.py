"""The variance-component estimate (camchain.graph.variance), iterated as the joint
refinement does, recovers a group's true σ when it was stated wrong."""

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import L

from camchain.graph.variance import variance_factor


def _graph(truths, right, group_measured, group_sigma):  # type: ignore[no-untyped-def]
    graph, values, keys, group = gtsam.NonlinearFactorGraph(), gtsam.Values(), [], []
    for k, truth in enumerate(truths):
        values.insert(L(k), truth)
        keys.append(L(k))
        graph.add(gtsam.PriorFactorPoint3(L(k), right[k], gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
        graph.add(gtsam.PriorFactorPoint3(L(k), group_measured[k], gtsam.noiseModel.Isotropic.Sigma(3, group_sigma)))
        group.append(graph.size() - 1)
    return graph, values, keys, group


@pytest.mark.parametrize("true_sigma", [1.0, 3.0, 0.3])
def test_iterated_variance_factor_recovers_the_true_sigma(true_sigma):
    rng = np.random.default_rng(4)
    truths = rng.normal(0, 10, (120, 3))
    right = truths + rng.normal(0, 1.0, truths.shape)
    measured = truths + rng.normal(0, true_sigma, truths.shape)
    sigma = 1.0  # as stated
    for _ in range(12):
        graph, values, keys, group = _graph(truths, right, measured, sigma)
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams()).optimize()
        chi2, redundancy = variance_factor(graph, result, group)
        sigma *= np.sqrt(chi2 / redundancy)
    # A group far more precise than the rest holds little of the redundancy (here 1/12
    # of it), so its σ is estimated less well and converges more slowly.
    assert sigma == pytest.approx(true_sigma, rel=0.15 if true_sigma >= 1 else 0.5)


def test_redundancy_of_two_equal_priors_is_half_each():
    truths = np.zeros((10, 3))
    graph, values, keys, group = _graph(truths, truths + 1, truths - 1, 1.0)
    _, redundancy = variance_factor(graph, values, group)
    assert redundancy == pytest.approx(10 * 1.5, rel=1e-6)
