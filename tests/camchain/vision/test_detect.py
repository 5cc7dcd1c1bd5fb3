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
    errors = []
    for p, c in zip(uv, colours):
        k = np.argmin(np.linalg.norm(found - p, axis=1))
        errors.append(np.linalg.norm(found[k] - p))
        assert det.blobs[k].colour is c
        # Stated σ: 0.092-0.109 px over 480 such spots (seeds 3-42).
        assert 0.07 < det.blobs[k].sigma_px < 0.14
    # Measured over seeds 3-42 (12 spots each): rms 0.032-0.054 px (this seed is the
    # worst, 0.054), largest single error 0.116 px (this seed).
    assert np.sqrt(np.mean(np.square(errors))) < 0.09
    assert max(errors) < 0.15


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
    # Measured over seeds 4-23 (60 images each): scatter / stated σ = 1.75 ± 0.11
    # (this seed 1.85). The detector understates a faint spot's σ by ≈ 1.75× (its size
    # floor is tuned on rendered frames); the window pins that, so a change either way
    # (a lost noise term, a doubled floor) is seen.
    assert 1.45 < scatter / np.mean(sigmas) < 2.15


@pytest.mark.parametrize("colours, splits", [
    ((LedColour.GREEN, LedColour.GREEN), 1),  # one colour: one component, split at the dip
    ((LedColour.GREEN, LedColour.BLUE), 0),  # two colours: separate chroma images, no split
])
def test_merged_pair_is_split(colours, splits):
    uv = np.array([[300.0, 200.0], [305.0, 200.0]])
    img = draw_spots(CAM, uv, list(colours), peak_dn=150, sigma_px=1.2)
    det = detect_leds(img)
    assert len(det.blobs) == 2 and det.rejected["split"] == splits
    found = sorted(b.uv_px[0] for b in det.blobs)
    # Measured over 30 noise seeds, either pair: |error| ≤ 0.056 px in u (the split pulls
    # the two ≈ 0.03 px together; distinct colours ≈ 0.023 px apart), ≤ 0.03 px in v.
    assert found == pytest.approx([300.0, 305.0], abs=0.12)
    assert [b.uv_px[1] for b in det.blobs] == pytest.approx([200.0, 200.0], abs=0.08)


def test_empty_image_has_no_blobs_and_lines_are_rejected():
    img = np.full((480, 640, 3), 10, np.uint8)
    assert detect_leds(img).blobs == ()
    img[200:203, 100:400, 1] = 200  # a thin bright line: the lit tether, not an LED
    assert detect_leds(img).blobs == ()
