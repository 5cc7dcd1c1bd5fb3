"""The pictures of a run's report (`camchain.io.report`): each is a function of the
plain result.json (``camchain.result/1``) or eval.json (``camchain.eval/1``) record and
returns PNG bytes plus the list of what it could not show. matplotlib is imported only
when a picture is drawn (headless Agg).
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from camchain.geometry import matrix_from_quat_wxyz

DPI = 90
# The link matrix's cell classes: (label, colour), in the legend's order. An unused
# link's class is read from the localiser's own reason (camchain.pipeline).
LINK_CLASSES = (
    ("used", "#2e7d32"), ("used, 2 LEDs (partial)", "#81c784"), ("sheath (approximate)", "#c0ca33"),
    ("rejected", "#c62828"), ("occluded", "#6d4c41"), ("out of view", "#9e9e9e"), ("too faint", "#1565c0"),
    ("not detected", "#90caf9"), ("no frame / frame failed", "#212121"), ("other", "#ff9800"),
)
NOT_A_CANDIDATE = "#ffffff"
FLEX_COLOUR = "#d81b60"


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _to_png(fig: Any) -> bytes:
    plt = _pyplot()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI)
    plt.close(fig)
    return buffer.getvalue()


def position_cov_world(estimate: dict[str, Any]) -> np.ndarray:
    """(3, 3) world-frame position covariance, m², of a node's ``estimate`` record: gtsam
    keeps a Pose3's covariance in its body tangent space (rotation, translation; a right
    perturbation, δp_world = R δt), so the world position block is R Σ_tt Rᵀ, as
    camchain.graph.solve computes it."""
    rotation = matrix_from_quat_wxyz(np.asarray(estimate["quat_wxyz"], dtype=float))
    block = np.asarray(estimate["covariance_rot_trans"], dtype=float)[3:, 3:]
    return rotation @ block @ rotation.T


def _ellipse(centre: np.ndarray, cov2: np.ndarray, colour: str) -> Any:
    """The 2-σ ellipse of a (2, 2) covariance: semi-axes 2√λ along its eigenvectors."""
    from matplotlib.patches import Ellipse

    values, vectors = np.linalg.eigh(cov2)
    angle = float(np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1])))
    return Ellipse(tuple(centre), 4 * np.sqrt(max(values[1], 0.0)), 4 * np.sqrt(max(values[0], 0.0)),
                   angle=angle, fill=False, color=colour, alpha=0.6, lw=1)


# --- the chain, seen from above and from the side -------------------------------------
def chain_views_png(result: dict[str, Any]) -> tuple[bytes, list[str]]:
    """Top (x–y) and side (x–z) views: truth, the camera chain's estimate with 2-σ
    ellipses, nodes not localised or not vouched for, and the flex-sensor chain."""
    plt = _pyplot()
    missing: list[str] = []
    nodes = result["nodes"]
    has_truth = all(n.get("truth") for n in nodes)
    if not has_truth:
        missing.append("truth (no ground truth: a localise-only result)")
    flex_chain = (result.get("flex") or {}).get("chain_world_m")
    if not flex_chain:
        missing.append("flex-sensor chain (not in this result: runs of `camchain run` carry it)")
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    for ax, (a, b), name in zip(axes, ((0, 1), (0, 2)), ("top view", "side view")):
        _draw_view(ax, nodes, (a, b), has_truth, flex_chain)
        ax.set_xlabel("x (m)")
        ax.set_ylabel(f"{'xyz'[b]} (m)")
        ax.set_title(name)
        ax.grid(alpha=0.3)
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _to_png(fig), missing


def _draw_view(ax: Any, nodes: list[dict[str, Any]], axes: tuple[int, int], has_truth: bool,
               flex_chain: dict[str, Any] | None) -> None:
    a, b = axes
    if has_truth:
        truth = np.array([n["truth"]["t_m"] for n in nodes])
        ax.plot(truth[:, a], truth[:, b], "-o", color="#d4b000", mfc="none", mec="k", ms=5, lw=1.5,
                label="truth (nodes)")
    if flex_chain:
        for key, style, label in (("noise_free", "--", "flex chain, noise-free readings"),
                                  ("one_draw", ":", "flex chain, one noisy draw")):
            pts = np.asarray(flex_chain.get(key) or np.zeros((0, 3)), dtype=float)
            if len(pts):
                ax.plot(pts[:, a], pts[:, b], style, color=FLEX_COLOUR, lw=1.4, label=label)
    placed = [n for n in nodes if n.get("estimate")]
    for group, colour, label in (
        ([n for n in placed if not n["status"].startswith("inconsistent")], "tab:blue", "estimate, 2-σ ellipse"),
        ([n for n in placed if n["status"].startswith("inconsistent")], "tab:orange", "not vouched for"),
    ):
        if not group:
            continue
        est = np.array([n["estimate"]["t_m"] for n in group])
        ax.plot(est[:, a], est[:, b], "x", color=colour, ms=6, label=label)
        for node in group:
            cov = position_cov_world(node["estimate"])[np.ix_((a, b), (a, b))]
            ax.add_patch(_ellipse(np.asarray(node["estimate"]["t_m"])[[a, b]], cov, colour))
    lost = [n for n in nodes if not n.get("estimate") and n.get("truth")]
    if lost:
        lo = np.array([n["truth"]["t_m"] for n in lost])
        ax.plot(lo[:, a], lo[:, b], "s", color="tab:red", mfc="none", ms=7, label="not localised (truth)")


# --- error and σ along the chain -------------------------------------------------------
def error_sigma_png(result: dict[str, Any]) -> tuple[bytes, list[str]]:
    """Per node: the error against truth, the stated 1-σ (√trace) and the Cramér–Rao
    bound (with the priors in use and from the pixels only), log scale."""
    plt = _pyplot()
    missing: list[str] = []
    ids = np.array([n["id"] for n in result["nodes"]])
    sigma = np.array([np.linalg.norm(n["estimate"]["position_sigma_m"]) if n.get("estimate") else np.nan
                      for n in result["nodes"]])
    error = np.array([n["error_m"] if n.get("error_m") is not None else np.nan for n in result["nodes"]])
    fig, ax = plt.subplots(figsize=(13, 4.2))
    if np.isfinite(error).any():
        ax.semilogy(ids, np.maximum(error, 1e-4), "o-", color="tab:red", ms=4, label="error (against truth)")
    else:
        missing.append("errors (no ground truth)")
    ax.semilogy(ids, np.maximum(sigma, 1e-4), "s-", color="tab:blue", ms=4, label="stated 1-σ (√trace)")
    bound = result.get("bound") or {}
    for key, style, label in (("with_priors_m", "--", "Cramér–Rao bound, priors in use"),
                              ("pixels_only_m", ":", "Cramér–Rao bound, pixels only")):
        values = np.array([np.nan if v is None else v for v in bound.get(key) or []], dtype=float)
        if len(values) == len(ids) and np.isfinite(values).any():
            ax.semilogy(ids, np.maximum(values, 1e-4), style, color="k", lw=1.2, label=label)
    if not bound.get("with_priors_m"):
        missing.append("Cramér–Rao bound (it is evaluated at the true poses: simulated runs only)"
                       if not np.isfinite(error).any() else "Cramér–Rao bound (no `bound` in result.json)")
    flagged = [n["id"] for n in result["nodes"] if n["status"].startswith("inconsistent")]
    if flagged:
        ax.axvspan(min(flagged) - 0.5, max(flagged) + 0.5, color="tab:orange", alpha=0.12, label="not vouched for")
    ax.set_xlabel("node index (0 = base)")
    ax.set_ylabel("position (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return _to_png(fig), missing


# --- the links, camera by node ----------------------------------------------------------
def link_class(link: dict[str, Any]) -> int:
    """Index into `LINK_CLASSES` of a result.json link, from ``used`` and its ``reason``."""
    reason = str(link.get("reason") or "")
    starts = reason.startswith
    if link.get("used"):
        return 1 if starts("partial") else 2 if starts("sheath") else 0
    for index, prefixes in ((3, ("rejected",)), (4, ("occluded",)), (5, ("out of view", "partly out of view")),
                            (6, ("too faint",)), (7, ("not detected",)), (8, ("no frame", "frame failed"))):
        if reason.startswith(prefixes):
            return index
    return 9


def link_matrix_png(result: dict[str, Any]) -> tuple[bytes, list[str]]:
    """Camera (row) × node (column): what became of each candidate link."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    plt = _pyplot()
    links = result.get("links") or []
    if not links:
        return b"", ["links (none in this result)"]
    count = len(result["nodes"])
    grid = np.full((count, count), np.nan)
    for link in links:
        if 0 <= link["from"] < count and 0 <= link["to"] < count:
            grid[link["from"], link["to"]] = link_class(link)
    counts = np.bincount(grid[np.isfinite(grid)].astype(int), minlength=len(LINK_CLASSES))
    cmap = ListedColormap([c for _, c in LINK_CLASSES]).with_extremes(bad=NOT_A_CANDIDATE)
    side = min(6.5, 3.0 + 0.15 * count)
    fig, ax = plt.subplots(figsize=(side + 3.4, side))
    ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=-0.5, vmax=len(LINK_CLASSES) - 0.5,
              interpolation="nearest", origin="upper")
    ax.set_xlabel("node seen")
    ax.set_ylabel("camera of node")
    ax.set_xticks(np.arange(-0.5, count, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, count, 1), minor=True)
    ax.grid(which="minor", color="0.85", lw=0.4)
    handles = [Patch(color=c, label=f"{label} ({counts[k]})") for k, (label, c) in enumerate(LINK_CLASSES) if counts[k]]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    ax.set_title(f"{int(counts[:3].sum())} of {len(links)} candidate links used")
    fig.tight_layout()
    return _to_png(fig), []


# --- one camera's frame -------------------------------------------------------------------
LETTER_COLOURS = {"R": "#ff5252", "G": "#69f0ae", "B": "#40c4ff", "-": "#ffffff"}


def frame_png(image_rgb: np.ndarray, camera_id: int, detections: dict[str, Any] | None,
              links: list[dict[str, Any]]) -> tuple[bytes, list[str]]:
    """Camera ``camera_id``'s frame (brightened: the stored frames are linear) and a close
    view of its LEDs: every blob it found (ringed in its channel's colour) and each
    identified triplet (a triangle, solid when its link was used, dashed when not,
    labelled with the node; the legend says why a link was not used)."""
    plt = _pyplot()
    image = image_rgb.astype(float)
    scale = max(float(np.percentile(image, 99.9)), 1.0)
    shown = np.clip(image / scale, 0.0, 1.0) ** 0.5  # a display gamma: the LEDs and the dark water both readable
    height, width = image.shape[:2]
    fig, (whole, close) = plt.subplots(1, 2, figsize=(13, 5.2), gridspec_kw={"width_ratios": [width / height, 1.3]})
    uv = np.zeros((0, 2))
    if detections is not None:
        uv = np.asarray(detections.get("uv_px") or np.zeros((0, 2)), dtype=float).reshape(-1, 2)
    notes = []
    for ax in (whole, close):
        ax.imshow(shown, interpolation="nearest")
        if detections is not None:
            notes = _draw_detections(ax, plt, uv, detections, camera_id, links, label=ax is close)
    whole.set_xlim(-0.5, width - 0.5)
    whole.set_ylim(height - 0.5, -0.5)
    whole.set_title(f"camera of node {camera_id}: {len(uv)} LED blobs (display gamma 0.5)")
    in_triplets = sorted({i for t in (detections or {}).get("triplets") or [] for i in t["blobs"] if 0 <= i < len(uv)})
    focus = uv[in_triplets] if in_triplets else uv
    if len(focus):
        lo, hi = np.maximum(focus.min(axis=0), 0), np.minimum(focus.max(axis=0), [width, height])
        centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2 + 12.0, 20.0)
        close.set_xlim(centre[0] - 1.3 * half, centre[0] + 1.3 * half)
        close.set_ylim(centre[1] + half, centre[1] - half)
        whole.add_patch(plt.Rectangle((centre[0] - 1.3 * half, centre[1] - half), 2.6 * half, 2 * half,
                                      fill=False, color="w", lw=0.8, ls=":"))
    close.set_title("close view: triplets identified")
    if notes:
        close.text(0.01, 0.01, "\n".join(notes), transform=close.transAxes, fontsize=8, color="w", va="bottom",
                   bbox={"facecolor": "black", "alpha": 0.6, "lw": 0})
    for ax in (whole, close):
        ax.set_xlabel("u (px)")
    whole.set_ylabel("v (px)")
    fig.tight_layout()
    missing = [] if detections is not None else [f"detections of camera {camera_id} (not recorded in result.json)"]
    return _to_png(fig), missing


def _draw_detections(ax: Any, plt: Any, uv: np.ndarray, detections: dict[str, Any], camera_id: int,
                     links: list[dict[str, Any]], *, label: bool) -> list[str]:
    """Blobs and triplets on ``ax``; the legend lines, one per triplet."""
    letters = str(detections.get("colours", "")).ljust(len(uv), "-")
    radius = 6 if not label else 2.5
    for (u, v), letter in zip(uv, letters):
        ax.add_patch(plt.Circle((u, v), radius, fill=False, color=LETTER_COLOURS.get(letter, "#ffffff"), lw=1))
    by_node = {ln["to"]: ln for ln in links if ln["from"] == camera_id}
    notes = []
    for trip in sorted(detections.get("triplets") or [], key=lambda t: t["node"]):
        corners = uv[[i for i in trip["blobs"] if 0 <= i < len(uv)]]
        if len(corners) != 3:
            continue
        link = by_node.get(trip["node"], {})
        used = bool(link.get("used"))
        colour = "#ffeb3b" if used else "#ff9800"
        loop = np.vstack([corners, corners[:1]])
        ax.plot(loop[:, 0], loop[:, 1], "-" if used else "--", color=colour, lw=1)
        if label:
            top = corners[np.argmin(corners[:, 1])]
            ax.annotate(str(trip["node"]), top, xytext=(0, 7), textcoords="offset points", ha="center",
                        color=colour, fontsize=9, fontweight="bold")
            why = "used" if used else str(link.get("reason") or "unused").split(" (")[0][:60]
            notes.append(f"node {trip['node']}: {why}")
    return notes


# --- an evaluation sweep --------------------------------------------------------------------
def eval_errors_png(document: dict[str, Any]) -> tuple[bytes, list[str]]:
    """Histograms of the robot's error over the trials and of every node's, with the
    RMS error, the mean stated σ and the RMS Cramér–Rao bound marked."""
    plt = _pyplot()
    trials = [t for t in document.get("trials", []) if not t.get("failed")]
    robot = np.array([t["robot"]["error_m"] for t in trials if t["robot"].get("error_m") is not None], dtype=float)
    nodes = np.array([e for t in trials for e in (t.get("nodes") or {}).get("error_m", []) if e is not None], dtype=float)
    if not len(robot):
        return b"", ["error distributions (no trial localised the robot)"]
    summary = document.get("summary", {}).get("robot", {})
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.2))
    left.hist(robot, bins=min(30, max(5, len(robot) // 2)), color="tab:blue", alpha=0.7)
    for key, style, label in (("rms_m", "-", "RMS error"), ("mean_sigma_m", "--", "mean stated σ"),
                              ("rms_bound_m", ":", "RMS Cramér–Rao bound")):
        if summary.get(key) is not None:
            left.axvline(summary[key], color="k", ls=style, lw=1.2, label=f"{label} {summary[key]:.3f} m")
    left.set_xlabel("robot position error (m)")
    left.set_ylabel("trials")
    left.set_title(f"robot, {len(robot)} trials")
    left.legend(fontsize=8)
    if len(nodes):
        right.hist(nodes, bins=40, color="tab:green", alpha=0.7)
        right.set_title(f"every localised node ({len(nodes)})")
    right.set_xlabel("node position error (m)")
    right.set_ylabel("nodes")
    for ax in (left, right):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _to_png(fig), []


def eval_nees_png(document: dict[str, Any]) -> tuple[bytes, list[str]]:
    """The robot's NEES per trial against the χ²(3) band one honest trial stays in, and
    the mean NEES against the 95 % band of the mean (Bar-Shalom et al. 2001, §5.4.2)."""
    from scipy.stats import chi2

    plt = _pyplot()
    trials = [t for t in document.get("trials", []) if not t.get("failed") and t["robot"].get("nees") is not None]
    if not trials:
        return b"", ["NEES (no trial has one)"]
    summary = document.get("summary", {}).get("robot", {})
    nees = np.array([t["robot"]["nees"] for t in trials], dtype=float)
    fig, ax = plt.subplots(figsize=(13, 4.2))
    colours = ["tab:orange" if t["robot"].get("verdict") == "flagged" else "tab:blue" for t in trials]
    ax.scatter(np.arange(len(trials)), np.maximum(nees, 1e-3), c=colours, s=18, zorder=3, label="robot NEES")
    ax.set_yscale("log")
    ax.axhspan(chi2.ppf(0.025, 3), chi2.ppf(0.975, 3), color="tab:green", alpha=0.15,
               label="χ²(3) 2.5–97.5 % (one honest trial)")
    three_sigma = chi2.ppf(0.9973, 3)  # the "ok" verdict's limit (camchain.evaluate)
    ax.axhline(three_sigma, color="tab:red", lw=1, ls=":", label=f"3σ (NEES {three_sigma:.1f})")
    if summary.get("mean_nees") is not None and summary.get("nees_bounds_95"):
        lo, hi = summary["nees_bounds_95"]
        ax.axhline(summary["mean_nees"], color="tab:blue", lw=1.5, label=f"mean NEES {summary['mean_nees']:.2f}")
        ax.axhspan(lo, hi, color="tab:blue", alpha=0.12, label=f"95 % band of the mean ({lo:.2f}–{hi:.2f})")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial (orange: not vouched for)")
    ax.set_ylabel("NEES (3 dof)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    return _to_png(fig), []
