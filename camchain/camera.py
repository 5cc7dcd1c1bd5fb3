"""Camera model: pinhole + OpenCV distortion (k1, k2, p1, p2, k3).

The trio every camera model has (STYLE rule 8): `CameraModel.project`,
`CameraModel.unproject`, `CameraModel.project_jacobian`. Pixels are (u, v) with u right,
v down; the optical frame is x right, y down, z forward (OpenCV).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from camchain import constants
from camchain.errors import ConfigError
from camchain.geometry import check_points


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera with OpenCV's radial-tangential distortion.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    fx, fy, cx, cy : float
        Intrinsics in pixels.
    dist : (5,) float array
        OpenCV distortion (k1, k2, p1, p2, k3).
    name : str
        Free text (e.g. "rpi-v2 flat port, water").
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    name: str = ""

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ConfigError(f"camera size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ConfigError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        dist = np.asarray(self.dist, dtype=float).ravel()
        if dist.size not in (4, 5, 8):
            raise ConfigError(f"distortion must have 4, 5 or 8 coefficients, got {dist.size}")
        if dist.size == 4:
            dist = np.append(dist, 0.0)
        if not np.all(np.isfinite(dist)):
            raise ConfigError("distortion coefficients must be finite")
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # --- plain views ------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the standard name
        """(3, 3) intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return (self.width, self.height)

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera at another resolution (binning/scaling keeps the FOV)."""
        sx, sy = width / self.width, height / self.height
        return CameraModel(
            width=width,
            height=height,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            dist=self.dist.copy(),
            name=self.name,
        )

    def is_equal(self, other: CameraModel, atol: float = 1e-9) -> bool:
        """True when both models have the same size, intrinsics and distortion."""
        return (
            self.size == other.size
            and np.allclose(
                [self.fx, self.fy, self.cx, self.cy], [other.fx, other.fy, other.cx, other.cy],
                atol=atol,
            )
            and np.allclose(self.dist[:5], other.dist[:5], atol=atol)
        )

    # --- the trio ----------------------------------------------------------------------
    def distort_normalised(self, xy: np.ndarray) -> np.ndarray:
        """Ideal normalised coordinates (N, 2) -> distorted normalised (N, 2).

        OpenCV's model (Brown–Conrady): x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶)
        + 2 p1 x y + p2 (r² + 2x²), y_d likewise.
        """
        k1, k2, p1, p2, k3 = self.dist[:5]
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        distorted = np.empty((len(x), 2))
        distorted[:, 0] = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        distorted[:, 1] = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return distorted

    def project(self, points_in_cam: np.ndarray) -> np.ndarray:
        """(N, 3) points in the optical frame -> (N, 2) pixels (u, v).

        Points with z <= 0 project to NaN.
        """
        points_in_cam = check_points(points_in_cam, "points_in_cam")
        z = points_in_cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = points_in_cam[:, :2] / z[:, None]
        xy[z <= 0] = np.nan
        pixels = self.distort_normalised(xy)
        pixels[:, 0] = self.fx * pixels[:, 0] + self.cx
        pixels[:, 1] = self.fy * pixels[:, 1] + self.cy
        return pixels

    def unproject(self, pixels_uv: np.ndarray) -> np.ndarray:
        """(N, 2) pixels -> (N, 3) rays (x, y, 1) in the optical frame (undistorted).

        Uses OpenCV's iterative undistortion, refined by Gauss–Newton so that
        project(unproject(p)) == p to 1e-9 px inside the image.
        """
        pixels_uv = check_points(pixels_uv, "pixels_uv", dim=2)
        if len(pixels_uv) == 0:
            return np.zeros((0, 3))
        xy = cv2.undistortPoints(
            pixels_uv.reshape(-1, 1, 2).astype(np.float64), self.K, self.dist,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12),
        ).reshape(-1, 2)
        for _ in range(3):  # Gauss-Newton polish on the forward model
            rays = np.column_stack([xy, np.ones(len(xy))])
            residual = self.project(rays) - pixels_uv
            if np.all(np.abs(residual) <= 1e-10):
                break  # OpenCV's iteration converged already (the usual case inside the image)
            jac = self.project_jacobian(rays)[:, :, :2]  # d(uv)/d(x, y) at z = 1
            step = np.linalg.solve(jac, residual[:, :, None])[:, :, 0]
            xy = xy - step
        return np.column_stack([xy, np.ones(len(xy))])

    def project_jacobian(self, points_in_cam: np.ndarray) -> np.ndarray:
        """d(u, v)/d(point_in_cam): (N, 2, 3), analytic."""
        points_in_cam = check_points(points_in_cam, "points_in_cam")
        k1, k2, p1, p2, k3 = self.dist[:5]
        X, Y, Z = points_in_cam.T
        x, y = X / Z, Y / Z
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        dxd_dx = radial + 2 * x * x * dradial_dr2 + 2 * p1 * y + 6 * p2 * x
        dxd_dy = 2 * x * y * dradial_dr2 + 2 * p1 * x + 2 * p2 * y  # = d(y_d)/dx as well
        dyd_dy = radial + 2 * y * y * dradial_dr2 + 6 * p1 * y + 2 * p2 * x
        # d(x, y)/d(X, Y, Z) = [[1/Z, 0, −X/Z²], [0, 1/Z, −Y/Z²]], chained (filled in place,
        # without the products by its zeros)
        inv_z, dx_dz, dy_dz = 1 / Z, -X / Z**2, -Y / Z**2
        jac = np.empty((len(Z), 2, 3))
        jac[:, 0, 0] = self.fx * (dxd_dx * inv_z)
        jac[:, 0, 1] = self.fx * (dxd_dy * inv_z)
        jac[:, 0, 2] = self.fx * (dxd_dx * dx_dz + dxd_dy * dy_dz)
        jac[:, 1, 0] = self.fy * (dxd_dy * inv_z)
        jac[:, 1, 1] = self.fy * (dyd_dy * inv_z)
        jac[:, 1, 2] = self.fy * (dxd_dy * dx_dz + dyd_dy * dy_dz)
        return jac

    def in_image(self, pixels_uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """(N,) bool: finite and inside the image, ``margin_px`` from its border."""
        u, v = pixels_uv[:, 0], pixels_uv[:, 1]
        with np.errstate(invalid="ignore"):
            return (
                np.isfinite(u) & np.isfinite(v)
                & (u >= -0.5 + margin_px) & (u <= self.width - 0.5 - margin_px)
                & (v >= -0.5 + margin_px) & (v <= self.height - 0.5 - margin_px)
            )


@functools.lru_cache(maxsize=8)
def flat_port_distortion(
    refractive_index: float = constants.WATER_REFRACTIVE_INDEX, max_tan: float = 0.6
) -> tuple[float, float]:
    """Fit OpenCV (k1, k2) to the refraction of a thin flat port at the entrance pupil.

    A ray in water at angle θw leaves the port into air at θa with sin θa = n sin θw
    (Snell), and lands at r = f_air tan θa. With the effective water focal length
    f_w = n·f_air the normalised coordinate is x_d = tan θa / n versus the pinhole
    x = tan θw; this is the single-viewpoint case of Treibitz, Schechner & Singh,
    "Flat refractive geometry", PAMI 2012. Least-squares fit of x_d = x(1 + k1 x² + k2 x⁴)
    over x in [0, max_tan].
    """
    x = np.linspace(1e-4, max_tan, 400)
    theta_w = np.arctan(x)
    sin_a = np.clip(refractive_index * np.sin(theta_w), -1.0, 1.0)
    xd = np.tan(np.arcsin(sin_a)) / refractive_index
    design = np.column_stack([x**3, x**5])
    k1, k2 = np.linalg.lstsq(design, xd - x, rcond=None)[0]
    return float(k1), float(k2)


def rpi_v2_camera(
    resolution: tuple[int, int] = constants.DEFAULT_RESOLUTION, in_water: bool = True
) -> CameraModel:
    """Raspberry Pi Camera v2 binned to 640×480, scaled to ``resolution``.

    In water behind a flat port the focal length grows by n ≈ 1.333 and pincushion
    distortion appears (`flat_port_distortion`); in air the lens is taken as ideal.
    """
    width, height = resolution
    fx = constants.RPI_V2_FX_AIR_640
    dist = np.zeros(5)
    name = "rpi-v2 640x480 in air"
    if in_water:
        fx *= constants.WATER_REFRACTIVE_INDEX
        k1, k2 = flat_port_distortion()
        dist = np.array([k1, k2, 0.0, 0.0, 0.0])
        name = "rpi-v2 640x480 flat port in water"
    base = CameraModel(640, 480, fx, fx, 319.5, 239.5, dist, name)
    return base if (width, height) == (640, 480) else base.scaled(width, height)
