"""The picture of a run: top view of the true tether, true and estimated nodes, 2-σ
ellipses, nodes not localised. matplotlib is imported here only (headless Agg)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def plot_chain(
    result: dict[str, Any],
    path: Path,
    *,
    tether_points_m: np.ndarray | None,
    pillars: Sequence[Any] = (),
    position_cov_world: dict[int, np.ndarray],
) -> None:
    """Write ``path`` (PNG, atomically) for ``result`` (schema camchain.result/1).

    tether_points_m : (N, 3) the true tether centreline, m (None: not drawn)
    pillars : objects with ``centre_xy_m`` and ``radius_m``
    position_cov_world : node id -> (3, 3) world position covariance, m²
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Ellipse

    fig, ax = plt.subplots(figsize=(9, 7))
    if tether_points_m is not None:
        pts = tether_points_m
        ax.plot(pts[:, 0], pts[:, 1], color="#d4b000", lw=2, label="tether (truth)")
    for pillar in pillars:
        ax.add_patch(Circle(pillar.centre_xy_m, pillar.radius_m, color="0.6", alpha=0.6))
    truth = np.array([n["truth"]["t_m"] for n in result["nodes"]])
    ax.plot(truth[:, 0], truth[:, 1], "o", mfc="none", mec="k", ms=6, label="nodes (truth)")
    est_nodes = [n for n in result["nodes"] if n["estimate"]]
    if est_nodes:
        e = np.array([n["estimate"]["t_m"] for n in est_nodes])
        ax.plot(e[:, 0], e[:, 1], "x", color="tab:blue", ms=6, label="nodes (estimate)")
        for node in est_nodes:
            cov = position_cov_world[node["id"]][:2, :2]
            vals, vecs = np.linalg.eigh(cov)
            angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
            ax.add_patch(Ellipse(node["estimate"]["t_m"][:2], 4 * np.sqrt(max(vals[1], 0)),
                                 4 * np.sqrt(max(vals[0], 0)), angle=angle, fill=False,
                                 color="tab:blue", alpha=0.5))
    lost = [n for n in result["nodes"] if not n["estimate"]]
    if lost:
        lo = np.array([n["truth"]["t_m"] for n in lost])
        ax.plot(lo[:, 0], lo[:, 1], "s", color="tab:red", ms=7, mfc="none", label="not localised")
    r = result["robot"]
    title = f"{result['config'].get('scenario')} · turbidity {result['config'].get('turbidity_per_m')} /m · "
    title += f"robot error {r['error_m']:.3f} m" if r["error_m"] is not None else "robot not localised"
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.axis("equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    _save_figure(fig, path, dpi=110)


def plot_trials(records: list[dict[str, Any]], summary: dict[str, Any], path: Path) -> None:
    """Write ``path`` (PNG, atomically) for a `camchain eval` sweep: per trial the robot's
    error against its stated σ and its Cramér–Rao bound, and its NEES against the χ²(3)
    band an honest σ stays in."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.stats import chi2

    done = [r for r in records if not r.get("failed") and r["robot"]["error_m"] is not None]
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5))
    if done:
        err = np.array([r["robot"]["error_m"] for r in done])
        sigma = np.array([r["robot"]["sigma_m"] for r in done])
        bound = np.array([r["robot"]["bound_m"] if r["robot"]["bound_m"] is not None else np.nan for r in done])
        left.loglog(sigma, err, "o", color="tab:blue", label="stated 1-σ")
        left.loglog(bound, err, "^", color="tab:orange", mfc="none", label="Cramér–Rao bound")
        span = np.nanmin(np.concatenate([err, sigma, bound])), np.nanmax(np.concatenate([err, sigma, bound]))
        line = np.array([max(span[0], 1e-4) / 2, span[1] * 2])
        left.loglog(line, line, "k--", lw=1, label="error = σ")
        left.loglog(line, 3 * line, "k:", lw=1, label="error = 3σ")
        nees = np.array([r["robot"]["nees"] for r in done], dtype=float)
        right.semilogy(np.arange(len(done)), np.maximum(nees, 1e-3), "o", color="tab:blue", label="robot NEES")
        lo, hi = chi2.ppf(0.025, 3), chi2.ppf(0.975, 3)
        right.axhspan(lo, hi, color="tab:green", alpha=0.15, label="χ²(3) 2.5–97.5 % (one trial)")
        mlo, mhi = summary["robot"]["nees_bounds_95"]
        right.axhline(summary["robot"]["mean_nees"], color="tab:blue", lw=1.5, label="mean NEES")
        right.axhspan(mlo, mhi, color="tab:blue", alpha=0.15, label="95 % band of the mean")
        right.set_xticks(np.arange(len(done)), [str(r["shape_seed"]) for r in done], rotation=90, fontsize=7)
    left.set_xlabel("stated σ or bound (m)")
    left.set_ylabel("robot position error (m)")
    rob = summary["robot"]
    rms = "-" if rob["rms_m"] is None else f"{rob['rms_m']:.3f}"
    left.set_title(f"{summary['trials']} trials: RMS {rms} m, median "
                   f"{'-' if rob['median_m'] is None else format(rob['median_m'], '.3f')} m")
    left.grid(alpha=0.3, which="both")
    left.legend(fontsize=8)
    right.set_xlabel("shape seed")
    right.set_ylabel("NEES (3 dof)")
    right.set_title("is the stated σ honest?")
    right.grid(alpha=0.3, which="both")
    right.legend(fontsize=8)
    fig.tight_layout()
    _save_figure(fig, path, dpi=100)


def plot_design(cells: list[dict[str, Any]], path: Path) -> None:
    """Write ``path`` (PNG, atomically) for a `camchain design` study: per cell the
    robot's median and RMS error and its median Cramér–Rao bound (with the priors in
    use) against the chain's power (left) and cost (right); one colour per design."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    designs = list(dict.fromkeys(c["cell"]["design"] for c in cells))
    colours = {d: plt.get_cmap("tab10")(k % 10) for k, d in enumerate(designs)}
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=True)
    for ax, key, xlabel in ((axes[0], "power_w", "chain power, W (thesis eq. 5.1; designs dodged 1 % apart)"),
                            (axes[1], "cost_gbp", "chain cost, £")):
        for cell in cells:
            # Designs share a power (eq. 5.1 does not see the layout): dodged by 1 % apart.
            k = designs.index(cell["cell"]["design"])
            x = cell["budget"][key] * (1 + 0.01 * (k - (len(designs) - 1) / 2) * (key == "power_w"))
            rob = cell["summary"]["robot"]
            colour = colours[cell["cell"]["design"]]
            points = [(rob["median_m"], "o", "full"), (rob["rms_m"], "s", "none"),
                      (cell["bound"]["median_with_priors_m"], "^", "none")]
            ys = [y for y, _, _ in points if y is not None and y > 0]
            if len(ys) > 1:
                ax.plot([x, x], [min(ys), max(ys)], color=colour, lw=0.8, alpha=0.5)
            for y, marker, fill in points:
                if y is not None and y > 0:
                    ax.plot(x, y, marker, color=colour, fillstyle=fill, ms=7)
            if len(cells) > len(designs) and rob["median_m"]:
                c = cell["cell"]
                ax.annotate(f"{c['spacing_m']:g} m {c['resolution_px'][0]}px c{c['turbidity_per_m']:g}",
                            (x, rob["median_m"]), fontsize=6, xytext=(4, 2), textcoords="offset points")
        ax.set_yscale("log")
        if key == "power_w" and cells:  # wide enough that the 1 % dodge does not read as a difference
            powers = [c["budget"]["power_w"] for c in cells]
            ax.set_xlim(0.8 * min(powers), 1.2 * max(powers))
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("robot position error or bound, m")
    handles = [plt.Line2D([], [], color=colours[d], marker="o", ls="", label=d) for d in designs]
    handles += [plt.Line2D([], [], color="k", marker=m, fillstyle=f, ls="", label=t)
                for m, f, t in (("o", "full", "median error"), ("s", "none", "RMS error"),
                                ("^", "none", "median Cramér–Rao bound (priors in use)"))]
    axes[1].legend(handles=handles, fontsize=8, loc="best")
    trials = len(cells[0]["trials"]) if cells else 0
    fig.suptitle(f"node designs: robot error and bound against power and cost ({trials} trials a cell)")
    fig.tight_layout()
    _save_figure(fig, path, dpi=100)


def _save_figure(fig: Any, path: Path, *, dpi: int) -> None:
    """Save ``fig`` to ``path`` atomically (a temporary file renamed into place) and close it."""
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    tmp.replace(path)
