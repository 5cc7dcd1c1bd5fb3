import numpy as np
import pytest

from camchain.camera import rpi_v2_camera
from camchain.vision.detect import detect_leds
from camchain.spec import LedColour
from helpers import draw_spots

CAM = rpi_v2_camera()


def test_centroids_recover_known_subpixel_positions():
    rng = np.random.default_rng(3)
    uv = rng.uniform([40, 40], [600, 440], (12, 2))
    colours = [LedColour.GREEN, LedColour.BLUE, LedColour.RED] * 4
    img = draw_spots(CAM, uv, colours, peak_dn=150, sigma_px=1.3, rng=rng)
    det = detect_leds(img)
    assert len(det.blobs) == 12
    found = np.array([b.uv_px for b in det.blobs])
    for p, c in zip(uv, colours):
        k = np.argmin(np.linalg.norm(found - p, axis=1))
        assert np.linalg.norm(found[k] - p) < 0.15  # sub-pixel
        assert det.blobs[k].colour is c
        assert 0.02 < det.blobs[k].sigma_px < 0.5


def test_centroid_error_matches_stated_sigma():
    """Over many noisy images the scatter of the centroid is what the detector claims."""
    rng = np.random.default_rng(4)
    truth = np.array([[320.3, 240.7]])
    errors, sigmas = [], []
    for _ in range(60):
        img = draw_spots(CAM, truth, [LedColour.GREEN], peak_dn=60, sigma_px=1.5, read_noise_dn=3.0, rng=rng)
        blobs = detect_leds(img).blobs
        assert len(blobs) == 1  # no noise blobs
        blob = blobs[0]
        errors.append(blob.uv_px - truth[0])
        sigmas.append(blob.sigma_px)
    scatter = np.std(np.array(errors), axis=0).mean()
    assert 0.4 < scatter / np.mean(sigmas) < 2.5


def test_merged_pair_is_split():
    uv = np.array([[300.0, 200.0], [305.0, 200.0]])
    img = draw_spots(CAM, uv, [LedColour.GREEN, LedColour.BLUE], peak_dn=150, sigma_px=1.2)
    det = detect_leds(img)
    assert len(det.blobs) == 2
    found = sorted(b.uv_px[0] for b in det.blobs)
    assert found == pytest.approx([300.0, 305.0], abs=0.5)


def test_empty_image_has_no_blobs_and_lines_are_rejected():
    img = np.full((480, 640, 3), 10, np.uint8)
    assert detect_leds(img).blobs == ()
    img[200:203, 100:400, 1] = 200  # a thin bright line: the lit tether, not an LED
    assert detect_leds(img).blobs == ()
