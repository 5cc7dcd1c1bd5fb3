"""Figures of the flex-sensor comparator, after the thesis's figs. 4.9, 4.17–4.19 and
4.22–4.27. Each function returns the PNG as bytes (the caller saves it); matplotlib is
imported inside the functions, with the Agg backend, so the core never needs it.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from camchain.errors import FlexError
from camchain.flex.model import FlexLayout, Junction, Method, joint_points, modelled_shape
from camchain.flex.budget import ChainBudget
from camchain.flex.gamma import SpiralResult
from camchain.flex.montecarlo import MonteCarloResult


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        raise FlexError("plots need matplotlib: pip install matplotlib") from None
    return plt


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    fig.clf()
    _pyplot().close(fig)
    return buf.getvalue()


def forward_png(theta_rad: np.ndarray, layout: FlexLayout, *, method: Method | int, junction: Junction | str) -> bytes:
    """The modelled chain in the plane (fig. 4.9): the arcs and every piece end."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 6))
    shape = modelled_shape(theta_rad, layout, method=method, junction=junction)
    joints = joint_points(theta_rad, layout, method=method, junction=junction)
    ax.plot(shape[:, 0], shape[:, 1], "-", color="tab:blue", label="modelled tether")
    ax.plot(joints[:, 0], joints[:, 1], "o", color="tab:orange", ms=4, label="piece ends")
    ax.plot(*joints[-1], "*", color="tab:red", ms=12, label=f"end ({joints[-1][0]:.3f}, {joints[-1][1]:.3f})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x across (m)")
    ax.set_ylabel("y along the deployment (m)")
    ax.set_title(f"flex chain: {layout.n_sensors} sensors, method {int(Method.parse(method))}, {Junction.parse(junction).value} junction")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _png(fig)


def montecarlo_png(result: MonteCarloResult) -> bytes:
    """Error histograms in x and y with the ±1σ band shaded (figs. 4.17–4.18)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    samples = result.samples_error_m
    for k, (ax, stats, name) in enumerate(zip(axes, (result.x, result.y), ("x (across)", "y (along)"))):
        data = samples[:, k]
        ax.hist(data, bins=120, density=True, color="tab:blue", alpha=0.75)
        lo, hi = stats.mean_error_m - stats.std_m, stats.mean_error_m + stats.std_m
        ax.axvspan(lo, hi, color="tab:orange", alpha=0.25, label="mean ± 1σ")
        ax.axvline(stats.mean_error_m, color="tab:red", lw=1)
        ax.set_xlabel(f"{name} error (m)")
        ax.set_ylabel("density")
        ax.set_title(f"{name}: mean {stats.mean_error_m:.3f} m, σ {stats.std_m:.3f} m")
        ax.legend(fontsize=8)
    noise = f"{result.noise.value} {'σ' if result.noise.value == 'gaussian' else '±'}{math.degrees(result.sigma_rad):.3g}°"
    fig.suptitle(f"{result.layout.n_sensors} sensors, {noise}, {result.iterations} iterations ({len(samples)} plotted)")
    return _png(fig)


def precision_png(sigma_deg: Sequence[float], std_x_m: Sequence[float], *, target_std_m: float, required_deg: float) -> bytes:
    """Across-track end-point σ against reading precision, log-log (fig. 4.19)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.loglog(sigma_deg, std_x_m, "o-", label="Monte Carlo σ_x")
    ax.axhline(target_std_m, color="tab:red", ls="--", label=f"target {target_std_m:g} m")
    ax.axvline(required_deg, color="tab:green", ls=":", label=f"needed ≈ {required_deg:.3g}°")
    ax.set_xlabel("reading precision σ (deg)")
    ax.set_ylabel("end-point σ across (m)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)


def gamma_png(gamma_single_rad: np.ndarray, single_error_m: np.ndarray, spiral: SpiralResult) -> bytes:
    """One section's error against γ (figs. 4.22–4.23) and the spiral's MSE (4.26–4.27)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    g1 = np.degrees(gamma_single_rad)
    axes[0, 0].plot(g1, single_error_m[:, 0] * 100)
    axes[0, 0].set_title("one section: x error")
    axes[0, 1].plot(g1, single_error_m[:, 1] * 100)
    axes[0, 1].set_title("one section: y error")
    for ax in axes[0]:
        ax.set_xlabel("γ (deg)")
        ax.set_ylabel("actual − model (cm)")
    g2 = np.degrees(spiral.gamma_rad)
    axes[1, 0].plot(g2, spiral.mse_x_m2)
    axes[1, 0].set_title(f"spiral of {spiral.n_sections} sections: MSE in x")
    axes[1, 1].plot(g2, spiral.mse_y_m2)
    axes[1, 1].set_title(f"spiral of {spiral.n_sections} sections: MSE in y")
    for ax in axes[1]:
        ax.set_xlabel("γ (deg)")
        ax.set_ylabel("MSE (m²)")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return _png(fig)


def budget_png(flex: Sequence[ChainBudget], camera: ChainBudget) -> bytes:
    """Parts cost and power of the flex chain for each sampling interval, beside the
    camera chain's (eqs. 4.1, 4.19, 5.1)."""
    plt = _pyplot()
    fig, (ax_cost, ax_power) = plt.subplots(1, 2, figsize=(10, 4))
    labels = [f"{b.system}\n{b.interval_m:g} m" for b in flex] + [f"camera\n{camera.interval_m:g} m"]
    cost = [b.cost_gbp for b in flex] + [camera.cost_gbp]
    power = [b.power_w if b.power_w is not None else np.nan for b in (*flex, camera)]
    colours = ["tab:blue"] * len(flex) + ["tab:orange"]
    ax_cost.bar(labels, cost, color=colours)
    ax_cost.set_ylabel("parts cost (GBP)")
    ax_power.bar(labels, power, color=colours)
    ax_power.set_ylabel("power (W)")
    ax_power.set_yscale("log")
    for ax in (ax_cost, ax_power):
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{camera.tether_length_m:g} m tether")
    fig.tight_layout()
    return _png(fig)


def compare_png(centreline_world_m: np.ndarray, comparison: dict[str, Any]) -> bytes:
    """The true tether (projected into the flex chain's plane) beside the flex chain's
    noise-free and noisy shapes; ``comparison`` is a `compare_flex` result."""
    plt = _pyplot()
    lay = comparison["layout"]
    layout = FlexLayout(lay["n_sensors"], lay["sensor_length_m"], lay["separation_m"], lay["lead_in_m"], lay["lead_out_m"])
    plane = comparison["plane"]
    axes_world = np.column_stack([plane["x_axis_world"], plane["y_axis_world"]])
    true_xy = (np.asarray(centreline_world_m) - plane["origin_world_m"]) @ axes_world
    kw = {"method": comparison["method"], "junction": comparison["junction"]}
    clean = modelled_shape(np.radians(comparison["theta_true_deg"]), layout, **kw)
    noisy = modelled_shape(np.radians(comparison["theta_measured_deg"]), layout, **kw)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(true_xy[:, 0], true_xy[:, 1], "k-", lw=2, label="true tether (projected)")
    ax.plot(clean[:, 0], clean[:, 1], "-", color="tab:green", label="flex chain, true readings")
    ax.plot(noisy[:, 0], noisy[:, 1], "-", color="tab:red", label=f"flex chain, σ {comparison['noise']['sigma_deg']:g}°")
    ax.plot(*comparison["true_end_plane_m"], "ko", ms=7)
    ax.plot(*comparison["estimated_end_plane_m"], "r*", ms=12, label=f"estimate, error {comparison['error_plane_norm_m']:.2f} m")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x across (m)")
    ax.set_ylabel("y along the deployment (m)")
    ax.set_title(f"flex chain: {layout.n_sensors} sensors, method {comparison['method']}, {comparison['junction']} junction")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _png(fig)
