"""Hostile input for the per-frame vision (detector, triplet identification, P3P): on
random images and random detections nothing escapes but the project's own errors, and
what comes back is well formed. Hypothesis drives sizes, contents and seeds; the pixels
themselves come from numpy generators seeded by it (fast, and still shrinkable)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camchain.camera import rpi_v2_camera
from camchain.errors import ConfigError, DetectionError
from camchain.geometry import transform_points
from camchain.spec import ChainSpec, LedColour, default_led_positions, default_node_from_cam
from camchain.vision.detect import COLOURS, DetectorConfig, FrameDetections, LedBlob, detect_leds
from camchain.vision.pnp import MAX_P3P_RESIDUAL_PX, p3p_solutions, solve_triplet
from camchain.vision.triplets import Triplet, TripletConfig, select_triplets, triplet_candidates

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
CAM = rpi_v2_camera()
CHAIN = ChainSpec(length_m=8.0, camera=CAM)
LEDS = default_led_positions()
NODE_FROM_CAM = default_node_from_cam()
seeds = st.integers(0, 2**32 - 1)


def _image(height, width, kind, seed):
    """(H, W, 3) uint8 test picture of one kind."""
    rng = np.random.default_rng(seed)
    if kind == "noise":
        return rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    if kind in ("black", "white", "grey"):
        return np.full((height, width, 3), {"black": 0, "white": 255, "grey": 128}[kind], np.uint8)
    img = rng.normal(10.0, 2.0, (height, width, 3))
    for _ in range(int(rng.integers(1, 12))):  # bright coloured specks, some clipped
        v, u = rng.integers(0, height), rng.integers(0, width)
        img[max(v - 1, 0):v + 2, max(u - 1, 0):u + 2, rng.integers(0, 3)] += rng.uniform(30, 400)
    return np.clip(img, 0, 255).astype(np.uint8)


def _check_detections(det, shape):
    assert isinstance(det, FrameDetections)
    assert np.isfinite(det.noise_dn) and det.noise_dn >= 0.5 and np.isfinite(det.threshold_dn)
    height, width = shape[:2]
    for blob in det.blobs:
        assert np.all(np.isfinite(blob.uv_px))
        assert -0.5 <= blob.uv_px[0] <= width - 0.5 and -0.5 <= blob.uv_px[1] <= height - 0.5
        assert np.isfinite(blob.sigma_px) and blob.sigma_px > 0 and blob.peak_dn > 0
        assert blob.colour in COLOURS and blob.area_px >= DetectorConfig().min_area_px


# --- detector ---------------------------------------------------------------------------
@FAST
@given(st.integers(1, 64), st.integers(1, 64), st.sampled_from(["noise", "black", "white", "grey", "specks"]), seeds)
def test_detector_survives_any_small_image(height, width, kind, seed):
    img = _image(height, width, kind, seed)
    det = detect_leds(img, node_id=3)
    _check_detections(det, img.shape)
    if kind in ("black", "white", "grey"):
        assert det.blobs == ()  # no chroma anywhere: nothing is an LED


@pytest.mark.parametrize("kind", ["black", "white", "grey", "noise", "specks"])
def test_detector_survives_full_size_degenerate_frames(kind):
    img = _image(480, 640, kind, 7)
    det = detect_leds(img)
    _check_detections(det, img.shape)
    if kind in ("black", "white", "grey"):
        assert det.blobs == ()


@FAST
@given(
    st.lists(st.integers(0, 6), min_size=0, max_size=4),
    st.sampled_from([np.float32, np.float64, np.int16, np.uint16, np.int8, np.bool_, np.uint8]),
    st.sampled_from(["zeros", "nan", "inf", "random"]),
)
def test_detector_refuses_what_is_not_an_rgb_uint8_image(shape, dtype, fill):
    shape = tuple(shape)
    valid = len(shape) == 3 and shape[2] == 3 and dtype is np.uint8 and 0 not in shape
    img = np.zeros(shape, dtype)
    if np.issubdtype(dtype, np.floating) and img.size:
        img[...] = {"zeros": 0.0, "nan": np.nan, "inf": np.inf, "random": 0.5}[fill]
    if valid:
        _check_detections(detect_leds(img), shape)
    else:
        with pytest.raises(DetectionError, match="image"):
            detect_leds(img)


@pytest.mark.parametrize("value", [None, "frame.png", [[[1, 2, 3]]], 3.0])
def test_detector_refuses_what_is_not_an_array(value):
    with pytest.raises(DetectionError, match="image array"):
        detect_leds(value)


@FAST
@given(st.integers(2, 48), st.integers(2, 48), seeds, st.sampled_from(["strided", "fortran", "bgr-view", "readonly"]))
def test_detector_ignores_memory_layout(height, width, seed, layout):
    base = _image(height, width, "specks", seed)
    if layout == "strided":
        wide = np.zeros((height, 2 * width, 3), np.uint8)
        wide[:, ::2] = base
        view = wide[:, ::2]
    elif layout == "fortran":
        view = np.asfortranarray(base)
    elif layout == "bgr-view":  # negative strides: rows and channels read backwards
        view = np.ascontiguousarray(base[::-1, :, ::-1])[::-1, :, ::-1]
    else:
        view = base.copy()
        view.setflags(write=False)
    got, want = detect_leds(view).blobs, detect_leds(np.ascontiguousarray(view)).blobs
    assert [(b.uv_px.tolist(), b.colour, b.area_px) for b in got] == [(b.uv_px.tolist(), b.colour, b.area_px) for b in want]


@pytest.mark.parametrize("bad", [
    {"tophat_px": 0}, {"tophat_px": -31}, {"tophat_px": 3.5}, {"peak_separation_px": -1},
    {"min_area_px": 10, "max_area_px": 5}, {"threshold_sigma": float("nan")}, {"max_elongation": -1.0},
    {"size_sigma_px": "0.1"}, {"roi": 1}, {"roi": "yes"},
])
def test_detector_config_is_checked(bad):
    with pytest.raises(ConfigError, match="DetectorConfig"):
        DetectorConfig(**bad)


# --- triplet identification -------------------------------------------------------------
def _blob(uv, colour, peak=120.0, sigma=0.1):
    return LedBlob(np.asarray(uv, dtype=float), sigma, colour, np.zeros(3), peak, 9, False)


def _led_pixels(k, rng, leds):
    """Pixels and camera-frame points of a node k spacings ahead on a gently bent chain."""
    offset = np.array([k * CHAIN.spacing_m, rng.normal(0, 0.15 * k), rng.normal(0, 0.15 * k)])
    turn = rng.normal(0, 0.1 * k)
    node_i_from_node_j = np.eye(4)
    node_i_from_node_j[:3, :3] = [[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]]
    node_i_from_node_j[:3, 3] = offset
    points = transform_points(np.linalg.inv(NODE_FROM_CAM) @ node_i_from_node_j, leds)
    return CAM.project(points), points


def _planted_leds(cam_id, k, seed):
    """Blobs at the pixels of node cam_id+k's LEDs on a gently bent chain (some off image)."""
    spec = CHAIN.nodes[min(cam_id + k, CHAIN.node_count - 1)]
    uv, points = _led_pixels(k, np.random.default_rng(seed), spec.led_positions_in_node)
    keep = CAM.in_image(uv) & (points[:, 2] > 0)
    return [_blob(p, colour, peak=200.0 / k**2) for p, colour, ok in zip(uv, spec.led_colours, keep) if ok]


blob_lists = st.builds(
    lambda seed, n, planted, cam_id: (_random_blobs(seed, n) + sum(
        (_planted_leds(cam_id, k, seed + k) for k in planted), []), cam_id),
    seeds, st.integers(0, 25), st.lists(st.integers(1, 4), max_size=3), st.integers(0, CHAIN.node_count - 1),
)


def _random_blobs(seed, n):
    """n blobs: random pixels (some clustered, some coincident), colours, peaks, σ."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform([0, 0], [CAM.width - 1, CAM.height - 1])
    uv = np.clip(centre + rng.normal(0, rng.choice([2.0, 30.0, 300.0]), (n, 2)), 0, [CAM.width - 1, CAM.height - 1])
    if n > 2 and rng.random() < 0.3:
        uv[1] = uv[0]  # two blobs on one pixel
    colours = [None, *COLOURS]
    return [_blob(uv[i], colours[int(rng.integers(0, 4))], float(rng.uniform(1e-3, 255)),
                  float(rng.uniform(0.01, 3.0))) for i in range(n)]


@FAST
@given(blob_lists)
def test_triplet_identification_on_random_blobs(case):
    blobs, cam_id = case
    det = FrameDetections(cam_id, tuple(blobs), 1.5, 15.0)
    candidates = triplet_candidates(det, CAM, CHAIN, cam_id)
    for trip in candidates:
        assert cam_id < trip.node_id <= cam_id + 4 and trip.node_id < CHAIN.node_count
        assert len(set(trip.blob_index)) == 3 and all(blobs[i].colour is not None for i in trip.blob_index)
        np.testing.assert_array_equal(trip.uv_px, [blobs[i].uv_px for i in trip.blob_index])
        letters = "".join(blobs[i].colour.letter for i in trip.blob_index)
        assert letters == CHAIN.nodes[trip.node_id].code_letters  # in the node's LED order
        assert np.isfinite(trip.score) and np.isfinite(trip.range_guess_m) and trip.range_guess_m > 0
    chosen, notes = select_triplets(candidates)
    _check_selection(candidates, chosen, notes)


def _check_selection(candidates, chosen, notes):
    assert len({t.node_id for t in chosen}) == len(chosen)  # one per node
    used = [i for t in chosen for i in t.blob_index]
    assert len(used) == len(set(used))  # no blob twice
    keys = {(t.node_id, t.blob_index) for t in candidates}
    assert all((t.node_id, t.blob_index) in keys for t in chosen)
    assert set(notes) <= {t.node_id for t in chosen if t.competitors}


@FAST
@given(st.lists(st.tuples(st.integers(0, 6), st.permutations(range(5)),
                          st.floats(0, 1e6, allow_nan=False) | st.just(float("inf"))), max_size=12))
def test_select_triplets_on_random_candidates(rows):
    candidates = [Triplet(node, tuple(perm[:3]), np.zeros((3, 2)), np.full(3, 0.1), 1.0, score)
                  for node, perm, score in rows]
    chosen, notes = select_triplets(candidates)
    _check_selection(candidates, chosen, notes)
    assert {t.node_id for t in chosen} <= {t.node_id for t in candidates}
    if candidates:
        assert chosen  # the best-scored candidate is always free to take


BAD_BLOBS = {
    "nan centroid": dict(uv=[np.nan, 10.0]), "inf centroid": dict(uv=[np.inf, 10.0]),
    "outside the image": dict(uv=[1e6, 10.0]), "negative pixel": dict(uv=[-3.0, 10.0]),
    "three coordinates": dict(uv=[1.0, 2.0, 3.0]), "zero sigma": dict(sigma=0.0), "nan sigma": dict(sigma=np.nan),
    "negative peak": dict(peak=-1.0), "zero peak": dict(peak=0.0), "inf peak": dict(peak=np.inf),
    "colour as a string": dict(colour="R"),
}


@pytest.mark.parametrize("what", sorted(BAD_BLOBS))
def test_triplets_refuse_blobs_no_detector_makes(what):
    fields = dict(uv=[100.0, 100.0], sigma=0.1, peak=50.0, colour=LedColour.RED) | BAD_BLOBS[what]
    bad = LedBlob(np.asarray(fields["uv"]), fields["sigma"], fields["colour"], np.zeros(3), fields["peak"], 9, False)
    good = [_blob([200.0 + 9 * k, 200.0], c) for k, c in enumerate(COLOURS)]
    with pytest.raises(DetectionError, match="blob 3"):
        triplet_candidates(FrameDetections(0, (*good, bad), 1.0, 10.0), CAM, CHAIN, 0)


@pytest.mark.parametrize("cam_id", [-1, CHAIN.node_count, 10**9, 1.5, "0", None])
def test_triplets_refuse_a_camera_not_in_the_chain(cam_id):
    with pytest.raises(ConfigError, match="not in this chain"):
        triplet_candidates(FrameDetections(0, (), 1.0, 10.0), CAM, CHAIN, cam_id)


@pytest.mark.parametrize("bad", [{"neighbours": 1}, {"neighbours": 2.5}, {"max_side_ratio": 0.5},
                                 {"range_slack": float("nan")}, {"brightness_weight": -1.0}])
def test_triplet_config_is_checked(bad):
    with pytest.raises(ConfigError, match="TripletConfig"):
        TripletConfig(**bad)


# --- P3P --------------------------------------------------------------------------------
def _pixels(seed, kind):
    """(3, 2) pixels: an LED triangle with noise, a random triangle, a line, a clump, a
    near-coincident pair, or anywhere over a wide area."""
    rng = np.random.default_rng(seed)
    if kind == "leds":
        uv, _ = _led_pixels(int(rng.integers(1, 5)), rng, LEDS)
        return uv + rng.normal(0, 10 ** rng.uniform(-2, 0.7), (3, 2))
    centre = rng.uniform([0, 0], [CAM.width, CAM.height])
    if kind == "triangle":
        return centre + rng.normal(0, 10 ** rng.uniform(0, 2), (3, 2))
    if kind == "collinear":
        return centre + np.outer(rng.uniform(-40, 40, 3), rng.normal(size=2))
    if kind == "clump":
        return centre + rng.normal(0, 1e-3, (3, 2))
    if kind == "pair":
        uv = centre + rng.normal(0, 20, (3, 2))
        uv[1] = uv[0] + 1e-9
        return uv
    return rng.uniform([-2 * CAM.width, -2 * CAM.height], [3 * CAM.width, 3 * CAM.height], (3, 2))


@settings(max_examples=60, deadline=None)
@given(seeds, st.sampled_from(["leds", "leds", "triangle", "collinear", "clump", "pair", "wide"]), st.floats(0.01, 5.0))
def test_p3p_on_random_pixels_is_well_formed(seed, kind, sigma):
    uv = _pixels(seed, kind)
    for pose in p3p_solutions(LEDS, uv, CAM):
        assert np.all(np.isfinite(pose))
        np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-9)
        points = transform_points(pose, LEDS)
        if np.all(points[:, 2] > 0):
            assert np.abs(CAM.project(points) - uv).max() <= MAX_P3P_RESIDUAL_PX
    sol, why = solve_triplet(LEDS, uv, np.full(3, sigma), CAM, NODE_FROM_CAM, max_range_m=4.6, min_range_m=0.3)
    if sol is None:
        assert why.startswith("rejected: no P3P solution")
        return
    assert why == "" and 1 <= sol.plausible <= sol.candidates <= 4 and len(sol.alternatives) == sol.plausible
    assert np.all(np.isfinite(sol.covariance)) and np.allclose(sol.covariance, sol.covariance.T)
    assert np.linalg.eigvalsh(sol.covariance).min() > 0
    assert 0.3 <= np.linalg.norm(sol.node_i_from_node_j[:3, 3]) <= 4.6
    assert sol.reprojection_px <= MAX_P3P_RESIDUAL_PX
    np.testing.assert_array_equal(sol.alternatives[0][0], sol.node_i_from_node_j)


@pytest.mark.parametrize("uv, reason", [
    (np.full((3, 2), np.nan), "not finite"),
    (np.array([[1.0, 2.0], [np.inf, 3.0], [4.0, 5.0]]), "not finite"),
    (np.array([[1e300, 0.0], [0.0, 1e300], [5.0, 5.0]]), "far outside the image"),
    (np.array([[-1e4, 10.0], [20.0, 10.0], [30.0, 40.0]]), "far outside the image"),
    (np.array([[300.0, 200.0], [300.0, 200.0], [320.0, 230.0]]), "coincide"),
    (np.full((3, 2), 250.0), "coincide"),
])
def test_p3p_says_no_solution_for_unusable_pixels(uv, reason):
    assert p3p_solutions(LEDS, uv, CAM) == []
    sol, why = solve_triplet(LEDS, uv, np.full(3, 0.2), CAM, NODE_FROM_CAM, max_range_m=4.0)
    assert sol is None and why.startswith("rejected: no P3P solution") and reason in why


GOOD_UV = np.array([[300.0, 200.0], [320.0, 185.0], [340.0, 200.0]])


@pytest.mark.parametrize("change, message", [
    (dict(sigma=np.zeros(3)), "sigma_px"), (dict(sigma=np.full(3, -0.1)), "sigma_px"),
    (dict(sigma=np.array([0.1, np.nan, 0.1])), "sigma_px"), (dict(sigma=np.full(3, np.inf)), "sigma_px"),
    (dict(sigma=np.full(3, 1e-300)), "sigma_px"), (dict(sigma=np.full(2, 0.1)), "sigma_px"),
    (dict(uv=GOOD_UV[:2]), "pixels_uv"), (dict(uv=np.vstack([GOOD_UV, GOOD_UV[:1]])), "pixels_uv"),
    (dict(uv="three pixels"), "pixels_uv"), (dict(leds=LEDS[:, :2]), "leds_in_node"),
    (dict(leds=LEDS + np.nan), "leds_in_node"), (dict(leds=np.zeros((3, 3))), "triangle"),
    (dict(leds=np.outer([0.0, 1.0, 2.0], [0.01, 0.02, 0.0])), "triangle"),
    (dict(max_range=float("nan")), "range"), (dict(min_range=float("nan")), "range"),
])
def test_pnp_refuses_invalid_arguments(change, message):
    args = dict(leds=LEDS, uv=GOOD_UV, sigma=np.full(3, 0.2), max_range=3.0, min_range=0.0) | change
    with pytest.raises(ConfigError, match=message):
        solve_triplet(args["leds"], args["uv"], args["sigma"], CAM, NODE_FROM_CAM, args["max_range"], args["min_range"])
    if "sigma" not in change and "range" not in message:
        with pytest.raises(ConfigError, match=message):
            p3p_solutions(args["leds"], args["uv"], CAM)
