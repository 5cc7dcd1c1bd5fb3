"""render.evaluation: trials carry explicit seeds; a trial that fails or hits a bug is a
record, not the end of the sweep."""

from render.evaluation import Trial, make_trials, run_trial, run_trials


def test_trials_have_explicit_seeds():
    trials = make_trials(3, first_shape_seed=100, seed=5, scenario="random", length_m=4.0)
    assert [(t.shape_seed, t.seed) for t in trials] == [(100, 5), (101, 6), (102, 7)]
    assert all(t.run == {"scenario": "random", "length_m": 4.0} for t in trials)


def test_a_bug_in_one_trial_is_recorded_and_the_sweep_goes_on():
    bad = Trial(0, 100, 1, {"no_such_option": 1})
    record = run_trial(bad)
    assert record["failed"].startswith("bug: TypeError")
    failing = Trial(1, 100, 1, {"length_m": -3.0})  # a ConfigError: the reason is kept as said
    records = run_trials([bad, failing], jobs=1, progress=False)
    assert [r["index"] for r in records] == [0, 1]
    assert "length" in records[1]["failed"] and not records[1]["failed"].startswith("bug")
