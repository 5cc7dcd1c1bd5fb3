"""The fast detector (windows round candidate pixels, histogram noise fit) finds what
the whole-frame reference finds, on rendered frames across turbidity, range and glare,
and on hostile small images."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camchain import ChainSpec
from camchain.vision.detect import DetectorConfig, detect_leds, fit_noise_model
from camchain.vision.roi import DIFF_RANGE_DN, candidate_windows, fit_noise_model_histogram
from render import WaterModel, make_shape, simulate_chain
from render.faults import FaultPlan, parse_faults

REFERENCE = DetectorConfig(roi=False)


def _assert_same(fast, reference):
    """Same blobs in the same order: centroids to 1e-9 px, σ and flux to 1e-9 relative
    (the two paths do the same arithmetic on the same pixels)."""
    assert len(fast.blobs) == len(reference.blobs)
    assert fast.rejected == reference.rejected
    assert (fast.noise_dn, fast.shot_gain_dn, fast.threshold_dn) == pytest.approx(
        (reference.noise_dn, reference.shot_gain_dn, reference.threshold_dn), rel=1e-12)
    for a, b in zip(fast.blobs, reference.blobs):
        assert a.colour is b.colour and a.area_px == b.area_px and a.saturated == b.saturated
        np.testing.assert_allclose(a.uv_px, b.uv_px, rtol=0, atol=1e-9)
        assert a.sigma_px == pytest.approx(b.sigma_px, rel=1e-9)
        np.testing.assert_allclose(a.flux_rgb, b.flux_rgb, rtol=1e-9)
        assert a.peak_dn == b.peak_dn


# (scenario, length m, turbidity 1/m, faults, cameras): clear to turbid water, the
# nearest (clipped, haloed) and farthest LEDs, a corner, and specular ghosts with the
# robot's lamps (glare).
CASES = [
    ("s-curve", 6.0, 0.3, (), [0, 3]),
    ("corner", 6.0, 0.0, (), [1, 4]),
    ("helix", 6.0, 1.0, ("reflections",), [0, 2, 5]),
    ("random", 6.0, 2.0, (), [0, 4]),
]


@pytest.fixture(scope="module", params=CASES, ids=[f"{c[0]}-c{c[2]}{'-glare' if c[3] else ''}" for c in CASES])
def rendered(request):
    scenario, length, turbidity, faults, cameras = request.param
    chain = ChainSpec(length_m=length)
    plan = FaultPlan(tuple(parse_faults(list(faults), chain.node_count))) if faults else None
    sim = simulate_chain(chain, make_shape(scenario, length, shape_seed=3), WaterModel(turbidity),
                         np.random.default_rng(4), progress=False, camera_ids=cameras, faults=plan)
    return sim.frames


def test_windows_find_the_reference_blobs_on_rendered_frames(rendered):
    total = 0
    for frame in rendered:
        fast = detect_leds(frame.image_rgb, frame.node_id)
        _assert_same(fast, detect_leds(frame.image_rgb, frame.node_id, REFERENCE))
        total += len(fast.blobs)
    assert total >= 3 * len(rendered)  # the frames do show LEDs: the comparison has content


def test_histogram_noise_fit_is_the_direct_fit(rendered):
    for frame in rendered:
        assert fit_noise_model_histogram(frame.image_rgb) == pytest.approx(fit_noise_model(frame.image_rgb), rel=1e-12)


def test_noise_wider_than_the_histogram_falls_back_to_the_direct_fit():
    rng = np.random.default_rng(0)
    wide = np.clip(rng.normal(128, 4 * DIFF_RANGE_DN, (96, 128, 3)), 0, 255).astype(np.uint8)
    assert fit_noise_model_histogram(wide) is None
    narrow = np.clip(rng.normal(40, 3, (96, 128, 3)), 0, 255).astype(np.uint8)
    assert fit_noise_model_histogram(narrow) == pytest.approx(fit_noise_model(narrow), rel=1e-12)
    _assert_same(detect_leds(wide), detect_leds(wide, config=REFERENCE))


def test_windows_hold_whole_components_far_apart_and_at_the_border():
    """Spots in the corners, on the edges and in the middle, one touching clipped
    core: each window's blobs are found once, in raster order within a colour."""
    img = np.full((240, 320, 3), 12, np.uint8)
    spots = [(3, 3, 1), (236, 316, 2), (120, 0, 0), (0, 160, 1), (120, 160, 2), (125, 200, 1)]
    vv, uu = np.mgrid[0:240, 0:320]
    for v, u, c in spots:
        img[..., c] = np.clip(img[..., c] + 180.0 * np.exp(-((vv - v) ** 2 + (uu - u) ** 2) / 4.0), 0, 255)
    img[118:123, 158:163] = 255  # a clipped white core inside the blue spot
    chromas = [np.clip(img[..., c].astype(int) - np.delete(img, c, axis=2).max(axis=2), 0, 255).astype(np.uint8)
               for c in range(3)]
    windows, owners = candidate_windows(chromas, 10.0, 40)
    assert len(windows) >= 4 and owners.max() == len(windows)
    fast = detect_leds(img)
    _assert_same(fast, detect_leds(img, config=REFERENCE))
    assert len(fast.blobs) == len(spots)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 200), st.integers(1, 200), st.integers(0, 2**32 - 1), st.integers(0, 12))
def test_windows_match_the_reference_on_random_specks(height, width, seed, specks):
    rng = np.random.default_rng(seed)
    img = rng.normal(10.0, 2.0, (height, width, 3))
    for _ in range(specks):  # coloured specks, some clipped, some merged
        v, u, r = rng.integers(0, height), rng.integers(0, width), int(rng.integers(1, 4))
        img[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1, rng.integers(0, 3)] += rng.uniform(30, 400)
    img = np.clip(img, 0, 255).astype(np.uint8)
    _assert_same(detect_leds(img), detect_leds(img, config=REFERENCE))
