"""The accuracy issue's targets (camchain.targets): a sweep's summary judged against one."""

import pytest

from camchain.errors import ConfigError
from camchain.targets import TARGETS, TARGETS_HEADER, judge_target
from camchain.trials import summarise_trials

from tests.camchain.test_trials import _record

OPTIONS = {"trials": 20, "scenario": "random", "length_m": 30.0, "spacing_m": 1.0}


def _summary(errors, bounds, nees=3.0):
    return summarise_trials([_record(i, e, e, nees, b) for i, (e, b) in enumerate(zip(errors, bounds))])


def test_a_sweep_inside_every_limit_meets_its_target():
    verdict = judge_target(TARGETS["cameras"], _summary([0.1, 0.2, 0.25] * 7, [0.2] * 21), OPTIONS,
                           default_hardware=True)
    assert verdict["met"] and all(verdict["checks"].values()) and verdict["misses"] == []
    assert verdict["row"].endswith("| yes |")
    assert verdict["row"].count("|") == TARGETS_HEADER.splitlines()[0].count("|")


def test_an_rms_over_the_limit_says_whether_the_bound_itself_is_over_it():
    beyond = judge_target(TARGETS["accel"], _summary([0.1] * 18 + [0.6, 0.6], [0.2] * 20), OPTIONS,
                          default_hardware=True)
    assert not beyond["met"] and beyond["checks"]["median"] and not beyond["checks"]["rms"]
    assert "median yes" in beyond["row"] and "beyond the bound (0.200 m RMS)" in beyond["row"]
    within = judge_target(TARGETS["accel"], _summary([0.1] * 18 + [0.6, 0.6], [0.05] * 20), OPTIONS,
                          default_hardware=True)
    assert "beyond the bound" not in within["row"] and "RMS / bound" in within["row"]


def test_a_nees_outside_its_band_misses_the_target():
    verdict = judge_target(TARGETS["cameras"], _summary([0.1] * 20, [0.1] * 20, nees=9.0), OPTIONS,
                           default_hardware=True)
    assert not verdict["met"] and not verdict["checks"]["nees_in_band"] and "NEES 9.00 outside" in verdict["row"]


def test_a_sweep_outside_the_targets_conditions_is_not_judged():
    small = dict(OPTIONS, trials=3, length_m=10.0)
    verdict = judge_target(TARGETS["cameras"], _summary([0.1] * 3, [0.1] * 3), small, default_hardware=False)
    assert not verdict["met"] and all(verdict["checks"].values())
    assert verdict["conditions_missing"] == ["3 trials < 20", "10 m, not 30 m", "not the default hardware error"]
    assert "not judged" in verdict["row"]


@pytest.mark.parametrize("name, options, needs", [
    ("accel", {"aiding": [], "turbidity_per_m": 0.3}, "--aiding accel"),
    ("cameras", {"aiding": ["accel"], "turbidity_per_m": 0.3}, "no --aiding"),
    ("accel-1640", {"aiding": ["accel"], "turbidity_per_m": 0.3}, "--resolution 1640x1232"),
    ("accel-c1", {"aiding": ["accel"], "turbidity_per_m": 0.3}, "--turbidity 1"),
])
def test_a_target_refuses_a_run_not_made_for_it(name, options, needs):
    with pytest.raises(ConfigError, match=needs):
        TARGETS[name].check_options(options)
    TARGETS["accel-1640"].check_options({"aiding": ["accel"], "turbidity_per_m": 0.3, "resolution_px": (1640, 1232)})

