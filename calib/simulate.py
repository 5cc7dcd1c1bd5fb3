"""`camchain calib simulate`: calibrate a flat-port camera from rendered in-water boards.

The end-to-end check of the calibration tool in water: board images are ray-cast
(`calib.synth`) through the true camera — by default `camchain.camera.rpi_v2_camera()`,
the Raspberry Pi v2 behind a flat port (fx = n·f_air, pincushion k1, k2) — darkened and
veiled by render/'s water model at the chosen turbidity, exposed with render/'s sensor
noise, then detected and calibrated exactly as real images are. The report compares the
recovered focal length and distortion with the truth, and — the figure that matters for
the localiser — how far the recovered model projects from the true one over the image.

The views (poses) and the noise are seeded and identical for every turbidity, so a
sweep isolates the water's effect: attenuation e^(−2cz) (lamp at the camera) lowers the
board's contrast, backscatter adds a veil, and the sensor noise stays, so the corners
get noisier until the board is not found at all.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from calib.boards import BoardSpec
from calib.crossval import pixel_grid
from calib.intrinsics import IntrinsicsResult, calibrate_detections, detect_views
from calib.synth import BoardTexture, RayGrid, random_board_poses, ray_grid, render_board_radiance
from camchain.camera import CameraModel, rpi_v2_camera

log = logging.getLogger(__name__)

DEFAULT_BOARD = "chessboard:9x6:0.03"
# Stated tolerances for clear water (turbidity 0), checked by the tests and printed.
TOLERANCE_FX_REL = 0.005  # focal length within 0.5 %
TOLERANCE_PROJECTION_PX = 0.5  # recovered vs true projection, mean over the image


@dataclass(frozen=True)
class SimulationRow:
    """One turbidity: what was recovered and how far from the truth."""

    turbidity_per_m: float
    water_type: str
    views_rendered: int
    views_used: int
    rms_px: float = float("nan")
    camera: CameraModel | None = None
    fx_error_rel: float = float("nan")
    fy_error_rel: float = float("nan")
    cx_error_px: float = float("nan")
    cy_error_px: float = float("nan")
    k1_error: float = float("nan")
    k2_error: float = float("nan")
    projection_mean_px: float = float("nan")
    projection_max_px: float = float("nan")
    board_contrast_dn: float = float("nan")
    note: str = ""

    def summary(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k != "camera"}
        if self.camera is not None:
            cam = self.camera
            out.update(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, dist=[float(d) for d in cam.dist])
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}


@dataclass(frozen=True)
class SimulationResult:
    truth: CameraModel
    optics: str
    board: BoardSpec
    rows: tuple[SimulationRow, ...]
    example_images: dict[float, np.ndarray] = field(default_factory=dict)

    def table(self) -> str:
        """A Markdown table of the sweep."""
        head = (
            "| turbidity c_G (1/m) | views found | RMS (px) | fx (px) | fx err | cx, cy err (px) | k1 | k2 | k3 | "
            "proj. err mean / max (px) | board contrast (DN) |\n|---|---|---|---|---|---|---|---|---|---|---|"
        )
        lines = [head]
        for r in self.rows:
            if r.camera is None:
                lines.append(
                    f"| {r.turbidity_per_m:g} | {r.views_used}/{r.views_rendered} | – | – | – | – | – | – | – | "
                    f"{r.note} | {r.board_contrast_dn:.1f} |"
                )
                continue
            lines.append(
                f"| {r.turbidity_per_m:g} | {r.views_used}/{r.views_rendered} | {r.rms_px:.3f} | "
                f"{r.camera.fx:.2f} | {100 * r.fx_error_rel:+.3f} % | {r.cx_error_px:+.2f}, {r.cy_error_px:+.2f} | "
                f"{r.camera.dist[0]:+.4f} | {r.camera.dist[1]:+.4f} | {r.camera.dist[4]:+.4f} | "
                f"{r.projection_mean_px:.3f} / {r.projection_max_px:.3f} | "
                f"{r.board_contrast_dn:.1f} |"
            )
        truth = self.truth
        lines.append(
            f"\ntruth ({self.optics} optics): fx {truth.fx:.2f}, fy {truth.fy:.2f}, cx {truth.cx:.2f}, "
            f"cy {truth.cy:.2f}, k1 {truth.dist[0]:+.4f}, k2 {truth.dist[1]:+.4f}, k3 {truth.dist[4]:+.4f}; "
            "proj. err = |recovered.project(true ray) − pixel| over a 16-px grid of the whole image"
        )
        return "\n".join(lines)


def projection_error(grid: RayGrid, recovered: CameraModel, step_px: float = 16.0) -> np.ndarray:
    """(N,) |recovered.project(true ray of p) − p| over a pixel grid, pixels."""
    pixels = pixel_grid(grid.camera.width, grid.camera.height, step_px)
    return np.linalg.norm(recovered.project(grid.true_rays(pixels)) - pixels, axis=1)


def render_views(
    grid: RayGrid,
    board: BoardSpec,
    poses: list[np.ndarray],
    water,  # render.water.WaterModel  # type: ignore[no-untyped-def]
    rng: np.random.Generator,
    exposure: float = 1.0,
) -> list[np.ndarray]:
    """(H, W, 3) uint8 images of the board in every pose, through ``water``."""
    from render.water import apply_sensor

    texture = BoardTexture.of(board)
    images = []
    for cam_from_board in poses:
        radiance, _ = render_board_radiance(grid, texture, cam_from_board, water, exposure=exposure)
        images.append(apply_sensor(radiance, rng))
    return images


def _contrast_dn(images: list[np.ndarray]) -> float:
    """Median over images of (95th − 5th percentile) of the green channel, in DN."""
    return float(np.median([np.percentile(im[..., 1], 95) - np.percentile(im[..., 1], 5) for im in images]))


def simulate_calibration(
    turbidities_per_m: list[float],
    *,
    truth: CameraModel | None = None,
    board: BoardSpec | None = None,
    water_type: str = "3C",
    views: int = 20,
    seed: int = 0,
    supersample: int = 3,
    optics: str = "snell",
    range_m: tuple[float, float] = (0.35, 0.9),
    exposure: float = 1.0,
    dist_model: str = "k1k2p1p2k3",
    keep_images: bool = False,
) -> SimulationResult:
    """Render, detect and calibrate at every turbidity; compare with the truth.

    Parameters
    ----------
    turbidities_per_m : beam attenuation at green, 1/m (render.water.WaterModel)
    truth : the true camera (default the in-water RPi v2, `rpi_v2_camera()`)
    board : the board (default a 9x6 chessboard of 30 mm squares)
    water_type : Jerlov type giving the R : G : B spectrum of the attenuation
    views : board views rendered per turbidity
    seed : seeds the poses and the sensor noise
    supersample : sub-pixels per pixel side (anti-aliasing)
    optics : "snell" (physical flat port) or "model" (the CameraModel's own polynomial)
    range_m : board distances, metres
    exposure : lamp × exposure scale: white paper head-on in clear water is 0.85 × this
        of full scale
    """
    from render.water import WaterModel

    truth = truth or rpi_v2_camera()
    board = board or BoardSpec.parse(DEFAULT_BOARD)
    grid = ray_grid(truth, supersample, optics)
    poses = random_board_poses(truth, board, views, np.random.default_rng(seed), range_m=range_m)
    rows = []
    examples: dict[float, np.ndarray] = {}
    for turbidity in turbidities_per_m:
        water = WaterModel(turbidity_per_m=turbidity, water_type=water_type)
        images = render_views(grid, board, poses, water, np.random.default_rng(seed + 1), exposure)
        if keep_images:
            examples[turbidity] = images[0]
        contrast = _contrast_dn(images)
        names = [f"c{turbidity:g}-view{k:02d}" for k in range(len(images))]
        detections, _, size = detect_views(images, board, names, min_views=0)
        if len(detections) < 2:
            log.info("turbidity %g: board found in %d of %d views", turbidity, len(detections), views)
            rows.append(SimulationRow(turbidity, str(water.water_type.value), views, len(detections),
                                      board_contrast_dn=contrast, note="board not found"))
            continue
        result: IntrinsicsResult = calibrate_detections(detections, size, board, dist_model=dist_model)
        cam = result.camera
        error = projection_error(grid, cam)
        rows.append(SimulationRow(
            turbidity, str(water.water_type.value), views, len(result.views), result.rms_px, cam,
            fx_error_rel=cam.fx / truth.fx - 1.0, fy_error_rel=cam.fy / truth.fy - 1.0,
            cx_error_px=cam.cx - truth.cx, cy_error_px=cam.cy - truth.cy,
            k1_error=float(cam.dist[0] - truth.dist[0]), k2_error=float(cam.dist[1] - truth.dist[1]),
            projection_mean_px=float(error.mean()), projection_max_px=float(error.max()),
            board_contrast_dn=contrast,
        ))
    return SimulationResult(truth, optics, board, tuple(rows), examples)
