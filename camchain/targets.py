"""The accuracy issue's targets, and one `camchain eval` sweep judged against one of them.

Every target is on random 30 m shapes, 1 m spacing, the default hardware error and at
least 20 trials: the robot's median and RMS error at most a limit (0.30 m with cameras
only; 0.15 m with node accelerometers; 0.10 m with accelerometers at 1640×1232; 0.5 m
with accelerometers at c = 1 /m), its mean NEES inside the 95 % band an honest σ stays
in (`camchain.trials.nees_bounds`), and RMS error ≤ 1.3 × the RMS of the Cramér–Rao
bound. The README's targets table is made of `judge_target` rows (`camchain eval
--target NAME --markdown LABEL`; all four: `benchmarks/accuracy_targets.py`), so it is
printed by the evaluation, never typed.

Where the RMS misses its limit and the bound's own RMS is above the limit too, the row
says so: no estimator gets below the information the kept detections hold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from camchain.errors import ConfigError

MIN_TRIALS = 20
TARGET_LENGTH_M = 30.0
TARGET_SPACING_M = 1.0
MAX_RMS_OVER_BOUND = 1.3
_VGA = (640, 480)


@dataclass(frozen=True)
class AccuracyTarget:
    """One target: its limit on the robot's median and RMS error and the run options that
    define it (what `--target` insists on: aiding, resolution, turbidity)."""

    name: str
    label: str
    limit_m: float
    accel: bool
    resolution_px: tuple[int, int]
    turbidity_per_m: float
    options: str

    def check_options(self, options: dict[str, Any]) -> None:
        """ConfigError unless ``options`` (a sweep's `run_closed_loop` options) are this
        target's: a row must not claim a target its run was not made for."""
        wrong = []
        aiding = sorted(options.get("aiding") or [])
        if aiding != (["accel"] if self.accel else []):
            wrong.append("--aiding accel and no other sensor" if self.accel else "no --aiding (cameras only)")
        resolution = tuple(options.get("resolution_px") or _VGA)
        if resolution != self.resolution_px:
            wrong.append(f"--resolution {self.resolution_px[0]}x{self.resolution_px[1]}")
        if abs(float(options.get("turbidity_per_m", 0.3)) - self.turbidity_per_m) > 1e-9:
            wrong.append(f"--turbidity {self.turbidity_per_m:g}")
        if wrong:
            raise ConfigError(f"--target {self.name} ({self.label}) needs {', '.join(wrong)}; "
                              f"its options: {self.options}")


TARGETS: dict[str, AccuracyTarget] = {t.name: t for t in (
    AccuracyTarget("cameras", "≤ 0.30 m, cameras only, c = 0.3", 0.30, False, _VGA, 0.3,
                   "--hardware-error default"),
    AccuracyTarget("accel", "≤ 0.15 m with node accelerometers", 0.15, True, _VGA, 0.3,
                   "--hardware-error default --aiding accel"),
    AccuracyTarget("accel-1640", "≤ 0.10 m with accelerometers at 1640×1232", 0.10, True, (1640, 1232), 0.3,
                   "--hardware-error default --aiding accel --resolution 1640x1232"),
    AccuracyTarget("accel-c1", "≤ 0.5 m with accelerometers at c = 1", 0.5, True, _VGA, 1.0,
                   "--hardware-error default --aiding accel --turbidity 1"),
)}

TARGETS_HEADER = ("| target | options | robot median | RMS | mean NEES (95 % band) | RMS / bound | met? |\n"
                  "|---|---|---|---|---|---|---|")


def missing_conditions(options: dict[str, Any], default_hardware: bool) -> list[str]:
    """What of the targets' common conditions a sweep does not meet (its row says so)."""
    out = []
    if options.get("trials", 0) < MIN_TRIALS:
        out.append(f"{options.get('trials')} trials < {MIN_TRIALS}")
    if options.get("scenario") != "random":
        out.append(f"scenario {options.get('scenario')}, not random")
    if abs(float(options.get("length_m", 0)) - TARGET_LENGTH_M) > 1e-9:
        out.append(f"{options.get('length_m'):g} m, not {TARGET_LENGTH_M:g} m")
    if abs(float(options.get("spacing_m", 0)) - TARGET_SPACING_M) > 1e-9:
        out.append(f"spacing {options.get('spacing_m'):g} m, not {TARGET_SPACING_M:g} m")
    if not default_hardware:
        out.append("not the default hardware error")
    return out


def judge_target(target: AccuracyTarget, summary: dict[str, Any], options: dict[str, Any], *,
                 default_hardware: bool) -> dict[str, Any]:
    """``summary`` (`camchain.trials.summarise_trials`) against ``target``: each check,
    the misses in words, whether the target is met, and the README row."""
    rob = summary["robot"]
    lo, hi = rob["nees_bounds_95"]
    median, rms, nees, bound = rob["median_m"], rob["rms_m"], rob["mean_nees"], rob["rms_bound_m"]
    ratio = rob["rms_over_bound"]
    unplaced = summary["failed"] + summary["robot_lost"]
    checks = {
        "median": median is not None and median <= target.limit_m,
        "rms": rms is not None and rms <= target.limit_m,
        "nees_in_band": nees is not None and lo <= nees <= hi,
        "rms_over_bound": ratio is not None and ratio <= MAX_RMS_OVER_BOUND,
        "every_robot_placed": unplaced == 0,
    }
    misses = _misses(target, checks, rob, unplaced)
    conditions = missing_conditions(options, default_hardware)
    met = all(checks.values()) and not conditions
    partly = ["median yes"] if checks["median"] and not checks["rms"] else []
    verdict = "yes" if all(checks.values()) else "no: " + "; ".join(partly + misses)
    if conditions:
        verdict = f"not judged, not the target's conditions ({', '.join(conditions)}); this run: {verdict}"
    row = (f"| {target.label} | `{target.options}` | {_m(median)} | {_m(rms)} | "
           f"{_f(nees)} ({lo:.2f}–{hi:.2f}) | {_f(ratio)} (bound {_m(bound)} RMS) | {verdict} |")
    return {"target": target.name, "label": target.label, "limit_m": target.limit_m, "met": met,
            "checks": checks, "misses": misses, "conditions_missing": conditions,
            "header": TARGETS_HEADER, "row": row}


def _misses(target: AccuracyTarget, checks: dict[str, bool], rob: dict[str, Any], unplaced: int) -> list[str]:
    limit, bound = target.limit_m, rob["rms_bound_m"]
    out = []
    if not checks["median"]:
        out.append(f"median {_m(rob['median_m'])} > {limit:g} m")
    if not checks["rms"]:
        beyond = bound is not None and bound > limit
        out.append(f"RMS {_m(rob['rms_m'])} > {limit:g} m" + (f", beyond the bound ({_m(bound)} RMS)" if beyond else ""))
    if not checks["nees_in_band"]:
        lo, hi = rob["nees_bounds_95"]
        out.append(f"NEES {_f(rob['mean_nees'])} outside {lo:.2f}–{hi:.2f}")
    if not checks["rms_over_bound"]:
        out.append(f"RMS / bound {_f(rob['rms_over_bound'])} > {MAX_RMS_OVER_BOUND:g}")
    if not checks["every_robot_placed"]:
        out.append(f"{unplaced} runs without a robot estimate")
    return out


def _m(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f} m"


def _f(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"
