"""The array forms of the per-frame front end against the per-item loops they replace:
triplet identification's triples, inside test and code matches, P3P's poses from rotation vectors,
its same-solution test and its reprojection check. Random inputs, exact or 1e-12
agreement."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camchain import ChainSpec
from camchain.camera import rpi_v2_camera
from camchain.geometry import transform_points
from camchain.spec import default_led_positions
from camchain.vision.pnp import MAX_P3P_RESIDUAL_PX, _poses, _reprojects, _same_solutions
from camchain.vision.triplets import (INSIDE_BLOB_RELATIVE_PEAK, _blobs_inside, _cached_node_tables, _match_codes,
                                      _triangles, code_matches)

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
CAM = rpi_v2_camera()
LEDS = default_led_positions()


@FAST
@given(st.integers(3, 40), st.integers(2, 8), st.integers(0, 2**32 - 1))
def test_triangles_are_the_loops_triples_in_its_order(n, width, seed):
    rng = np.random.default_rng(seed)
    width = min(width, n - 1)
    xy = rng.uniform(0, 100, (n, 2))
    order = np.argsort(((xy[:, None] - xy[None]) ** 2).sum(-1), axis=1)[:, 1 : width + 1]
    seen, loop = set(), []
    for a in range(n):
        for b, c in itertools.combinations(order[a], 2):
            key = tuple(sorted((a, int(b), int(c))))
            if key not in seen:
                seen.add(key)
                loop.append(key)
    assert [tuple(t) for t in _triangles(order)] == loop


@FAST
@given(st.integers(3, 30), st.integers(0, 2**32 - 1))
def test_inside_test_is_the_per_triangle_loop(n, seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 50, (n, 2))
    xy[rng.integers(0, n, 3)] = np.round(xy[rng.integers(0, n, 3)])  # some on a grid: edge cases
    peaks = rng.uniform(5, 200, n)
    tris = np.array([sorted(rng.choice(n, 3, replace=False)) for _ in range(50)])
    pts = xy[tris]
    expected = []
    for tri, p3 in zip(tris, pts):
        others = [j for j in range(n) if j not in tri and peaks[j] >= INSIDE_BLOB_RELATIVE_PEAK * peaks[tri].min()]
        hit = False
        for j in others:
            s = [(p3[(k + 1) % 3][0] - p3[k][0]) * (xy[j][1] - p3[k][1])
                 - (p3[(k + 1) % 3][1] - p3[k][1]) * (xy[j][0] - p3[k][0]) for k in range(3)]
            hit |= all(v > 0 for v in s) or all(v < 0 for v in s)
        expected.append(hit)
    assert _blobs_inside(pts, xy, tris, peaks).tolist() == expected


def _random_poses(rng, count):  # type: ignore[no-untyped-def]
    rotvecs = rng.normal(0, 1.0, (count, 3)) * rng.choice([1e-9, 1e-3, 1.0, 3.0], (count, 1))
    return rotvecs, rng.normal(0, 1.0, (count, 3))


def test_poses_from_rotation_vectors_are_opencvs():
    rng = np.random.default_rng(0)
    rotvecs, translations = _random_poses(rng, 200)
    rotvecs[0] = 0.0
    poses = _poses(rotvecs, translations)
    for r, t, pose in zip(rotvecs, translations, poses):
        np.testing.assert_allclose(pose[:3, :3], cv2.Rodrigues(r)[0], atol=1e-12)
        np.testing.assert_array_equal(pose[:3, 3], t)
        np.testing.assert_array_equal(pose[3], [0, 0, 0, 1])
    assert np.all(np.isnan(_poses(np.array([[np.nan, 0.0, 0.0]]), np.zeros((1, 3)))[0, :3, :3]))


def test_same_solutions_is_the_rotation_angle_and_distance_test():
    rng = np.random.default_rng(1)
    base = _poses(*_random_poses(rng, 30))
    # neighbours of each: turned by 0.5-3.5 degrees and moved 2-15 mm, either side of the limits
    turns = _poses(rng.normal(0, 1, (30, 3)) * np.deg2rad(rng.uniform(0.5, 3.5, (30, 1))) / np.sqrt(3),
                   rng.normal(0, 1, (30, 3)) * rng.uniform(0.002, 0.015, (30, 1)) / np.sqrt(3))
    near = base @ turns
    same = _same_solutions(base, near)
    for i, j in itertools.product(range(30), range(30)):
        angle = np.linalg.norm(cv2.Rodrigues(base[i, :3, :3].T @ near[j, :3, :3])[0])
        expected = angle < np.deg2rad(2.0) and np.linalg.norm(base[i, :3, 3] - near[j, :3, 3]) < 0.01
        assert same[i, j] == expected
    assert 0 < same.diagonal().sum() < 30  # the limits were crossed both ways


@pytest.mark.parametrize("seed", range(3))
def test_reprojection_check_is_the_per_pose_check(seed):
    rng = np.random.default_rng(seed)
    poses = _poses(rng.normal(0, 0.3, (40, 3)), rng.normal([0, 0, 1.5], [0.2, 0.2, 1.0], (40, 3)))
    truth = poses[0]
    pixels = CAM.project(transform_points(truth, LEDS)) + rng.normal(0, 0.5, (3, 2))
    poses[1] = np.nan
    expected = []
    for pose in poses:
        if not np.all(np.isfinite(pose)):
            expected.append(False)
            continue
        points = transform_points(pose, LEDS)
        if np.any(points[:, 2] <= 0):
            expected.append(True)
            continue
        expected.append(bool(np.abs(CAM.project(points) - pixels).max() <= MAX_P3P_RESIDUAL_PX))
    assert _reprojects(poses, LEDS, pixels, CAM).tolist() == expected
    assert len(_reprojects(np.zeros((0, 4, 4)), LEDS, pixels, CAM)) == 0


def _code_matches_loop(crosses, inside, letters, tris, wanted, sign_cache, covered):  # type: ignore[no-untyped-def]
    """`code_matches` as first written: per triangle, its letters and its cached matches."""
    entries, matches = [], {}
    for t, (cross, inner) in enumerate(zip(crosses.tolist(), inside.tolist())):
        a, b, c = tris[t]
        code = (float((cross > 0) - (cross < 0)), letters[a] + letters[b] + letters[c], letters[a] + letters[c] + letters[b])
        if code not in matches:
            matches[code] = _match_codes(*code, wanted, sign_cache)
        for node_id, shift, sign in matches[code]:
            if not (inner and covered[node_id]):
                entries.append((t, node_id, shift, code[0] != sign))
    return entries


@FAST
@given(st.integers(0, 60), st.integers(3, 12), st.integers(0, 2**32 - 1), st.sampled_from(["ring28", "ring70-peek"]))
def test_code_matches_are_the_per_triangle_loop(count, blobs, seed, design):
    """Random triangles of random colours (face-on ones with a zero cross product among
    them) against the tables of a real chain's nodes ahead, covered bodies or not."""
    rng = np.random.default_rng(seed)
    chain = ChainSpec(length_m=6.0, design=design)
    wanted, sign_cache, _, covered = _cached_node_tables(chain, [1, 2, 3, 4])
    covered = {n: bool(rng.integers(0, 2)) or c for n, c in covered.items()}
    letters = [str(x) for x in rng.choice(list("RGB"), blobs)]
    tris = np.sort(rng.integers(0, blobs, (count, 3)), axis=1)
    crosses = rng.normal(0, 1, count) * rng.integers(0, 2, count)
    inside = rng.integers(0, 2, count).astype(bool)
    got = code_matches(crosses, inside, letters, tris, wanted, sign_cache, covered)
    want = _code_matches_loop(crosses, inside, letters, tris, wanted, sign_cache, covered)
    assert [tuple(x) for x in zip(*(g.tolist() for g in got))] == want
    assert got[0].dtype == np.int64 and got[3].dtype == bool
