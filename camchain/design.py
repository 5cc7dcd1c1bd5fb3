"""The node-design study's figures (`camchain design`): per cell of the grid (LED
layout × node spacing × camera resolution × turbidity) the robot's simulated error
beside the Cramér–Rao bound, and what the thesis weighs against accuracy — the chain's
power and cost.

Power is the thesis's eq. 5.1, P = (P_p + P_c + 3·P_L)·N with N = L_T / spacing nodes
(`camchain.flex.camera_budget`): 0.85 W Pi Zero, 1.25 W camera, 0.075 W per LED, so
≈ 70 W for 30 nodes; it does not depend on the LED layout, the resolution or the water.
Cost is £40 a node (the thesis's figure) plus `STANDOFF_COST_GBP` for every LED a
design holds off the body (`standoff_count`): our stated assumption, not a quote.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camchain import constants
from camchain.spec import NodeDesign
from camchain.trials import summarise_trials

SCHEMA = "camchain.design/1"


def standoff_count(design: NodeDesign) -> int:
    """How many of the design's LEDs sit on a standoff or mast: outside the body's
    silhouette (farther from the axis than its radius) or forward of its back face."""
    leds = design.led_positions_in_node
    radial = np.hypot(leds[:, 1], leds[:, 2]) > constants.NODE_BODY_RADIUS_M + 1e-9
    back_face_x = -constants.NODE_BODY_LENGTH_M / 2.0 - constants.LED_PROUD_M
    forward = leds[:, 0] > back_face_x + 1e-6
    return int(np.count_nonzero(radial | forward))


def node_cost_gbp(design: NodeDesign) -> float:
    """One node's cost: £40 (thesis) + £`STANDOFF_COST_GBP` per standoff (assumed)."""
    return constants.NODE_COST_GBP + standoff_count(design) * constants.STANDOFF_COST_GBP


def _median(values: list[Any]) -> float | None:
    finite = [float(v) for v in values if v is not None and np.isfinite(v)]
    return float(np.median(finite)) if finite else None


def summarise_cell(records: list[dict[str, Any]]) -> dict[str, Any]:
    """A cell's figures from its trials' records (`render.evaluation.trial_record`):
    the sweep summary (`summarise_trials`), the median Cramér–Rao bound of the robot
    (pixels only, and with the priors and aiding in use) and the mean links used."""
    done = [r for r in records if not r.get("failed")]
    placed = [r for r in done if r["robot"]["error_m"] is not None]
    return {
        "summary": summarise_trials(records),
        "bound": {
            "median_with_priors_m": _median([r["robot"]["bound_m"] for r in placed]),
            "median_pixels_only_m": _median([r["robot"]["bound_pixels_only_m"] for r in placed]),
        },
        "links": {
            "used_mean": float(np.mean([r["links_used"] for r in done])) if done else None,
            "candidates_mean": float(np.mean([r["link_candidates"] for r in done])) if done else None,
        },
    }


def _f(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _columns(cell: dict[str, Any]) -> list[str]:
    """The table's cells of one design cell, as text (shared by the text and markdown
    tables)."""
    c, budget, s = cell["cell"], cell["budget"], cell["summary"]
    rob, nod = s["robot"], s["nodes"]
    if rob["mean_nees_vouched"] is None:
        nees = "-"
    else:
        lo, hi = rob["nees_bounds_95_vouched"]
        nees = f"{rob['mean_nees_vouched']:.2f} ({lo:.2f}–{hi:.2f})"
        if rob["vouched_count"] < rob["placed_count"]:
            nees += f" over {rob['vouched_count']}/{rob['placed_count']}"
    links = cell["links"]
    used = "-" if links["used_mean"] is None else f"{links['used_mean']:.0f}/{links['candidates_mean']:.0f}"
    share = "-" if nod["share_localised"] is None else f"{100 * nod['share_localised']:.0f} %"
    v = rob["verdicts"]
    return [
        c["design"], f"{c['spacing_m']:g}", "x".join(map(str, c["resolution_px"])), f"{c['turbidity_per_m']:g}",
        str(budget["nodes"]), f"{budget['power_w']:.1f}", f"{budget['cost_gbp']:.0f}",
        _f(rob["median_m"]), _f(rob["rms_m"]), _f(rob["p95_m"]), _f(rob["mean_sigma_m"]), nees,
        _f(cell["bound"]["median_pixels_only_m"]), _f(cell["bound"]["median_with_priors_m"]),
        _f(rob["rms_over_bound"], 2), used, share,
        f"{v['ok']}/{v['flagged']}/{v['CONFIDENT WRONG']}/{v['lost'] + v['failed']}",
    ]


HEADINGS = ["design", "spacing m", "resolution", "c /m", "nodes", "power W", "cost £", "robot median m", "RMS m",
            "95 % m", "mean σ m", "mean NEES (95 % band)", "bound, pixels only m", "bound, with priors m",
            "RMS / bound", "links used", "nodes localised", "ok/flagged/confident wrong/lost"]


SHORT_HEADINGS = ["design", "spacing", "WxH", "c", "N", "W", "£", "median", "RMS", "p95", "mean σ",
                  "mean NEES (band)", "CRB pixels", "CRB priors", "RMS/CRB", "links", "localised", "ok/fl/cw/lost"]


def format_design(cells: list[dict[str, Any]]) -> str:
    """The study as a text table, one line per cell (errors, σ and bounds in m; CRB: the
    robot's median Cramér–Rao bound), with the trials that failed."""
    rows = [SHORT_HEADINGS] + [_columns(c) for c in cells]
    widths = [max(len(r[k]) for r in rows) for k in range(len(HEADINGS))]
    lines = ["  ".join(text.rjust(w) if k else text.ljust(w) for k, (text, w) in enumerate(zip(r, widths)))
             for r in rows]
    for cell in cells:
        for r in cell["trials"]:
            if r.get("failed"):
                lines.append(f"{cell['label']}: trial {r['index']} (shape {r['shape_seed']}, seed {r['seed']}) "
                             f"failed: {r['failed']}")
    return "\n".join(lines)


def markdown_design(cells: list[dict[str, Any]]) -> str:
    """The study as a markdown table (the README's node-design table)."""
    lines = ["| " + " | ".join(HEADINGS) + " |", "|" + "---|" * len(HEADINGS)]
    lines += ["| " + " | ".join(_columns(c)) + " |" for c in cells]
    return "\n".join(lines)
