"""What `camchain run` reports is what the localiser knew: its own reasons, a surveyed
(not true) base, a flex figure that is a distribution, bugs that are not hidden."""

from __future__ import annotations

import numpy as np
import pytest

from camchain import ChainSpec, localise
from camchain.errors import DetectionError, FlexError
from camchain.evaluate import format_table
from camchain.flex import flex_monte_carlo
from helpers import synthetic_chain_frames
from render import make_shape, run_closed_loop


@pytest.fixture(scope="module")
def short_run():
    return run_closed_loop(length_m=6.0, seed=3, progress=False)


def test_link_reasons_are_the_localisers_own(short_run):
    loc_reasons = {(r.from_id, r.to_id): r.reason for r in short_run.localisation.links}
    links = short_run.result["links"]
    assert links
    for ln in links:
        assert ln["reason"] == loc_reasons[(ln["from"], ln["to"])]
        assert "truth_reason" in ln and "truth_leds_visible" in ln
    # the simulator's account is kept beside it (it knows which LEDs were hidden)
    assert any(ln["truth_reason"] for ln in links)


def test_false_triplets_are_counted(short_run):
    false = short_run.result["false_triplets"]
    flagged = [ln for ln in short_run.result["links"] if ln["false_triplet"]]
    assert false == {"identified": len(flagged), "used": sum(ln["used"] for ln in flagged)}
    for ln in flagged:
        assert ln["truth_leds_visible"] == 0 and ln["triplet_candidates"] > 0


def test_dynamic_base_is_clamped_and_surveyed_once():
    out = run_closed_loop(scenario="dynamic", length_m=8.0, frames=3, seed=2, progress=False)
    # The simulated base node does not move or turn between frames (a rigid clamp) ...
    first = out.shape.node_poses(np.array([0.0]))[0]
    from render.dynamics import dynamic_shapes

    shapes = dynamic_shapes(8.0, 3, rng=np.random.default_rng([2, 5]))
    for shape in shapes:
        np.testing.assert_allclose(shape.node_poses(np.array([0.0]))[0], shapes[0].node_poses(np.array([0.0]))[0])
    # ... and the localiser was given the surveyed pose, the same for every frame.
    np.testing.assert_allclose(out.chain.world_from_base, first)
    frames = out.result["frames"]
    assert len(frames) == 3
    first = frames[0]["robot"]
    assert first["error_m"] is not None and np.isfinite(first["error_m"]) and first["error_m"] < 1.0
    for frame in frames:  # a number, or honestly lost: never a string or NaN
        err = frame["robot"]["error_m"]
        assert err is None or (np.isfinite(err) and frame["robot"]["sigma_m"] > 0)


def test_flex_figure_is_a_monte_carlo_of_the_best_method(short_run):
    flex = short_run.result["flex"]
    assert flex["draws"] >= 200
    assert flex["method_name"] in flex["per_method"]
    assert flex["error_m"] == min(m["rms_error_m"] for m in flex["per_method"].values())
    assert flex["p10_error_m"] <= flex["median_error_m"] <= flex["p90_error_m"] <= flex["max_error_m"]
    assert "RMS end-point error" in format_table(short_run.result)


def test_flex_monte_carlo_needs_enough_draws_and_is_reproducible():
    shape = make_shape("arc", 10.0)
    a = flex_monte_carlo(shape.points_m, shape.arc_m, rng=np.random.default_rng(1))
    b = flex_monte_carlo(shape.points_m, shape.arc_m, rng=np.random.default_rng(1))
    assert a == b
    # on an arc, the arc method models the bend between sensors best (noise-free)
    model = {name: m["model_error_m"] for name, m in a["per_method"].items()}
    assert min(model, key=model.get) == "arc"
    with pytest.raises(FlexError, match="at least 200"):
        flex_monte_carlo(shape.points_m, shape.arc_m, rng=np.random.default_rng(1), draws=20)


def test_a_bug_in_one_frame_is_not_reported_as_a_failed_frame(monkeypatch):
    chain = ChainSpec(length_m=4.0)
    poses = make_shape("s-curve", chain.length_m).node_poses(chain.arc_lengths_m)
    frames = synthetic_chain_frames(chain, poses, rng=np.random.default_rng(3))
    import camchain.pipeline as pipeline

    real = pipeline.observe_camera

    def buggy(frame, *args, **kwargs):
        if frame.node_id == 1:
            raise ZeroDivisionError("a bug")
        return real(frame, *args, **kwargs)

    monkeypatch.setattr(pipeline, "observe_camera", buggy)
    with pytest.raises(ZeroDivisionError):
        localise(frames, chain)

    def bad_image(frame, *args, **kwargs):
        if frame.node_id == 1:
            raise DetectionError("image is unreadable")
        return real(frame, *args, **kwargs)

    monkeypatch.setattr(pipeline, "observe_camera", bad_image)
    loc = localise(frames, chain)
    assert loc.failed_frames == {1: "image is unreadable"}
    from camchain.evaluate import build_result

    table = format_table(build_result({}, loc, None, {}))
    assert "frame of camera 1 failed: image is unreadable" in table


@pytest.mark.parametrize("kwargs, message", [
    ({"max_curvature_per_m": 0.0}, "max_curvature_per_m"), ({"bend_sigma_rad": -1.0}, "bend_sigma_rad"),
    ({"reach_slack": float("nan")}, "reach_slack"),
])
def test_a_nonsense_localiser_config_is_refused(kwargs, message):
    from camchain import LocaliserConfig
    from camchain.errors import ConfigError

    with pytest.raises(ConfigError, match=message):
        LocaliserConfig(**kwargs)


def test_a_self_contradicting_chain_is_flagged_not_vouched_for():
    from camchain.evaluate import robot_verdict
    from camchain.graph.solve import ChainEstimate
    from camchain.pipeline import INCONSISTENT_LINK_CHI2, LinkReport, flag_inconsistent

    est = ChainEstimate(world_from_node={k: np.eye(4) for k in range(5)},
                        status={0: "base", **{k: "localised" for k in range(1, 5)}})
    est.link_chi2 = {(0, 1): 2.0, (1, 2): 5.0 * INCONSISTENT_LINK_CHI2, (2, 3): 3.0, (3, 4): 2.0 * INCONSISTENT_LINK_CHI2}
    reports = {key: LinkReport(*key, used=True) for key in est.link_chi2}
    flag_inconsistent(est, reports)
    assert est.status[1] == "localised" and est.status[0] == "base"
    assert all(est.status[k].startswith("inconsistent (link 1→2") for k in (2, 3, 4))
    assert robot_verdict(10.0, 400.0, est.status[4]) == "flagged"
    assert robot_verdict(0.1, 1.0, "localised") == "ok"
    assert robot_verdict(10.0, 400.0, "localised") == "CONFIDENT WRONG"
    # a contradicting link the solve did not use flags nothing
    est2 = ChainEstimate(world_from_node={0: np.eye(4), 1: np.eye(4)}, status={0: "base", 1: "localised"})
    est2.link_chi2 = {(0, 1): 1e6}
    flag_inconsistent(est2, {(0, 1): LinkReport(0, 1, used=False)})
    assert est2.status[1] == "localised"


def test_a_second_solve_without_the_contradicting_link_replaces_the_first_only_if_it_loses_nothing_else():
    from camchain.graph.solve import ChainEstimate
    from camchain.pipeline import INCONSISTENT_LINK_CHI2, LinkReport, first_contradiction, second_opinion_holds

    def solved(chi2: dict, used: set, nodes: int = 6):  # type: ignore[no-untyped-def]
        est = ChainEstimate(world_from_node={k: np.eye(4) for k in range(nodes)})
        est.link_chi2 = dict(chi2)
        return est, {key: LinkReport(*key, used=key in used) for key in chi2}

    # First: 1→4 (a triplet with a foreign LED) kept alone into node 4, contradicted.
    first, first_reports = solved({(0, 1): 1.0, (1, 4): 10 * INCONSISTENT_LINK_CHI2, (3, 4): 1e5, (4, 5): 2.0},
                                  {(0, 1), (1, 4), (4, 5)})
    assert first_contradiction(first, first_reports) == ((1, 4), 10 * INCONSISTENT_LINK_CHI2)
    # Without it, its rival comes back and nothing contradicts: the second wins.
    second, second_reports = solved({(0, 1): 1.0, (3, 4): 2.0, (4, 5): 3.0}, {(0, 1), (3, 4), (4, 5)})
    assert second_opinion_holds(first, first_reports, second, second_reports, (1, 4))
    # Another link lost besides the culprit: the first stands (the contradiction stays flagged).
    fewer_links, fewer_links_reports = solved({(0, 1): 1.0, (3, 4): 2.0, (4, 5): 1e5}, {(0, 1)})
    assert not second_opinion_holds(first, first_reports, fewer_links, fewer_links_reports, (1, 4))
    # A node lost, or a contradiction nearer the base: the first stands.
    fewer, fewer_reports = solved({(0, 1): 1.0, (3, 4): 2.0, (4, 5): 3.0}, {(0, 1), (3, 4), (4, 5)}, nodes=5)
    assert not second_opinion_holds(first, first_reports, fewer, fewer_reports, (1, 4))
    worse, worse_reports = solved({(0, 1): 1.0, (0, 2): 1e4, (3, 4): 2.0, (4, 5): 3.0},
                                  {(0, 1), (0, 2), (3, 4), (4, 5)})
    assert not second_opinion_holds(first, first_reports, worse, worse_reports, (1, 4))
