"""The turbid-water image model and the sensor (pure numpy, no GL).

No __init__.py in tests/render on purpose: with one, pytest would import this folder
as the package ``render`` and shadow the simulator.
"""

import math

import numpy as np
import pytest

from camchain.errors import ConfigError
from render import water as wm
from render.water import (
    WaterModel,
    WaterType,
    add_leds,
    apply_sensor,
    apply_water,
    halo_sigma_rad,
    led_emission_factor,
    led_energies,
)

FX = 706.49


def _scene(h=40, w=50, seed=0):
    rng = np.random.default_rng(seed)
    colour = rng.uniform(0.0, 1.0, (h, w, 3)).astype(np.float32)
    range_m = rng.uniform(0.2, 8.0, (h, w)).astype(np.float32)
    return colour, range_m


def _centroid(channel: np.ndarray) -> np.ndarray:
    v, u = np.indices(channel.shape)
    total = channel.sum()
    return np.array([(u * channel).sum() / total, (v * channel).sum() / total])


def _rms_radius(channel: np.ndarray, centre: np.ndarray) -> float:
    v, u = np.indices(channel.shape)
    r2 = (u - centre[0]) ** 2 + (v - centre[1]) ** 2
    return math.sqrt(float((r2 * channel).sum() / channel.sum()))


# --- WaterModel --------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "abc", None])
def test_bad_turbidity_is_a_config_error(bad):
    with pytest.raises(ConfigError, match="turbidity"):
        WaterModel(bad)


def test_unknown_water_type_is_a_config_error():
    with pytest.raises(ConfigError, match="water type"):
        WaterModel(0.3, water_type="12Z")


def test_attenuation_scales_the_water_types_spectrum():
    water = WaterModel(0.3, water_type="3C")
    assert water.water_type is WaterType.COASTAL_3C
    np.testing.assert_allclose(water.attenuation_rgb_per_m, 0.3 * np.array([1.41, 1.12, 1.69]) / 1.12)
    assert water.attenuation_rgb_per_m[1] == pytest.approx(0.3)  # turbidity is c at green
    # Clear ocean: red fades fastest.
    ocean = WaterModel(0.1, water_type="I").attenuation_rgb_per_m
    assert ocean[0] > ocean[1] > ocean[2]
    # c = a + b, and G = a + g b lies between a and c.
    c, b, g_att = water.attenuation_rgb_per_m, water.scattering_rgb_per_m, water.forward_attenuation_rgb_per_m
    np.testing.assert_allclose(b, 0.8 * c)
    assert np.all((c - b < g_att) & (g_att < c))


# --- apply_water ---------------------------------------------------------------------------
def test_clear_water_is_the_identity():
    colour, range_m = _scene()
    water = WaterModel(0.0)
    np.testing.assert_array_equal(apply_water(colour, range_m, water), colour)
    assert np.all(water.veiling_light_rgb == 0.0)
    core, halo = led_energies(np.array([1.0, 3.0]), np.ones((2, 3)), water)
    assert np.all(halo == 0.0)
    np.testing.assert_allclose(core[:, 1], wm.LED_EXPOSURE_FS_PX2 / np.array([1.0, 9.0]))


@pytest.mark.parametrize("lamp_at_camera", [True, False])
def test_image_formation_formula(lamp_at_camera):
    colour, range_m = _scene()
    water = WaterModel(0.7, water_type="7C")
    out = apply_water(colour, range_m, water, lamp_at_camera=lamp_at_camera)
    c = water.attenuation_rgb_per_m
    t = np.exp(-c * range_m[..., None].astype(float))
    direct = t * t if lamp_at_camera else t
    expected = colour * direct + water.veiling_light_rgb * (1.0 - t)
    np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-7)


def test_no_hit_is_pure_veiling_light_and_far_range_tends_to_it():
    colour, range_m = _scene()
    range_m[0, :] = 0.0  # background
    range_m[1, :] = 200.0
    water = WaterModel(1.0)
    out = apply_water(colour, range_m, water)
    np.testing.assert_allclose(out[0], np.broadcast_to(water.veiling_light_rgb, out[0].shape), rtol=1e-6)
    np.testing.assert_allclose(out[1], np.broadcast_to(water.veiling_light_rgb, out[1].shape), rtol=1e-4)
    assert np.all(water.veiling_light_rgb > 0)


def test_attenuation_is_monotone_in_range_and_turbidity():
    water = WaterModel(0.5)
    bright = np.full((1, 6, 3), 0.8, dtype=np.float32)  # brighter than the veiling light
    ranges = np.array([[0.5, 1.0, 2.0, 4.0, 8.0, 16.0]], dtype=np.float32)
    # Daylight-like (lit at the surface): I − B∞ = (J − B∞)·e^(−c z) shrinks monotonically.
    out = apply_water(bright, ranges, water, lamp_at_camera=False)
    assert np.all(np.diff(out[0], axis=0) < 0)
    dark = np.zeros((1, 6, 3), dtype=np.float32)  # darker than it: rises towards B∞
    out_dark = apply_water(dark, ranges, water, lamp_at_camera=False)
    assert np.all(np.diff(out_dark[0], axis=0) > 0)
    assert np.all(out_dark < water.veiling_light_rgb)
    levels = [apply_water(bright, ranges, WaterModel(t))[0, 2, 1] for t in (0.0, 0.3, 1.0, 3.0)]
    assert all(a > b for a, b in zip(levels, levels[1:]))


# --- LEDs --------------------------------------------------------------------------------
def test_halo_energy_formula():
    water = WaterModel(1.0)
    z = np.array([0.5, 2.0, 5.0])
    intensity = np.array([[0.0, 1.0, 0.0]] * 3)
    core, halo = led_energies(z, intensity, water)
    c, g_att = water.attenuation_rgb_per_m[1], water.forward_attenuation_rgb_per_m[1]
    k = wm.LED_EXPOSURE_FS_PX2
    np.testing.assert_allclose(core[:, 1], k * np.exp(-c * z) / z**2)
    np.testing.assert_allclose(halo[:, 1], k * (np.exp(-g_att * z) - np.exp(-c * z)) / z**2)
    assert np.all(core[:, [0, 2]] == 0)
    # The halo share grows with range: e^((c−G) z) − 1.
    share = halo[:, 1] / core[:, 1]
    assert np.all(np.diff(share) > 0)


def test_add_leds_puts_the_energy_in_the_image():
    water = WaterModel(0.5)
    image = np.zeros((401, 401, 3), dtype=np.float32)
    intensity = np.array([[0.2, 1.0, 0.3]]) * 50.0  # bright: no halo component is skipped
    add_leds(image, None, [[200.3, 199.6]], [1.5], intensity, water, FX)
    core, halo = led_energies(np.array([1.5]), intensity, water)
    # Square windows of ±3–4 σ hold > 99 % of each Gaussian.
    np.testing.assert_allclose(image.sum(axis=(0, 1)), (core + halo)[0], rtol=0.012)


def test_clear_water_led_centroid_is_at_its_pixel():
    image = np.zeros((60, 80, 3), dtype=np.float32)
    uv = np.array([[40.37, 29.81], [12.5, 44.1]])
    add_leds(image, None, uv, [1.0, 2.0], [[0, 1, 0], [1, 0, 0]], WaterModel(0.0), FX)
    np.testing.assert_allclose(_centroid(image[20:40, 30:50, 1]) + [30, 20], uv[0], atol=0.01)
    np.testing.assert_allclose(_centroid(image[35:55, 2:22, 0]) + [2, 35], uv[1], atol=0.01)
    assert image[:, :, 2].max() == 0.0  # a pure green LED draws no blue
    # Reference LED, 1 m, clear water, head-on: core peak near (but not hugely above) full scale.
    assert 1.0 < image[..., 1].max() < 2.5


def test_halo_widens_with_turbidity_and_range():
    def rms(turbidity, z):
        image = np.zeros((301, 301, 3), dtype=np.float32)
        add_leds(image, None, [[150.0, 150.0]], [z], [[0, 50.0, 0]], WaterModel(turbidity), FX)
        return _rms_radius(image[..., 1], np.array([150.0, 150.0]))

    widths = [rms(t, 1.0) for t in (0.0, 0.3, 1.0, 2.0)]
    assert all(a < b for a, b in zip(widths, widths[1:]))
    # Clear water: just the optics' PSF and the LED disc (2D rms radius = sqrt(2)·σ).
    core_sigma2 = wm.OPTICS_PSF_SIGMA_PX**2 + 0.25 * (FX * wm.LED_EMITTER_RADIUS_M) ** 2
    assert widths[0] == pytest.approx(math.sqrt(2.0 * core_sigma2), rel=0.02)
    sigma = halo_sigma_rad(np.array([1.0, 4.0]), WaterModel(1.0))
    assert np.all(sigma[1] == pytest.approx(2.0 * sigma[0]))  # ∝ sqrt(b z)


def test_halo_is_hidden_by_nearer_surfaces():
    water = WaterModel(2.0)
    image = np.zeros((201, 201, 3), dtype=np.float32)
    range_m = np.zeros((201, 201), dtype=np.float32)
    range_m[:, :90] = 0.5  # an occluder nearer than the LED, left of it
    add_leds(image, range_m, [[110.0, 100.0]], [2.0], [[0, 50.0, 0]], water, FX)
    assert np.all(image[:, :90] == 0.0)
    assert image[:, 120:].sum() > 0.0


def test_led_emission_falls_off_and_is_zero_behind():
    np.testing.assert_allclose(led_emission_factor(np.array([1.0, 0.5, 0.0, -0.5])), [1.0, 0.5, 0.0, 0.0])


def test_add_leds_checks_lengths():
    with pytest.raises(ConfigError):
        add_leds(np.zeros((4, 4, 3), np.float32), None, [[1, 1]], [1.0, 2.0], [[1, 1, 1]], WaterModel(0.0), FX)


# --- sensor ------------------------------------------------------------------------------
def test_sensor_is_deterministic_given_the_seed():
    radiance, _ = _scene()
    a = apply_sensor(radiance, np.random.default_rng(7))
    b = apply_sensor(radiance, np.random.default_rng(7))
    c = apply_sensor(radiance, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.uint8 and a.shape == radiance.shape
    assert np.any(a != c)


def test_sensor_noise_statistics():
    rng = np.random.default_rng(3)
    level = 0.4
    flat = np.full((200, 200, 3), level, dtype=np.float32)
    dn = apply_sensor(flat, rng).astype(float)
    mean_dn = level * 255.0
    # Shot noise: variance in DN = signal_DN · DN-per-electron; plus read noise; plus
    # the uniform quantisation's 1/12.
    expected_var = mean_dn * 255.0 / wm.ELECTRONS_AT_FULL_SCALE + wm.READ_NOISE_DN**2 + 1.0 / 12.0
    assert dn.mean() == pytest.approx(mean_dn, abs=0.1)
    assert dn.var() == pytest.approx(expected_var, rel=0.05)
    # Shot noise grows with the signal.
    brighter = apply_sensor(np.full_like(flat, 0.9), rng).astype(float)
    assert brighter.var() > dn.var() * 1.3


def test_sensor_clips_and_quantises():
    radiance = np.array([[[2.0, -1.0, 0.5]]], dtype=np.float32).repeat(1000, axis=0)
    dn = apply_sensor(radiance, np.random.default_rng(0), read_noise_dn=0.0)
    assert np.all(dn[:, 0, 0] == 255)
    assert np.all(dn[:, 0, 1] == 0)
    assert 120 < dn[:, 0, 2].mean() < 135
