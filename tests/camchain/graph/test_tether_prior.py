import gtsam
import numpy as np

from camchain.geometry import make_pose, rotation_from_rotvec
from camchain.graph.tether_prior import bend_residual


def test_constant_curvature_arc_has_zero_residual():
    kappa, s = 0.3, 1.0
    pose_i = np.eye(4)
    pose_j = make_pose(rotation_from_rotvec([0, 0, kappa * s]), [np.sin(kappa * s) / kappa, (1 - np.cos(kappa * s)) / kappa, 0])
    r, _, _ = bend_residual(pose_i[:3, :3], pose_i[:3, 3], pose_j[:3, :3], pose_j[:3, 3])
    np.testing.assert_allclose(r, 0.0, atol=1e-12)


def test_jacobians_match_numerical_derivatives_in_gtsam_tangent_space():
    rng = np.random.default_rng(0)
    pose_i = gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(0, 0.3, 3)), rng.normal(0, 1, 3))
    pose_j = gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(0, 0.3, 3)), pose_i.translation() + [1.0, 0.2, -0.1])

    def res(a, b):
        return bend_residual(a.rotation().matrix(), a.translation(), b.rotation().matrix(), b.translation())[0]

    _, jac_i, jac_j = bend_residual(pose_i.rotation().matrix(), pose_i.translation(), pose_j.rotation().matrix(), pose_j.translation())
    h = 1e-6
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        num_i = (res(pose_i.retract(d), pose_j) - res(pose_i.retract(-d), pose_j)) / (2 * h)
        num_j = (res(pose_i, pose_j.retract(d)) - res(pose_i, pose_j.retract(-d))) / (2 * h)
        np.testing.assert_allclose(jac_i[:, k], num_i, atol=1e-6)
        np.testing.assert_allclose(jac_j[:, k], num_j, atol=1e-6)


def _random_poses(seed, count):
    from gtsam.symbol_shorthand import X

    rng = np.random.default_rng(seed)
    values = gtsam.Values()
    for k in range(count):
        values.insert(X(k), gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(0, 0.3, 3)), rng.normal(0, 1, 3)))
    return values


def test_batched_bend_factors_equal_the_single_ones():
    from gtsam.symbol_shorthand import X

    from camchain.graph.tether_prior import BendBatch, smooth_bend_factor

    values = _random_poses(3, 12)
    batch = BendBatch()
    batched = [smooth_bend_factor(X(k), X(k + 1), 0.01, 5.0, batch) for k in range(11)]
    single = [smooth_bend_factor(X(k), X(k + 1), 0.01, 5.0) for k in range(11)]
    for step in range(2):  # a second set of values: the cache must not answer for the first
        for a, b in zip(batched, single):
            assert abs(a.error(values) - b.error(values)) < 1e-12 * max(1.0, b.error(values))
            np.testing.assert_allclose(a.linearize(values).augmentedJacobian(),
                                       b.linearize(values).augmentedJacobian(), atol=1e-10)
        values.update(X(5), values.atPose3(X(5)).retract(np.full(6, 0.1)))
    partial = gtsam.Values()  # values without every factor's keys: each factor alone
    partial.insert(X(0), values.atPose3(X(0)))
    partial.insert(X(1), values.atPose3(X(1)))
    np.testing.assert_allclose(batched[0].unwhitenedError(partial), single[0].unwhitenedError(partial), atol=1e-15)


def test_bend_factors_inside_an_evaluation_context_give_the_same_numbers():
    from gtsam.symbol_shorthand import X

    from camchain.graph.tether_prior import BendBatch, evaluating, smooth_bend_factor

    values = _random_poses(4, 6)
    batch = BendBatch()
    graph = gtsam.NonlinearFactorGraph()
    for k in range(5):
        graph.add(smooth_bend_factor(X(k), X(k + 1), 0.01, 5.0, batch))
    expected = graph.linearize(values).augmentedJacobian(), graph.error(values)
    moved = values.retract(gtsam.VectorValues.Zero(graph.linearize(values).gradientAtZero()))
    moved.update(X(3), values.atPose3(X(3)).retract(np.full(6, 0.2)))
    for at in (values, moved, values):  # a new context each time: never the last one's batch
        with evaluating(at):
            linear, error = graph.linearize(at), graph.error(at)
        np.testing.assert_allclose(linear.augmentedJacobian(), graph.linearize(at).augmentedJacobian(), atol=1e-12)
        assert error == graph.error(at)
    with evaluating(values):
        np.testing.assert_allclose(graph.linearize(values).augmentedJacobian(), expected[0], atol=1e-12)
        assert graph.error(moved) != expected[1]  # other values inside the context: compared as usual
