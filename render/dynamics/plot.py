"""Pictures of a tether-model run: snapshots of the chain in a plane, plus each link's
two coordinates against time (the layout of the thesis's figures 3.4–3.10).
matplotlib is imported when drawing (headless Agg backend)."""

from __future__ import annotations

import io

import numpy as np

from render.dynamics.cases import CaseRun

_AXES = "xyz"


def plot_case_png(run: CaseRun, *, links_shown: int = 12, dpi: int = 110) -> bytes:
    """PNG bytes: left, the chain at each recorded time (colour = time); right, the
    two plotted coordinates of every k-th node against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = run.result
    a, b = run.plane
    positions = res.positions_m  # (K, n, 3)
    times = res.times_s
    fig = plt.figure(figsize=(11.0, 5.0), dpi=dpi)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.3, 1.0))
    ax = fig.add_subplot(grid[:, 0])
    cmap = plt.get_cmap("viridis")
    span = max(float(times[-1] - times[0]), 1e-9)
    for k in run.snapshot_indices:
        colour = cmap((times[k] - times[0]) / span)
        ax.plot(positions[k, :, a], positions[k, :, b], "-", color=colour, lw=1.4)
        ax.plot(positions[k, -1, a], positions[k, -1, b], "o", color=colour, ms=4)
    ax.plot([positions[0, 0, a]], [positions[0, 0, b]], "ks", ms=6, label="base (fixed)")
    for pillar in res.model.pillars if run.plane == (0, 1) else ():
        ax.add_patch(plt.Circle(pillar.centre_xy_m, pillar.radius_m, color="0.6", alpha=0.6))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{_AXES[a]} (m)")
    ax.set_ylabel(f"{_AXES[b]} (m)")
    ax.set_title(run.description, fontsize=9)
    ax.legend(loc="best", fontsize=8)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(times[0], times[-1]))
    fig.colorbar(sm, ax=ax, label="time (s)", shrink=0.8)
    nodes = np.unique(np.linspace(1, positions.shape[1] - 1, min(links_shown, positions.shape[1] - 1)).astype(int))
    for row, axis in enumerate((a, b)):
        axt = fig.add_subplot(grid[row, 1])
        for i in nodes:
            axt.plot(times, positions[:, i, axis], "-", lw=1.0, color=cmap(i / (positions.shape[1] - 1)))
        axt.set_ylabel(f"{_AXES[axis]} of node (m)")
        axt.grid(alpha=0.3)
        if row == 1:
            axt.set_xlabel("time (s)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()
