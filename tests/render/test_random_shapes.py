"""Random tether shapes (`--scenario random --shape-seed N`): the right length, smooth,
within the bend limit, with straight stretches, and reproducible by seed."""

from __future__ import annotations

import numpy as np
import pytest

from camchain.errors import ConfigError
from render import make_shape
from render.random_shapes import MAX_CURVATURE_PER_M


def _curvature(points: np.ndarray) -> np.ndarray:
    d = np.diff(points, axis=0)
    ds = np.linalg.norm(d, axis=1)
    t = d / ds[:, None]
    return np.linalg.norm(np.diff(t, axis=0), axis=1) / ds[1:]


@pytest.mark.parametrize("seed", [0, 5, 17])
def test_a_random_shape_is_smooth_within_the_bend_limit_and_has_straight_stretches(seed):
    shape = make_shape("random", 30.0, shape_seed=seed)
    assert shape.length_m == pytest.approx(30.0, abs=1e-6)
    np.testing.assert_allclose(shape.points_m[0], 0.0, atol=1e-9)
    k = _curvature(shape.points_m)
    assert k.max() <= MAX_CURVATURE_PER_M * 1.05
    assert np.max(np.abs(np.diff(k))) < 0.02  # no kinks: curvature changes < 0.02 /m per 5 mm
    assert 0.04 < np.sqrt(np.mean(k**2)) < 0.25  # about the s-curve's 0.12 /m
    window = int(1.5 / 0.005)  # a straight stretch: 1.5 m with curvature ≈ 0
    smooth = np.convolve(k, np.ones(window) / window, mode="valid")
    assert smooth.min() < 0.01


def test_the_shape_seed_picks_the_shape_reproducibly():
    a = make_shape("random", 20.0, shape_seed=3).points_m
    b = make_shape("random", 20.0, shape_seed=3).points_m
    c = make_shape("random", 20.0, shape_seed=4).points_m
    np.testing.assert_array_equal(a, b)
    assert np.linalg.norm(a[-1] - c[-1]) > 0.5


def test_bad_shape_seeds_are_refused():
    for seed in (-1, 1.5):
        with pytest.raises(ConfigError, match="shape-seed"):
            make_shape("random", 10.0, shape_seed=seed)


def test_a_random_shape_runs_end_to_end():
    from render import run_closed_loop

    out = run_closed_loop(scenario="random", shape_seed=2, length_m=8.0, progress=False)
    np.testing.assert_allclose(out.shape.points_m, make_shape("random", 8.0, shape_seed=2).points_m)
    robot = out.result["robot"]
    assert robot["verdict"] in ("ok", "lost", "flagged")
    assert robot["error_m"] is None or np.isfinite(robot["error_m"])
