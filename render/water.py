"""The turbid-water image model and the camera sensor (pure numpy).

Three steps turn a rendered view into a camera frame:

1. `apply_water` — the scene seen through water: per-channel direct attenuation and
   backscatter veiling light (Akkaynak & Treibitz, "A revised underwater image formation
   model", CVPR 2018, eq. 2, simplified to β^D = β^B = c per channel).
2. `add_leds` — the LEDs, as point light sources (DOMAIN.md pitfalls: an emissive mesh
   barely shows in pyrender): an attenuated direct core blurred by the optics' PSF, and a
   forward-scatter halo whose weight is (e^(−G z) − e^(−c z)) and whose width grows with
   range and turbidity.
3. `apply_sensor` — fixed exposure, photon shot noise, read noise, clipping, 8 bits.

Units. Radiance is in *full-scale units*: 1.0 is the level that just saturates the
sensor (255 DN). The images are linear (a raw-like tone curve, no gamma), so the
localiser's intensity-weighted centroids see values proportional to light.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from camchain import constants
from camchain.errors import ConfigError, parse_choice

# --- Jerlov water types: beam attenuation c (1/m) in (R, G, B), table midpoints (DOMAIN.md)
_JERLOV_C_RGB_PER_M = {
    "I": (0.385, 0.0595, 0.0175),
    "1C": (0.59, 0.44, 0.63),
    "3C": (1.41, 1.12, 1.69),
    "7C": (2.12, 2.58, 3.95),
    "9C": (2.77, 3.50, 5.555),
}

# --- LED and optics constants (simulator only) -------------------------------------------
LED_EMITTER_RADIUS_M = 0.0015  # a 3 mm LED dome: the disc the camera sees
OPTICS_PSF_SIGMA_PX = 0.7  # lens + Bayer demosaic blur, Gaussian sigma in pixels
LED_EMISSION_EXPONENT = 1.0  # intensity ∝ cos^m(angle off the LED normal): a wide 120° LED
LED_CORE_PEAK_FULL_SCALE = 2.0  # exposure choice: reference LED, 1 m, clear water, head-on
REFERENCE_FX_PX = constants.RPI_V2_FX_AIR_640 * constants.WATER_REFRACTIVE_INDEX  # RPi v2, water
CORE_WINDOW_SIGMAS = 4.0  # splat the core out to 4 sigma
HALO_WINDOW_SIGMAS = 3.0  # and the halo out to 3 sigma
HALO_MAX_SIGMA_PX = 120.0  # cap on the halo width so one LED never costs a whole image
HALO_OCCLUDER_MARGIN_M = 0.05  # a surface this much nearer than the LED blocks its halo
#: The halo's angular profile: a power law as Voss (1991) found for ocean-water PSFs,
#: PSF(θ) ∝ θ^(−1.5) (the slope 1.5 is our choice, not a fitted value), approximated by
#: four Gaussians with widths spaced 3× apart up to σ_θ; the weights are the power
#: law's energy in each band (energy within θ ∝ θ^(2−1.5)).
HALO_COMPONENT_SCALES = (1.0 / 27.0, 1.0 / 9.0, 1.0 / 3.0, 1.0)
HALO_COMPONENT_WEIGHTS = tuple(
    float(w) for w in np.diff(np.concatenate([[0.0], np.sqrt(HALO_COMPONENT_SCALES)]))
)
HALO_NEGLIGIBLE_PEAK = 0.02 / 255.0  # skip a halo component peaking below 0.02 DN

# --- Sensor (IMX219-like, 8-bit output) ------------------------------------------------
FULL_SCALE_DN = 255.0
ELECTRONS_AT_FULL_SCALE = 4000.0  # gain set so 255 DN sits just under the ~4.5 ke- well
READ_NOISE_DN = 2.0  # read + ADC + fixed-pattern noise, Gaussian sigma in DN


class WaterType(str, enum.Enum):
    """Jerlov optical water types (DOMAIN.md table); the value is the type's name."""

    OCEAN_I = "I"
    COASTAL_1C = "1C"
    COASTAL_3C = "3C"
    COASTAL_7C = "7C"
    HARBOUR_9C = "9C"

    @property
    def beam_attenuation_rgb_per_m(self) -> np.ndarray:
        """(3,) beam attenuation c in (R, G, B), 1/m: midpoints of the published ranges."""
        return np.array(_JERLOV_C_RGB_PER_M[self.value], dtype=float)

    @classmethod
    def parse(cls, name: str | WaterType) -> WaterType:
        return parse_choice(cls, name, "water type", normalise=lambda v: str(v).upper())


DEFAULT_WATER_TYPE = WaterType.COASTAL_3C


@dataclass(frozen=True)
class WaterModel:
    """Optical properties of the water between a camera and what it sees.

    ``turbidity_per_m = 0`` is ideal clear water: no attenuation, no backscatter,
    no halo (every step of the model is then the identity).

    Parameters
    ----------
    turbidity_per_m : float
        Beam attenuation coefficient c at green, 1/m (finite, >= 0). Red and blue are
        scaled by the water type's spectrum (`attenuation_rgb_per_m`).
    water_type : WaterType or str
        Jerlov type whose spectral shape c_R : c_G : c_B is used. Default "3C".
    scattering_albedo : float
        Single-scattering albedo b/c in [0, 1]; splits c = a + b. 0.8 is typical of
        particle-dominated coastal and harbour water.
    forward_scatter_g : float
        Effective forward-scatter fraction g in G = a + g·b, the attenuation of the
        direct plus small-angle-scattered light (DOMAIN.md: g ≈ 0.3).
    veiling_rgb : (3,) float or None
        Backscatter veiling light B∞ in full-scale units (linear), the radiance of an
        infinitely deep column of this water lit by the node's own lamp. ``None``
        derives it from ``veiling_level``: B∞_ch ∝ 1/c_ch (the channel that travels
        farthest dominates the lamp-lit glow), scaled so the brightest channel is
        ``veiling_level``.
    veiling_level : float
        Brightest channel of the derived B∞ (0.02 full scale ≈ 5 DN: dark water).
    halo_angle_rad : float
        Outer angular width of the LED forward-scatter halo after one scattering
        length: σ_θ = halo_angle_rad · sqrt(b·z) (multiple small-angle scattering adds
        angular variance linearly with the number of scattering events b·z). The
        profile inside σ_θ follows a Voss-like power law (`HALO_COMPONENT_SCALES`).
    """

    turbidity_per_m: float
    water_type: WaterType | str = DEFAULT_WATER_TYPE
    scattering_albedo: float = 0.8
    forward_scatter_g: float = 0.3
    veiling_rgb: tuple[float, float, float] | None = None
    veiling_level: float = 0.02
    halo_angle_rad: float = 0.06
    _veiling: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            turbidity = float(self.turbidity_per_m)
        except (TypeError, ValueError):
            raise ConfigError(f"turbidity must be a number, got {self.turbidity_per_m!r}") from None
        if not (math.isfinite(turbidity) and turbidity >= 0.0):
            raise ConfigError(
                f"turbidity must be a finite beam attenuation >= 0 (1/m), got {self.turbidity_per_m!r}"
            )
        object.__setattr__(self, "turbidity_per_m", turbidity)
        object.__setattr__(self, "water_type", WaterType.parse(self.water_type))
        if not 0.0 <= self.scattering_albedo <= 1.0:
            raise ConfigError(f"scattering albedo b/c must be in [0, 1], got {self.scattering_albedo}")
        if not 0.0 <= self.forward_scatter_g <= 1.0:
            raise ConfigError(f"forward-scatter g must be in [0, 1], got {self.forward_scatter_g}")
        if not (math.isfinite(self.halo_angle_rad) and self.halo_angle_rad >= 0.0):
            raise ConfigError(f"halo angle must be finite and >= 0, got {self.halo_angle_rad}")
        if self.veiling_rgb is None:
            inv = 1.0 / self.water_type.beam_attenuation_rgb_per_m
            veiling = self.veiling_level * inv / inv.max()
        else:
            veiling = np.asarray(self.veiling_rgb, dtype=float).reshape(-1)
            if veiling.shape != (3,):
                raise ConfigError(f"veiling_rgb must have 3 values, got {veiling.shape[0]}")
        if not np.all(np.isfinite(veiling) & (veiling >= 0.0)):
            raise ConfigError("veiling light must be finite and >= 0")
        object.__setattr__(self, "_veiling", veiling)

    @property
    def is_clear(self) -> bool:
        return self.turbidity_per_m == 0.0

    @property
    def attenuation_rgb_per_m(self) -> np.ndarray:
        """(3,) beam attenuation c per channel, 1/m: turbidity × (c_R/c_G, 1, c_B/c_G)."""
        c = self.water_type.beam_attenuation_rgb_per_m
        return self.turbidity_per_m * c / c[1]

    @property
    def scattering_rgb_per_m(self) -> np.ndarray:
        """(3,) scattering coefficient b = albedo · c, 1/m."""
        return self.scattering_albedo * self.attenuation_rgb_per_m

    @property
    def forward_attenuation_rgb_per_m(self) -> np.ndarray:
        """(3,) G = a + g·b, 1/m: attenuation of direct + forward-scattered light."""
        c = self.attenuation_rgb_per_m
        b = self.scattering_albedo * c
        return (c - b) + self.forward_scatter_g * b

    @property
    def veiling_light_rgb(self) -> np.ndarray:
        """(3,) backscatter veiling light B∞ in full-scale units (zero in clear water)."""
        return np.zeros(3) if self.is_clear else self._veiling.copy()


def _check_image(colour: np.ndarray, name: str) -> np.ndarray:
    colour = np.asarray(colour)
    if colour.ndim != 3 or colour.shape[2] != 3:
        raise ConfigError(f"{name} must be (H, W, 3), got {colour.shape}")
    return colour


def apply_water(
    colour: np.ndarray,
    range_m: np.ndarray,
    water: WaterModel,
    *,
    lamp_at_camera: bool = True,
) -> np.ndarray:
    """The scene seen through water (Akkaynak & Treibitz 2018, eq. 2, β^D = β^B = c).

    I_ch = J_ch · e^(−c_ch · z_light) · e^(−c_ch · z) + B∞_ch · (1 − e^(−c_ch · z))

    Parameters
    ----------
    colour : (H, W, 3) float
        Rendered linear radiance J at the surfaces, full-scale units.
    range_m : (H, W) float
        Distance along each pixel's line of sight to the surface, metres; 0 (no hit)
        is background at infinite range, i.e. pure veiling light B∞.
    water : WaterModel
    lamp_at_camera : bool
        The scene is lit by a lamp next to the camera, so the light travelled the same
        range to the surface (z_light = z) and is attenuated twice. False: J is
        already the light leaving the surface (z_light = 0).

    Returns
    -------
    (H, W, 3) float32 radiance at the camera, full-scale units. In clear water
    (turbidity 0) this is ``colour`` unchanged.
    """
    colour = _check_image(colour, "colour")
    range_m = np.asarray(range_m, dtype=np.float32)
    if range_m.shape != colour.shape[:2]:
        raise ConfigError(f"range_m must be {colour.shape[:2]}, got {range_m.shape}")
    out = colour.astype(np.float32, copy=True)
    if water.is_clear:
        return out
    height, width = range_m.shape
    # Per-channel constants tiled along a (H, W·3) row view: the same float32 products
    # as broadcasting (3,) over (H, W, 3), without numpy's 3-long inner loop (≈ 4× faster).
    c = np.tile(-water.attenuation_rgb_per_m.astype(np.float32), width)
    veiling = np.tile(water.veiling_light_rgb.astype(np.float32), width)
    z = np.where(range_m > 0.0, range_m, np.float32(np.inf))
    transmission = np.repeat(z, 3, axis=1)  # (H, W·3) float32, in place from here on
    transmission *= c
    np.exp(transmission, out=transmission)  # 0 where there is no hit
    flat = out.reshape(height, 3 * width)
    flat *= transmission
    if lamp_at_camera:
        flat *= transmission
    # + B∞ (1 − t)  ==  + B∞ − B∞ t
    flat += veiling
    transmission *= veiling
    flat -= transmission
    return out


# --- LEDs ------------------------------------------------------------------------------
def _core_sigma2_px(fx_px: float, range_m: np.ndarray) -> np.ndarray:
    """Variance (px²) of the LED core: optics PSF ⊛ the LED's disc (variance R²/4)."""
    disc_px = fx_px * LED_EMITTER_RADIUS_M / np.maximum(range_m, 1e-6)
    return OPTICS_PSF_SIGMA_PX**2 + 0.25 * disc_px**2


#: The fixed exposure, as the integrated signal (full-scale units × px²) of the
#: *reference* LED (intensity 1.0), head-on, at 1 m in clear water: chosen so that its
#: core peaks at LED_CORE_PEAK_FULL_SCALE (2× full scale, a slightly saturated core)
#: for the reference RPi v2 camera in water; with 1/z² it peaks at ≈ 30 DN 4 m away.
#: How bright the node LEDs are relative to it is the hardware's choice
#: (`camchain.spec.NodeSpec.led_intensity`).
LED_EXPOSURE_FS_PX2 = float(
    LED_CORE_PEAK_FULL_SCALE * 2.0 * np.pi * _core_sigma2_px(REFERENCE_FX_PX, np.array(1.0))
)


def led_emission_factor(cos_angle: np.ndarray, exponent: float = LED_EMISSION_EXPONENT) -> np.ndarray:
    """(K,) relative LED intensity cos^m(angle off its normal); 0 behind the LED."""
    return np.clip(np.asarray(cos_angle, dtype=float), 0.0, 1.0) ** exponent


def led_energies(
    range_m: np.ndarray, intensity_rgb: np.ndarray, water: WaterModel
) -> tuple[np.ndarray, np.ndarray]:
    """Integrated signal of each LED's direct core and forward-scatter halo.

    E_core = K · I0 · e^(−c z) / z²,   E_halo = K · I0 · (e^(−G z) − e^(−c z)) / z²
    with K = `LED_EXPOSURE_FS_PX2` and G = a + g·b (DOMAIN.md, "Water optics").

    Parameters
    ----------
    range_m : (K,) float, metres from the LED to the camera
    intensity_rgb : (K, 3) float, emitted intensity towards the camera (relative units,
        1.0 = the reference LED head-on), including the emission-angle factor
    water : WaterModel

    Returns
    -------
    core, halo : (K, 3) float, full-scale units × px²
    """
    z = np.asarray(range_m, dtype=float).reshape(-1, 1)
    intensity = np.asarray(intensity_rgb, dtype=float).reshape(-1, 3)
    spreading = LED_EXPOSURE_FS_PX2 * intensity / np.maximum(z, 1e-6) ** 2
    c = water.attenuation_rgb_per_m
    g_att = water.forward_attenuation_rgb_per_m
    direct = np.exp(-c * z)
    return spreading * direct, spreading * np.clip(np.exp(-g_att * z) - direct, 0.0, None)


def led_core_peak(
    range_m: np.ndarray, intensity_rgb: np.ndarray, water: WaterModel, camera_fx: float
) -> np.ndarray:
    """(K, 3) noise-free peak of each LED's direct core, full-scale units (pinhole, no
    distortion stretch): E_core / (2π σ_core²)."""
    core, _ = led_energies(range_m, intensity_rgb, water)
    sigma2 = _core_sigma2_px(camera_fx, np.asarray(range_m, dtype=float).reshape(-1, 1))
    return core / (2.0 * np.pi * sigma2)


def halo_sigma_rad(range_m: np.ndarray, water: WaterModel) -> np.ndarray:
    """(K, 3) angular sigma of the halo per channel: halo_angle · sqrt(b·z)."""
    z = np.asarray(range_m, dtype=float).reshape(-1, 1)
    return water.halo_angle_rad * np.sqrt(water.scattering_rgb_per_m * z)


def _window(
    shape: tuple[int, ...], centre_uv: np.ndarray, cov_px2: np.ndarray, window_sigmas: float
) -> tuple[tuple[slice, slice], np.ndarray, float] | None:
    """A unit-peak 2D Gaussian exp(−½ dᵀΣ⁻¹d) over a window of ``window_sigmas``
    marginal σ round ``centre_uv``: (rows, columns) slices, (h, w) float32 weights, and
    2π√det Σ, its integral (divide by it to normalise); None when the window misses the image."""
    height, width = shape[:2]
    s_uu, s_uv, s_vv = float(cov_px2[0, 0]), float(cov_px2[0, 1]), float(cov_px2[1, 1])
    det = s_uu * s_vv - s_uv * s_uv
    # The window spans window_sigmas marginal standard deviations along u and along v.
    half_u = int(math.ceil(window_sigmas * math.sqrt(s_uu))) + 1
    half_v = int(math.ceil(window_sigmas * math.sqrt(s_vv))) + 1
    u0, v0 = int(round(centre_uv[0])), int(round(centre_uv[1]))
    u_lo, u_hi = max(u0 - half_u, 0), min(u0 + half_u + 1, width)
    v_lo, v_hi = max(v0 - half_v, 0), min(v0 + half_v + 1, height)
    if u_lo >= u_hi or v_lo >= v_hi:
        return None
    du = (np.arange(u_lo, u_hi) - centre_uv[0]).astype(np.float32)
    dv = (np.arange(v_lo, v_hi) - centre_uv[1]).astype(np.float32)
    # −½ dᵀ Σ⁻¹ d with the 2×2 inverse written out.
    a, b, c = -0.5 * s_vv / det, s_uv / det, -0.5 * s_uu / det
    exponent = np.float32(a) * (du * du)[None, :] + np.float32(c) * (dv * dv)[:, None]
    if s_uv != 0.0:
        exponent += np.float32(b) * (dv[:, None] * du[None, :])
    return (slice(v_lo, v_hi), slice(u_lo, u_hi)), np.exp(exponent, out=exponent), 2.0 * math.pi * math.sqrt(det)


def _splat(
    image: np.ndarray,
    channel: int,
    centre_uv: np.ndarray,
    cov_px2: np.ndarray,
    energy: float,
    window_sigmas: float,
    occluder_range_m: np.ndarray | None = None,
    source_range_m: float = 0.0,
) -> None:
    """Add a normalised 2D Gaussian of total ``energy`` into one channel, in a window.

    Where ``occluder_range_m`` shows a surface nearer than ``source_range_m`` the light
    is blocked (a nearer node body hides the halo behind it).
    """
    window = _window(image.shape, centre_uv, cov_px2, window_sigmas)
    if window is None:
        return
    (rows, cols), weights, integral = window
    # Normalise analytically (not by the window's sum) so an LED cut by the image border
    # loses the light that falls outside, as a real sensor would.
    weights *= np.float32(energy / integral)
    if occluder_range_m is not None:
        near = occluder_range_m[rows, cols]
        weights[(near > 0.0) & (near < source_range_m - HALO_OCCLUDER_MARGIN_M)] = 0.0
    image[rows, cols, channel] += weights


def _max_eigenvalue(cov: np.ndarray) -> float:
    """Largest eigenvalue of a symmetric 2×2 matrix."""
    mean = 0.5 * (cov[0, 0] + cov[1, 1])
    return float(mean + math.sqrt(max(mean * mean - (cov[0, 0] * cov[1, 1] - cov[0, 1] ** 2), 0.0)))


def _add_led(
    radiance: np.ndarray, range_m: np.ndarray | None, uv: np.ndarray, z: float, angular_cov: np.ndarray,
    core: np.ndarray, halo: np.ndarray, halo_sigma: np.ndarray,
) -> None:
    """One LED, in place: uv (2,) px, z m, angular_cov (2, 2) px²/rad², core, halo (3,) FS·px², halo_sigma (3,) rad."""
    disc_rad2 = 0.25 * (LED_EMITTER_RADIUS_M / z) ** 2
    core_cov = disc_rad2 * angular_cov + OPTICS_PSF_SIGMA_PX**2 * np.eye(2)
    # The core's Gaussian is the same in every channel: one window, three energies.
    window = _window(radiance.shape, uv, core_cov, CORE_WINDOW_SIGMAS) if np.any(core > 0) else None
    for ch in range(3):
        if core[ch] > 0 and window is not None:
            (rows, cols), weights, integral = window
            radiance[rows, cols, ch] += weights * np.float32(core[ch] / integral)
        if halo[ch] <= 0:
            continue
        for scale, weight in zip(HALO_COMPONENT_SCALES, HALO_COMPONENT_WEIGHTS):
            halo_cov = (scale * halo_sigma[ch]) ** 2 * angular_cov + core_cov
            shrink = HALO_MAX_SIGMA_PX**2 / max(_max_eigenvalue(halo_cov), 1e-12)
            if shrink < 1.0:
                halo_cov = halo_cov * shrink
            energy = weight * halo[ch]
            det = halo_cov[0, 0] * halo_cov[1, 1] - halo_cov[0, 1] ** 2
            peak = energy / (2.0 * math.pi * math.sqrt(det))
            if peak < HALO_NEGLIGIBLE_PEAK:
                continue  # far below one DN of quantisation: not worth a window
            _splat(radiance, ch, uv, halo_cov, energy, HALO_WINDOW_SIGMAS, range_m, float(z))


def add_leds(
    radiance: np.ndarray,
    range_m: np.ndarray | None,
    leds_uv: np.ndarray,
    leds_range_m: np.ndarray,
    leds_rgb_intensity: np.ndarray,
    water: WaterModel,
    camera_fx: float,
    *,
    pixels_per_rad: np.ndarray | None = None,
) -> np.ndarray:
    """Add visible LEDs to an image as attenuated, scattered point sources (in place).

    Each LED gets (per channel) a direct core — the LED disc blurred by the optics,
    a Gaussian of variance σ_psf² + (fx·r_led/z)²/4 — carrying K·I0·e^(−c z)/z², plus a
    forward-scatter halo carrying K·I0·(e^(−G z) − e^(−c z))/z² spread with a power-law
    profile (four Gaussians, `HALO_COMPONENT_SCALES`) out to angular sigma
    halo_angle·sqrt(b z) (`halo_sigma_rad`; Voss 1991 / DOMAIN.md). Only a window of a
    few sigma around each LED is touched, and halo components peaking below 0.02 DN
    are skipped.

    Parameters
    ----------
    radiance : (H, W, 3) float32, full-scale units; modified in place and returned
    range_m : (H, W) float or None
        Range along each pixel's line of sight to the rendered surface (0 = none), as
        given to `apply_water`: the halo is not drawn over surfaces nearer than the LED.
        ``None``: nothing occludes.
    leds_uv : (K, 2) float, distorted pixel positions of LEDs already known visible
    leds_range_m : (K,) float, LED-to-camera distance, metres
    leds_rgb_intensity : (K, 3) float, intensity emitted towards the camera in (R, G, B),
        relative to the reference LED head-on (colour × node intensity × `led_emission_factor`)
    water : WaterModel
    camera_fx : float, focal length in pixels (sets the LED disc size)
    pixels_per_rad : (K, 2, 2) float or None
        Local Jacobian d(u, v)/d(x, y) of the distorted projection at each LED (normalised
        coordinates x = X/Z). ``None``: an ideal pinhole, diag(fx, fx). With distortion
        the core and halo are stretched as the lens stretches the image there.

    Returns
    -------
    radiance, with the LEDs added.
    """
    radiance = _check_image(radiance, "radiance")
    if range_m is not None:
        range_m = np.asarray(range_m)
        if range_m.shape != radiance.shape[:2]:
            raise ConfigError(f"range_m must be {radiance.shape[:2]}, got {range_m.shape}")
    uv = np.asarray(leds_uv, dtype=float).reshape(-1, 2)
    z = np.asarray(leds_range_m, dtype=float).reshape(-1)
    intensity = np.asarray(leds_rgb_intensity, dtype=float).reshape(-1, 3)
    if not (len(uv) == len(z) == len(intensity)):
        raise ConfigError(f"add_leds: {len(uv)} pixels, {len(z)} ranges and {len(intensity)} intensities differ")
    if pixels_per_rad is None:
        jac = np.broadcast_to(np.eye(2) * camera_fx, (len(uv), 2, 2))
    else:
        jac = np.asarray(pixels_per_rad, dtype=float).reshape(-1, 2, 2)
    (core, halo), halo_sigma = led_energies(z, intensity, water), halo_sigma_rad(z, water)
    for k in range(len(uv)):
        if not np.all(np.isfinite(uv[k])) or z[k] <= 0:
            continue
        _add_led(radiance, range_m, uv[k], z[k], jac[k] @ jac[k].T, core[k], halo[k], halo_sigma[k])
    return radiance


# --- Sensor ----------------------------------------------------------------------------
def apply_sensor(
    radiance: np.ndarray,
    rng: np.random.Generator,
    *,
    electrons_at_full_scale: float = ELECTRONS_AT_FULL_SCALE,
    read_noise_dn: float = READ_NOISE_DN,
    bits: int = 8,
) -> np.ndarray:
    """Expose, add noise, clip and quantise: radiance (full-scale units) -> uint8 DN.

    The exposure/gain is fixed (1.0 full scale = 2^bits − 1 DN). Photon shot noise uses
    the Gaussian approximation of Poisson statistics, variance = signal in electrons
    (``electrons_at_full_scale`` electrons at full scale); read noise is Gaussian with
    sigma ``read_noise_dn``. Then clip to [0, 2^bits − 1] and round.

    Parameters
    ----------
    radiance : (H, W, 3) float, full-scale units (may exceed 1: it clips)
    rng : numpy.random.Generator, the only source of randomness

    Returns
    -------
    (H, W, 3) uint8 (for bits <= 8), linear in light.
    """
    radiance = _check_image(radiance, "radiance")
    if not isinstance(rng, np.random.Generator):
        raise ConfigError("apply_sensor needs a numpy.random.Generator")
    if not 1 <= bits <= 8:
        raise ConfigError(f"only 1–8 bit output is supported, got {bits}")
    full_scale_dn = float(2**bits - 1)
    dn_per_electron = np.float32(full_scale_dn / electrons_at_full_scale)
    signal_dn = np.maximum(radiance, np.float32(0.0), dtype=np.float32)  # = clip(·, 0, None), one pass
    signal_dn *= np.float32(full_scale_dn)
    # Poisson: var(e-) = mean(e-); in DN: var = signal_dn · dn_per_electron.
    sigma_dn = signal_dn * dn_per_electron
    sigma_dn += np.float32(read_noise_dn**2)
    np.sqrt(sigma_dn, out=sigma_dn)
    sigma_dn *= rng.standard_normal(signal_dn.shape, dtype=np.float32)
    signal_dn += sigma_dn
    np.rint(signal_dn, out=signal_dn)
    np.clip(signal_dn, 0.0, full_scale_dn, out=signal_dn)
    return signal_dn.astype(np.uint8)
