"""The statistics of many runs (`camchain eval`): error distribution, stated σ, NEES
against its χ² bounds, the Cramér–Rao bound, and the share of nodes localised.

NEES (Bar-Shalom, Li & Kirubarajan 2001, §5.4): with an honest covariance the mean of n
independent 3-dof NEES values lies inside [χ²₃ₙ(0.025), χ²₃ₙ(0.975)] / n 95 % of the
time. The robot's values are independent across trials. The nodes of one chain are not
(they share every link below them), so their bounds are given with n = the number of
trials: a conservative band.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import chi2

SCHEMA = "camchain.eval/1"


def nees_bounds(count: int, dof: int = 3, level: float = 0.95) -> tuple[float, float]:
    """The two-sided ``level`` band of the mean of ``count`` independent χ²(dof) values."""
    if count <= 0:
        return float("nan"), float("nan")
    tail = (1.0 - level) / 2.0
    return float(chi2.ppf(tail, dof * count) / count), float(chi2.ppf(1.0 - tail, dof * count) / count)


def _finite(values: list[Any]) -> np.ndarray:
    return np.array([float(v) for v in values if v is not None and np.isfinite(v)], dtype=float)


def _distribution(errors: np.ndarray) -> dict[str, float | None]:
    if errors.size == 0:
        return {"rms_m": None, "median_m": None, "p95_m": None, "max_m": None}
    return {
        "rms_m": float(np.sqrt(np.mean(errors**2))),
        "median_m": float(np.median(errors)),
        "p95_m": float(np.percentile(errors, 95)),
        "max_m": float(errors.max()),
    }


def summarise_trials(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The sweep's summary (robot and all nodes) from `render.evaluation` records."""
    done = [r for r in records if not r.get("failed")]
    placed = [r for r in done if r["robot"]["error_m"] is not None]
    robot_err = _finite([r["robot"]["error_m"] for r in placed])
    robot_nees = _finite([r["robot"]["nees"] for r in placed])
    bound = _finite([r["robot"]["bound_m"] for r in placed])
    # The trials whose robot the localiser vouches for: a "flagged" chain says its own σ
    # is no promise (a link contradicts the solution), so its NEES is reported apart.
    vouched = [r for r in placed if not str(r["robot"].get("status", "")).startswith("inconsistent")]
    vouched_nees = _finite([r["robot"]["nees"] for r in vouched])
    robot = {
        **_distribution(robot_err),
        "mean_sigma_m": float(np.mean(_finite([r["robot"]["sigma_m"] for r in placed]))) if placed else None,
        "mean_nees": float(robot_nees.mean()) if robot_nees.size else None,
        "median_nees": float(np.median(robot_nees)) if robot_nees.size else None,
        "nees_bounds_95": list(nees_bounds(robot_nees.size)),
        "mean_nees_vouched": float(vouched_nees.mean()) if vouched_nees.size else None,
        "rms_vouched_m": _rms_or_none(_finite([r["robot"]["error_m"] for r in vouched])),
        "placed_count": len(placed),
        "vouched_count": len(vouched),
        "nees_bounds_95_vouched": list(nees_bounds(vouched_nees.size)),
        "rms_bound_m": _rms_or_none(bound),
        "rms_bound_pixels_only_m": _rms_or_none(_finite([r["robot"]["bound_pixels_only_m"] for r in placed])),
        "bound_count": int(bound.size),
        "verdicts": _verdicts(records),
    }
    if robot["rms_m"] is not None and robot["rms_bound_m"]:
        robot["rms_over_bound"] = robot["rms_m"] / robot["rms_bound_m"]
    else:
        robot["rms_over_bound"] = None
    node_err = _finite([e for r in done for e in r["nodes"]["error_m"]])
    node_nees = _finite([v for r in done for v in r["nodes"]["nees"]])
    node_nees_vouched = _finite([v for r in vouched for v in r["nodes"]["nees"]])
    nodes = {
        **_distribution(node_err),
        "mean_nees": float(node_nees.mean()) if node_nees.size else None,
        "mean_nees_vouched": float(node_nees_vouched.mean()) if node_nees_vouched.size else None,
        "nees_bounds_95": list(nees_bounds(len(done))),
        "share_localised": (sum(r["nodes_localised"] for r in done) / sum(r["node_count"] for r in done)
                            if done else None),
    }
    return {"trials": len(records), "failed": len(records) - len(done), "robot_lost": len(done) - len(placed),
            "robot": robot, "nodes": nodes}


def _rms_or_none(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def _verdicts(records: list[dict[str, Any]]) -> dict[str, int]:
    out = {"ok": 0, "lost": 0, "flagged": 0, "CONFIDENT WRONG": 0, "failed": 0}
    for r in records:
        key = "failed" if r.get("failed") else (r["robot"]["verdict"] or "lost")
        out[key] = out.get(key, 0) + 1
    return out


def _m(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def format_trials(records: list[dict[str, Any]], summary: dict[str, Any]) -> str:
    """The per-trial table and the summary lines."""
    lines = [f"{'trial':>5} {'shape':>5} {'seed':>4} {'error m':>8} {'σ m':>8} {'NEES':>7} {'bound m':>8} "
             f"{'nodes':>7}  verdict"]
    for r in records:
        if r.get("failed"):
            lines.append(f"{r['index']:>5} {r['shape_seed']:>5} {r['seed']:>4}  failed: {r['failed']}")
            continue
        rb = r["robot"]
        nees = "-" if rb["nees"] is None else f"{rb['nees']:.1f}"
        lines.append(f"{r['index']:>5} {r['shape_seed']:>5} {r['seed']:>4} {_m(rb['error_m']):>8} "
                     f"{_m(rb['sigma_m']):>8} {nees:>7} {_m(rb['bound_m']):>8} "
                     f"{r['nodes_localised']:>3}/{r['node_count']:<3}  {rb['verdict']}")
    rob, nod = summary["robot"], summary["nodes"]
    lo, hi = rob["nees_bounds_95"]
    lines.append(f"robot error over {summary['trials']} trials: median {_m(rob['median_m'])} m, RMS {_m(rob['rms_m'])} m, "
                 f"95th percentile {_m(rob['p95_m'])} m, max {_m(rob['max_m'])} m")
    nees = "-" if rob["mean_nees"] is None else f"{rob['mean_nees']:.2f}"
    lines.append(f"robot: mean stated σ {_m(rob['mean_sigma_m'])} m; mean NEES {nees} (95 % bounds for an honest σ: "
                 f"{lo:.2f}–{hi:.2f})")
    if rob["vouched_count"] < rob["placed_count"]:
        vlo, vhi = rob["nees_bounds_95_vouched"]
        vn = "-" if rob["mean_nees_vouched"] is None else f"{rob['mean_nees_vouched']:.2f}"
        lines.append(f"robot: mean NEES {vn} and RMS error {_m(rob['rms_vouched_m'])} m over the {rob['vouched_count']} "
                     f"trials the localiser vouches for (not flagged; NEES bounds {vlo:.2f}–{vhi:.2f})")
    ratio = "-" if rob["rms_over_bound"] is None else f"{rob['rms_over_bound']:.2f}"
    lines.append(f"robot: RMS of the Cramér–Rao bound {_m(rob['rms_bound_m'])} m with the priors in use "
                 f"({_m(rob['rms_bound_pixels_only_m'])} m from the pixels only); RMS / bound {ratio}")
    nlo, nhi = nod["nees_bounds_95"]
    share = "-" if nod["share_localised"] is None else f"{100 * nod['share_localised']:.1f} %"
    node_nees = "-" if nod["mean_nees"] is None else f"{nod['mean_nees']:.2f}"
    lines.append(f"all nodes: error median {_m(nod['median_m'])} m, RMS {_m(nod['rms_m'])} m; mean NEES {node_nees} "
                 f"(conservative 95 % bounds {nlo:.2f}–{nhi:.2f}); {share} of nodes localised")
    v = rob["verdicts"]
    lines.append(", ".join(f"{k} {n}" for k, n in v.items() if n or k in ("ok", "CONFIDENT WRONG")))
    return "\n".join(lines)


MARKDOWN_HEADER = ("| configuration | robot median | RMS | 95 % | mean σ | robot NEES (95 % band) | RMS / bound "
                   "| nodes NEES | nodes localised | ok / flagged / confident wrong / lost |\n"
                   "|---|---|---|---|---|---|---|---|---|---|")


def markdown_row(summary: dict[str, Any], label: str) -> str:
    """One row of the README's accuracy table, from a sweep's summary."""
    rob, nod = summary["robot"], summary["nodes"]
    lo, hi = rob["nees_bounds_95_vouched"]
    nees = "-" if rob["mean_nees_vouched"] is None else f"{rob['mean_nees_vouched']:.2f} ({lo:.2f}–{hi:.2f})"
    if rob["vouched_count"] < rob["placed_count"]:
        nees += f" over {rob['vouched_count']} vouched for; all: {rob['mean_nees']:.1f}"
    ratio = "-" if rob["rms_over_bound"] is None else f"{rob['rms_over_bound']:.2f}"
    node_nees = "-" if nod["mean_nees_vouched"] is None else f"{nod['mean_nees_vouched']:.2f}"
    share = "-" if nod["share_localised"] is None else f"{100 * nod['share_localised']:.1f} %"
    v = rob["verdicts"]
    verdicts = f"{v['ok']} / {v['flagged']} / {v['CONFIDENT WRONG']} / {v['lost'] + v['failed']}"
    rms = f"{_m(rob['rms_m'])} m"
    if rob["vouched_count"] < rob["placed_count"]:
        rms += f" ({_m(rob['rms_vouched_m'])} m vouched for)"
    return (f"| {label} | {_m(rob['median_m'])} m | {rms} | {_m(rob['p95_m'])} m | "
            f"{_m(rob['mean_sigma_m'])} m | {nees} | {ratio} | {node_nees} | {share} | {verdicts} |")
