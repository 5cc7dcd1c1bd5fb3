"""The detector's colour-purity test (`DetectorConfig.min_purity`): chroma bumps on a
bright broadband surface (the lit yellow sheath) are not LEDs; a narrowband LED is."""

import numpy as np
import pytest

from camchain.camera import rpi_v2_camera
from camchain.errors import ConfigError
from camchain.spec import LedColour
from camchain.vision.detect import DetectorConfig, detect_leds
from helpers import draw_spots

CAM = rpi_v2_camera()
LED_UV = np.array([[120.0, 100.0]])
BUMPS_UV = [(380.0 + 14 * k, 300.0 + 9 * (k % 2)) for k in range(6)]


def _sheath_and_led() -> np.ndarray:
    """A red LED in dark water, and a yellow sheath (R 150, G 145) with small red
    bumps on it, each 70 DN of red (σ 2 px): chroma 75 on a 220 DN surface, purity 0.34."""
    img = draw_spots(CAM, LED_UV, [LedColour.RED], peak_dn=150.0, read_noise_dn=0.0).astype(float)
    img[260:360, 340:500] = (150.0, 145.0, 20.0)
    vv, uu = np.mgrid[0:CAM.height, 0:CAM.width]
    for u, v in BUMPS_UV:
        img[..., 0] += 70.0 * np.exp(-((uu - u) ** 2 + (vv - v) ** 2) / 8.0)
    img += np.random.default_rng(3).normal(0.0, 1.5, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("roi", [True, False])
def test_chroma_bumps_on_a_bright_surface_are_not_leds_but_the_led_is(roi):
    image = _sheath_and_led()
    without = detect_leds(image, 0, DetectorConfig(min_purity=0.0, roi=roi))
    on_sheath = [b for b in without.blobs if 340 <= b.uv_px[0] < 500 and 260 <= b.uv_px[1] < 360]
    assert len(on_sheath) >= 4  # what the top-hat alone lets through
    found = detect_leds(image, 0, DetectorConfig(roi=roi))
    assert [b.colour for b in found.blobs] == [LedColour.RED]
    np.testing.assert_allclose(found.blobs[0].uv_px, LED_UV[0], atol=0.05)
    assert found.rejected["purity"] == len(without.blobs) - 1


@pytest.mark.parametrize("bad", [-0.1, 1.0, float("nan"), "0.4"])
def test_min_purity_is_checked(bad):
    with pytest.raises(ConfigError, match="min_purity"):
        DetectorConfig(min_purity=bad)
