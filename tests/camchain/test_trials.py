"""The statistics of a sweep (camchain.trials) on records whose answers are known."""

import numpy as np
import pytest
from scipy.stats import chi2

from camchain.trials import MARKDOWN_HEADER, format_trials, markdown_row, nees_bounds, summarise_trials


def _record(index, error, sigma, nees, bound, verdict="ok", localised=10):
    return {
        "index": index, "shape_seed": 100 + index, "seed": 1 + index, "failed": None,
        "robot": {"error_m": error, "sigma_m": sigma, "nees": nees, "verdict": verdict, "status": "localised",
                  "bound_m": bound, "bound_pixels_only_m": None if bound is None else 10 * bound},
        "nodes": {"error_m": [None, None if error is None else error / 2, error], "sigma_m": [None, sigma, sigma],
                  "nees": [None, nees, nees], "bound_m": [None, bound, bound]},
        "nodes_localised": localised, "node_count": 10, "links_used": 30, "seconds": 1.0,
    }


def test_nees_bounds_are_the_chi2_band_of_the_mean():
    lo, hi = nees_bounds(20)
    assert lo == pytest.approx(chi2.ppf(0.025, 60) / 20)
    assert hi == pytest.approx(chi2.ppf(0.975, 60) / 20)
    assert lo < 3 < hi
    assert all(np.isnan(nees_bounds(0)))


def test_summary_of_known_records():
    records = [_record(0, 0.1, 0.1, 1.0, 0.05), _record(1, 0.3, 0.2, 2.0, 0.15),
               _record(2, 0.2, 0.2, 6.0, None, localised=5),
               {"index": 3, "shape_seed": 103, "seed": 4, "failed": "the chain could not be solved", "seconds": 0.1}]
    s = summarise_trials(records)
    assert s["trials"] == 4 and s["failed"] == 1
    rob = s["robot"]
    assert rob["rms_m"] == pytest.approx(np.sqrt((0.01 + 0.09 + 0.04) / 3))
    assert rob["median_m"] == pytest.approx(0.2)
    assert rob["mean_nees"] == pytest.approx(3.0)
    assert rob["rms_bound_m"] == pytest.approx(np.sqrt((0.05**2 + 0.15**2) / 2))
    assert rob["bound_count"] == 2
    assert rob["verdicts"]["ok"] == 3 and rob["verdicts"]["failed"] == 1
    assert s["nodes"]["share_localised"] == pytest.approx(25 / 30)
    text = format_trials(records, s)
    assert "failed: the chain could not be solved" in text and "RMS / bound" in text
    row = markdown_row(s, "cameras only")
    assert row.startswith("| cameras only | 0.200 m |") and row.count("|") == MARKDOWN_HEADER.splitlines()[0].count("|")


def test_a_sweep_with_no_robot_placed_reports_without_crashing():
    s = summarise_trials([_record(0, None, None, None, None, verdict="lost")])
    assert s["robot"]["rms_m"] is None and s["robot_lost"] == 1
    assert "lost 1" in format_trials([_record(0, None, None, None, None, verdict="lost")], s)


def test_a_flagged_trial_is_reported_apart_from_the_vouched_for_ones():
    flagged = _record(1, 5.0, 0.1, 2500.0, 0.1, verdict="flagged")
    flagged["robot"]["status"] = "inconsistent (link 3→4 contradicts the chain, χ² = 900)"
    records = [_record(0, 0.1, 0.1, 3.0, 0.1), flagged]
    s = summarise_trials(records)
    rob = s["robot"]
    assert rob["placed_count"] == 2 and rob["vouched_count"] == 1
    assert rob["mean_nees_vouched"] == pytest.approx(3.0) and rob["mean_nees"] == pytest.approx(1251.5)
    assert rob["rms_vouched_m"] == pytest.approx(0.1)
    assert "over the 1 trials the localiser vouches for" in format_trials(records, s)
    assert "(0.100 m vouched for)" in markdown_row(s, "x")
