"""Pictures of a calibration: corner coverage over the image and residual vectors.

matplotlib is imported inside the functions (Agg backend), so importing `calib` does
not need a display.
"""

from __future__ import annotations

import os

import numpy as np

from calib.crossval import CrossValidation
from calib.intrinsics import IntrinsicsResult
from camchain.errors import ConfigError


def plot_calibration(
    result: IntrinsicsResult,
    path: str | os.PathLike[str],
    *,
    crossval: CrossValidation | None = None,
    residual_scale: float | None = None,
) -> None:
    """Write a PNG: (left) every used corner, coloured by view, with each view's outline
    — the coverage; (right) residual vectors (projected − detected), magnified.

    With ``crossval``, a third panel maps the two half-models' disagreement (px).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cam = result.camera
    panels = 3 if crossval is not None else 2
    fig, axes = plt.subplots(1, panels, figsize=(5.2 * panels, 4.4), constrained_layout=True)
    colours = plt.cm.viridis(np.linspace(0, 1, max(1, len(result.views))))
    residuals = np.concatenate([v.residuals_uv for v in result.views])
    norms = np.linalg.norm(residuals, axis=1)
    if residual_scale is None:
        typical = float(np.percentile(norms, 95)) if len(norms) else 1.0
        residual_scale = 0.05 * max(cam.width, cam.height) / max(typical, 1e-6)
    for view, colour in zip(result.views, colours):
        uv = view.detection.pixels_uv
        axes[0].scatter(uv[:, 0], uv[:, 1], s=4, color=colour)
        hull = _outline(uv)
        axes[0].plot(hull[:, 0], hull[:, 1], "-", lw=0.6, color=colour)
        axes[1].quiver(
            uv[:, 0], uv[:, 1], view.residuals_uv[:, 0] * residual_scale, view.residuals_uv[:, 1] * residual_scale,
            angles="xy", scale_units="xy", scale=1.0, color=colour, width=0.002,
        )
    axes[0].set_title(f"coverage: {result.corner_count} corners in {len(result.views)} views")
    axes[1].set_title(
        f"residuals ×{residual_scale:.0f} (RMS {result.rms_px:.3f} px, max {norms.max():.3f} px)"
    )
    for ax in axes[:2]:
        _image_axes(ax, cam.width, cam.height)
    if crossval is not None:
        dis = crossval.disagreement
        us, vs = np.unique(dis.pixels_uv[:, 0]), np.unique(dis.pixels_uv[:, 1])
        grid = dis.distance_px.reshape(len(vs), len(us))
        mesh = axes[2].pcolormesh(us, vs, grid, shading="nearest", cmap="magma")
        fig.colorbar(mesh, ax=axes[2], label="px")
        axes[2].set_title(
            f"half A vs half B ({crossval.split}): mean {dis.mean_px:.3f}, max {dis.max_px:.3f} px"
        )
        _image_axes(axes[2], cam.width, cam.height)
    fig.suptitle(f"{result.board}  fx {cam.fx:.2f}  fy {cam.fy:.2f}  cx {cam.cx:.2f}  cy {cam.cy:.2f}")
    try:
        fig.savefig(os.fspath(path), dpi=110)
    except OSError as exc:
        raise ConfigError(f"cannot write plot {os.fspath(path)!r}: {exc.strerror or exc}") from None
    except ValueError as exc:  # an unknown file type: matplotlib names the formats it has
        raise ConfigError(f"cannot write plot {os.fspath(path)!r}: {exc}") from None
    finally:
        plt.close(fig)


def _image_axes(ax, width: int, height: int) -> None:  # type: ignore[no-untyped-def]
    ax.set_xlim(-0.5, width - 0.5)
    ax.set_ylim(height - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")


def _outline(uv: np.ndarray) -> np.ndarray:
    """Closed convex hull of (N, 2) points."""
    import cv2

    hull = cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2)
    return np.vstack([hull, hull[:1]])
