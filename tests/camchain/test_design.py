"""The design study's cost model and per-cell figures (camchain.design)."""

import pytest

from camchain import NODE_DESIGNS, NodeDesign
from camchain.design import format_design, markdown_design, node_cost_gbp, standoff_count, summarise_cell
from camchain.spec import default_led_positions


def test_standoffs_are_the_leds_held_off_the_body():
    counts = {name: standoff_count(d) for name, d in NODE_DESIGNS.items()}
    assert counts["ring28"] == 0  # on the back face, inside the 30 mm silhouette
    assert counts["ring70"] == 3  # all three outside the silhouette
    assert counts["axial"] == 1  # the top LED 10 cm forward
    assert counts["ring70-axial"] == counts["ring70-peek"] == 3
    assert node_cost_gbp(NODE_DESIGNS["ring28"]) == 40.0 and node_cost_gbp(NODE_DESIGNS["ring70"]) == 46.0
    assert standoff_count(NodeDesign("ring31", default_led_positions(0.031))) == 3


def _record(k, error, bound, failed=None):
    if failed:
        return {"index": k, "shape_seed": 100 + k, "seed": 1 + k, "failed": failed}
    return {"index": k, "shape_seed": 100 + k, "seed": 1 + k, "failed": None,
            "robot": {"error_m": error, "sigma_m": 0.2, "nees": 3.0, "verdict": "ok", "status": "localised",
                      "bound_m": bound, "bound_pixels_only_m": 10 * bound},
            "nodes": {"error_m": [None, error], "sigma_m": [None, 0.2], "nees": [None, 3.0], "bound_m": None},
            "nodes_localised": 1, "node_count": 1, "links_used": 5 + k, "link_candidates": 10}


def test_a_cell_reports_the_median_bound_and_the_links_used():
    records = [_record(0, 0.1, 0.05), _record(1, 0.3, 0.5), _record(2, 0.2, 0.07), _record(3, 0, 0, "bug: x")]
    cell = summarise_cell(records)
    assert cell["bound"]["median_with_priors_m"] == pytest.approx(0.07)
    assert cell["bound"]["median_pixels_only_m"] == pytest.approx(0.7)
    assert cell["links"] == {"used_mean": 6.0, "candidates_mean": 10.0}
    assert cell["summary"]["robot"]["median_m"] == pytest.approx(0.2)
    assert cell["summary"]["failed"] == 1
    full = {"label": "ring28, 1 m", "cell": {"design": "ring28", "spacing_m": 1.0, "resolution_px": [640, 480],
                                             "turbidity_per_m": 0.3},
            "budget": {"nodes": 30, "power_w": 69.75, "cost_gbp": 1200.0}, **cell, "trials": records}
    text = format_design([full])
    assert "69.8" in text and "1200" in text and "trial 3 (shape 103, seed 4) failed: bug: x" in text
    row = markdown_design([full]).splitlines()[2]
    assert row.startswith("| ring28 | 1 | 640x480 | 0.3 | 30 | 69.8 | 1200 | 0.200 |") and "| 6/10 |" in row
