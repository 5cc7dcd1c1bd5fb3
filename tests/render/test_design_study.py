"""The design study's grid and sweep: every cell on the same shapes and seeds, a grid
the chain cannot take refused up front, and a cell whose trials fail recorded while the
sweep goes on."""

import pytest

import render.evaluation
from camchain import ConfigError, SolveError
from render.design_study import MAX_CELLS, design_grid, design_trials, run_design_study


def test_the_grid_is_every_combination_on_the_same_shapes_and_seeds():
    cells = design_grid(["ring28", "axial"], [1.0, 0.5], [(640, 480)], [0.3, 1.0], length_m=6.0)
    assert len(cells) == 8 and cells[0].design == cells[3].design == "ring28" and cells[4].design == "axial"
    trials = design_trials(cells, 3, first_shape_seed=7, seed=2, length_m=6.0, scenario="random")
    assert len({t.index for t in trials}) == 24
    for k, cell in enumerate(cells):
        mine = trials[3 * k:3 * k + 3]
        assert [(t.shape_seed, t.seed) for t in mine] == [(7, 2), (8, 3), (9, 4)]
        assert all(t.run["node_design"] == cell.design and t.run["spacing_m"] == cell.spacing_m for t in mine)
    with pytest.raises(ConfigError, match="per cell"):
        design_trials(cells, 1, node_design="ring70")


@pytest.mark.parametrize(
    "grid, message",
    [
        (([], [1.0], [(640, 480)], [0.3]), "at least one of its designs"),
        ((["ring28"], [1.0], [], [0.3]), "at least one of its resolutions"),
        ((["nope"], [1.0], [(640, 480)], [0.3]), "unknown node design 'nope'"),
        ((["ring28"], [0.1], [(640, 480)], [0.3]), "too short"),
        ((["ring28"], [8.0], [(640, 480)], [0.3]), "longer than the tether"),
        ((["ring28"], [1.0], [(640, 99999)], [0.3]), "out of range"),
        ((["ring28"], [1.0], [(640, 480)], [-1.0]), ">= 0"),
        ((["ring28"], [1.0] * (MAX_CELLS + 1), [(640, 480)], [0.3]), "the limit is"),
    ],
)
def test_a_grid_the_chain_cannot_take_is_refused(grid, message):
    with pytest.raises(ConfigError, match=message):
        design_grid(*grid, length_m=6.0)


def test_a_failing_cell_is_recorded_and_the_sweep_goes_on(monkeypatch):
    real = render.evaluation.run_closed_loop

    def axial_fails(**kwargs):
        if kwargs["node_design"] == "axial":
            raise SolveError("the chain cannot be solved (injected)")
        return real(**kwargs)

    monkeypatch.setattr(render.evaluation, "run_closed_loop", axial_fails)
    cells = design_grid(["axial", "ring28"], [1.0], [(320, 240)], [0.3], length_m=4.0)
    axial, ring28 = run_design_study(cells, trials_per_cell=1, length_m=4.0, jobs=1, progress=False)
    assert axial["trials"][0]["failed"] == "the chain cannot be solved (injected)"
    assert axial["summary"]["failed"] == 1 and axial["summary"]["robot"]["verdicts"]["failed"] == 1
    assert axial["bound"]["median_with_priors_m"] is None and axial["links"]["used_mean"] is None
    assert not ring28["trials"][0]["failed"] and ring28["summary"]["robot"]["median_m"] is not None
    assert ring28["budget"]["power_w"] == pytest.approx(4 * 2.325) and axial["budget"]["cost_gbp"] == 4 * 42.0
