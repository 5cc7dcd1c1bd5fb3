"""Aiding factors: analytic Jacobians against central differences on random poses,
errors zero at the truth, the chord hinge slack inside its span, and the
accelerometer reducing the tilt error of a synthetic chain."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from camchain.errors import ConfigError
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec
from camchain.graph.aiding import (
    WORLD_UP,
    chord_factor,
    depth_factor,
    gravity_factor,
    heading_factor,
    yaw_of,
)
from camchain.graph.solve import Link, solve_chain


def _random_pose(rng: np.random.Generator) -> gtsam.Pose3:
    # Tilts below ~60°, so the heading is well defined.
    rot = rotation_from_rotvec(rng.normal(0, 0.5, 3))
    return gtsam.Pose3(gtsam.Rot3(rot), gtsam.Point3(*rng.normal(0, 2.0, 3)))


def _numerical_jacobians(factor: gtsam.NonlinearFactor, values: gtsam.Values, step: float = 1e-6) -> list[np.ndarray]:
    """Central differences of the whitened error along each key's right perturbation."""
    out = []
    for key in factor.keys():
        pose = values.atPose3(key)
        cols = []
        for i in range(6):
            delta = np.zeros(6)
            delta[i] = step
            plus, minus = gtsam.Values(values), gtsam.Values(values)
            plus.update(key, pose.retract(delta))
            minus.update(key, pose.retract(-delta))
            cols.append((factor.whitenedError(plus) - factor.whitenedError(minus)) / (2 * step))
        out.append(np.column_stack(cols))
    return out


def _analytic_jacobians(factor: gtsam.NonlinearFactor, values: gtsam.Values) -> list[np.ndarray]:
    linear = factor.linearize(values)
    a, _ = linear.jacobian()
    return [a[:, 6 * k : 6 * k + 6] for k in range(len(factor.keys()))]


def _check(factor: gtsam.NonlinearFactor, values: gtsam.Values) -> None:
    for analytic, numeric in zip(_analytic_jacobians(factor, values), _numerical_jacobians(factor, values)):
        np.testing.assert_allclose(analytic, numeric, atol=1e-5 * max(1.0, np.abs(numeric).max()))


@pytest.mark.parametrize("seed", range(8))
def test_jacobians_match_central_differences(seed):
    rng = np.random.default_rng(seed)
    a, b = _random_pose(rng), _random_pose(rng)
    values = gtsam.Values()
    values.insert(X(1), a)
    values.insert(X(2), b)
    up = rng.normal(size=3)
    _check(gravity_factor(X(1), up, 0.01), values)
    _check(depth_factor(X(1), float(rng.normal()), 0.01), values)
    _check(heading_factor(X(1), float(rng.uniform(-np.pi, np.pi)), 0.02), values)
    dist = float(np.linalg.norm(b.translation() - a.translation()))
    _check(chord_factor(X(1), X(2), 0.8 * dist, 0.007), values)  # active: linear beyond the span
    _check(chord_factor(X(1), X(2), 1.2 * dist, 0.007), values)  # slack: zero error, zero Jacobian


def test_errors_vanish_at_the_truth_and_grow_off_it():
    rng = np.random.default_rng(3)
    pose = _random_pose(rng)
    values = gtsam.Values()
    values.insert(X(1), pose)
    rot = pose.rotation().matrix()
    factors = [
        gravity_factor(X(1), rot.T @ WORLD_UP, np.deg2rad(0.3)),
        depth_factor(X(1), float(pose.translation()[2]), 0.01),
        heading_factor(X(1), yaw_of(rot), np.deg2rad(1.5)),
    ]
    for factor in factors:
        assert factor.error(values) < 1e-16
    tilted = gtsam.Values()
    tilted.insert(X(1), pose.compose(gtsam.Pose3(gtsam.Rot3.Rx(np.deg2rad(1.0)), gtsam.Point3(0, 0, 0))))
    assert factors[0].error(tilted) > 1.0  # 1° against a 0.3° σ: (1/0.3)²/2 ≈ 5.6
    # Heading wraps: a reading of ψ + 2π is the same reading.
    wrapped = heading_factor(X(1), yaw_of(rot) + 2 * np.pi, np.deg2rad(1.5))
    assert wrapped.error(values) < 1e-12


def test_chord_hinge_is_slack_inside_the_span_and_linear_beyond():
    values = gtsam.Values()
    values.insert(X(1), gtsam.Pose3())
    values.insert(X(2), gtsam.Pose3(gtsam.Rot3(), gtsam.Point3(1.0, 0, 0)))
    assert chord_factor(X(1), X(2), 1.0, 0.01).error(values) == 0.0
    assert chord_factor(X(1), X(2), 1.5, 0.01).error(values) == 0.0
    np.testing.assert_allclose(chord_factor(X(1), X(2), 0.9, 0.01).whitenedError(values), [10.0])
    np.testing.assert_allclose(chord_factor(X(1), X(2), 0.8, 0.01).whitenedError(values), [20.0])


def test_bad_inputs_are_refused():
    with pytest.raises(ConfigError):
        gravity_factor(X(1), np.zeros(3), 0.01)
    with pytest.raises(ConfigError):
        depth_factor(X(1), float("nan"), 0.01)
    with pytest.raises(ConfigError):
        heading_factor(X(1), 0.0, 0.0)
    with pytest.raises(ConfigError):
        chord_factor(X(1), X(2), -1.0, 0.01)


def _bent_chain(count: int) -> list[np.ndarray]:
    poses = [np.eye(4)]
    for k in range(count - 1):
        turn = rotation_from_rotvec(np.array([0.02, 0.03 * np.sin(k), 0.1 * np.cos(0.5 * k)]))
        poses.append(poses[-1] @ make_pose(turn, [1.0, 0, 0]))
    return poses


def test_accelerometer_reduces_the_tilt_error_of_a_chain():
    """Next-node links whose tilt is poorly known (DOMAIN.md: the LED triplet's tilt is
    almost unobservable): gravity per node should pin every node's tilt."""
    rng = np.random.default_rng(7)
    count = 15
    truth = _bent_chain(count)
    sigma_rot, sigma_t = np.deg2rad([3.0, 3.0, 0.3]), 0.005
    cov = np.diag(np.r_[sigma_rot**2, [sigma_t**2] * 3])
    links = []
    for i in range(count - 1):
        noise = make_pose(rotation_from_rotvec(rng.normal(0, sigma_rot)), rng.normal(0, sigma_t, 3))
        links.append(Link(i, i + 1, invert_pose(truth[i]) @ truth[i + 1] @ noise, cov))
    sigma_accel = np.deg2rad(0.3)
    ups = {k: truth[k][:3, :3].T @ WORLD_UP for k in range(1, count)}
    ups = {k: (u + rng.normal(0, sigma_accel, 3) * [1, 1, 1]) for k, u in ups.items()}

    def gravity(ids):
        return [gravity_factor(X(k), ups[k], sigma_accel) for k in ids if k in ups]

    def tilt_errors(estimate):
        return [np.degrees(np.arccos(np.clip((estimate.world_from_node[k][:3, :3].T @ WORLD_UP)
                                             @ (truth[k][:3, :3].T @ WORLD_UP), -1, 1))) for k in range(1, count)]

    plain = solve_chain(count, links, truth[0], robust=False)
    aided = solve_chain(count, links, truth[0], robust=False, extra_factors=gravity)
    tilt_plain, tilt_aided = np.array(tilt_errors(plain)), np.array(tilt_errors(aided))
    assert np.sqrt(np.mean(tilt_aided**2)) < 0.3 * np.sqrt(np.mean(tilt_plain**2))
    assert np.max(tilt_aided) < 1.0  # degrees: a few σ of the accelerometer
    end_plain = np.linalg.norm(plain.world_from_node[count - 1][:3, 3] - truth[-1][:3, 3])
    end_aided = np.linalg.norm(aided.world_from_node[count - 1][:3, 3] - truth[-1][:3, 3])
    assert end_aided < end_plain
    # The stated σ of the end node shrinks with it.
    assert np.trace(aided.position_cov_world[count - 1]) < np.trace(plain.position_cov_world[count - 1])
