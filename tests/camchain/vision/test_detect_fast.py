"""The detector's cheaper steps give what the computations they replace give: the
clipped-core fill against a masked copy, each colour's top-hat round its candidates
against the whole window's, the peak test's order against sorting tuples, and the
reused per-thread planes against fresh ones (frames of other sizes in between)."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camchain.vision import blobs, detect
from camchain.vision.detect import SATURATION_DN, SATURATION_FILL_PX, DetectorConfig, detect_leds

CFG = DetectorConfig()


def _specks(height: int, width: int, seed: int, specks: int, clipped: bool) -> np.ndarray:
    """Noise with coloured specks; with ``clipped``, white cores and a lit yellow bar."""
    rng = np.random.default_rng(seed)
    img = rng.normal(10.0, 2.0, (height, width, 3))
    for _ in range(specks):
        v, u, r = rng.integers(0, height), rng.integers(0, width), int(rng.integers(1, 5))
        img[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1, rng.integers(0, 3)] += rng.uniform(30, 400)
        if clipped and rng.uniform() < 0.5:
            img[max(v - 1, 0):v + 2, max(u - 1, 0):u + 2] = 255
    if clipped:
        img[height // 2:, width // 3: width // 2, :2] += rng.uniform(150, 300)
    return np.clip(img, 0, 255).astype(np.uint8)


def _masked_copy_fill(image_rgb: np.ndarray) -> list[np.ndarray]:
    """The fill as it was written first: chroma images, then np.copyto where clipped."""
    channels = [np.ascontiguousarray(image_rgb[..., c]) for c in range(3)]
    chromas = [cv2.subtract(channels[c], cv2.max(channels[(c + 1) % 3], channels[(c + 2) % 3])) for c in range(3)]
    clipped = image_rgb.max(axis=2) >= SATURATION_DN
    ring = np.ones((SATURATION_FILL_PX, SATURATION_FILL_PX), np.uint8)
    dilated = np.stack([cv2.dilate(ch, ring) for ch in chromas])
    winner = np.argmax(dilated, axis=0)
    for c in range(3):
        np.copyto(chromas[c], np.where(winner == c, dilated[c], 0).astype(np.uint8), where=clipped)
    return chromas


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 160), st.integers(1, 160), st.integers(0, 2**32 - 1), st.integers(0, 15))
def test_fill_is_the_masked_copy(height, width, seed, specks):
    img = _specks(height, width, seed, specks, clipped=True)
    channels = tuple(np.ascontiguousarray(img[..., c]) for c in range(3))
    brightest = img.max(axis=2)
    expected = _masked_copy_fill(img)
    fresh = detect._filled_chromas(channels, brightest)
    planes = [np.full((height, width), 77, np.uint8) for _ in range(3)]  # stale content must not leak
    into = detect._filled_chromas(channels, brightest, planes, np.full((height, width), 99, np.uint8))
    for c in range(3):
        np.testing.assert_array_equal(fresh[c], expected[c])
        np.testing.assert_array_equal(into[c], expected[c])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 160), st.integers(1, 160), st.integers(0, 2**32 - 1), st.integers(0, 15))
def test_top_hat_round_candidates_is_the_window_top_hat_where_read(height, width, seed, specks):
    """Equal to the whole window's top-hat over the candidates' bounding box grown by
    what the detector reads round them (smoothing and local-maximum reach), no pixel
    outside that box clears the floor, and the floor points are the whole top-hat's."""
    chroma = _specks(height, width, seed, specks, clipped=False)[..., seed % 3].copy()
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (CFG.tophat_px, CFG.tophat_px))
    read_sigma = 2.0
    whole = cv2.morphologyEx(chroma, cv2.MORPH_TOPHAT, kernel)
    near, points = detect._tophat_near_candidates(chroma, kernel, read_sigma, CFG)
    expected = detect._floor_points(whole, CFG, read_sigma)
    assert (points is None) == (expected is None)
    if points is not None:
        np.testing.assert_array_equal(points[0], expected[0])  # the same pixels, in raster order
        np.testing.assert_array_equal(points[1], expected[1])
    floor = detect._floor_dn(CFG, read_sigma)
    above = chroma > np.floor(floor)
    np.testing.assert_array_equal(near > np.floor(floor), whole > np.floor(floor))
    if above.any():
        vv, uu = np.nonzero(above)
        reach = blobs.SMOOTH_RADIUS_PX + CFG.peak_separation_px + 1
        box = (slice(max(vv.min() - reach, 0), vv.max() + reach + 1), slice(max(uu.min() - reach, 0), uu.max() + reach + 1))
        np.testing.assert_array_equal(near[box], whole[box])


def _sorted_tuple_peaks(local_max, smooth, sigma, min_dip_sigma):  # type: ignore[no-untyped-def]
    """`blobs.significant_peaks` as it was first written (Python tuples sorted)."""
    n, _, _, centres = cv2.connectedComponentsWithStats(local_max.astype(np.uint8), connectivity=8)
    cands = sorted(((float(smooth[int(round(v)), int(round(u))]), float(u), float(v)) for u, v in centres[1:n]),
                   reverse=True)
    value = np.array([c[0] for c in cands])
    u, v = np.array([c[1] for c in cands]), np.array([c[2] for c in cands])
    su = np.round(u[:, None, None] + blobs._LINE * (u[None, :, None] - u[:, None, None])).astype(int)
    sv = np.round(v[:, None, None] + blobs._LINE * (v[None, :, None] - v[:, None, None])).astype(int)
    dip = value[:, None] - smooth[sv, su].min(axis=2)
    needed = min_dip_sigma * np.array([float(sigma[int(round(vk)), int(round(uk))]) for uk, vk in zip(u, v)])
    separated = dip >= needed[:, None]
    kept: list[int] = []
    for i in range(len(cands)):
        if separated[i, kept].all():
            kept.append(i)
    return [(float(u[i]), float(v[i])) for i in kept]


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 40), st.integers(2, 40), st.integers(0, 2**32 - 1), st.booleans())
def test_peak_test_is_the_sorted_tuple_test(height, width, seed, quantised):
    """Random smooth surfaces, some quantised to few levels (ties in value, plateaus)."""
    rng = np.random.default_rng(seed)
    smooth = cv2.GaussianBlur(rng.uniform(0, 60, (height, width)).astype(np.float32), (0, 0), 1.0)
    if quantised:
        smooth = np.round(smooth / 4.0).astype(np.float32) * 4.0
    local_max = smooth >= cv2.dilate(smooth, np.ones((5, 5), np.uint8))
    sigma = rng.uniform(0.5, 3.0, (height, width)).astype(np.float32)
    if np.count_nonzero(local_max) < 2:
        return
    for dip in (0.0, 1.0, 4.0):
        assert blobs.significant_peaks(local_max, smooth, sigma, dip) == _sorted_tuple_peaks(local_max, smooth, sigma,
                                                                                             dip)


def test_reused_planes_give_what_fresh_planes_give():
    """Frames of two sizes, alternately, through the per-thread planes: each frame's
    blobs are the ones a fresh process finds (the whole-frame reference path allocates
    its own planes)."""
    frames = [_specks(120, 160, s, 12, clipped=True) for s in range(3)] + [_specks(90, 70, 9, 8, clipped=True)]
    expected = [detect_leds(f, config=DetectorConfig(roi=False)) for f in frames]
    for _ in range(2):
        for frame, want in zip(frames[::-1], expected[::-1]):
            got = detect_leds(frame)
            assert len(got.blobs) == len(want.blobs) and got.rejected == want.rejected
            for a, b in zip(got.blobs, want.blobs):
                np.testing.assert_allclose(a.uv_px, b.uv_px, rtol=0, atol=1e-9)
                np.testing.assert_allclose(a.flux_rgb, b.flux_rgb, rtol=1e-9)
                assert a.colour is b.colour and a.area_px == b.area_px
