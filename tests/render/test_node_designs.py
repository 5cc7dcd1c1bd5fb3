"""Every node design renders and localises in closed loop, with the same spec in the
simulator and the localiser (issue 10, item 8)."""

import pytest

from camchain import NODE_DESIGNS
from camchain.cli.main import main
from render import run_closed_loop


@pytest.mark.parametrize("design", list(NODE_DESIGNS))
def test_each_design_localises_a_short_chain(design):
    out = run_closed_loop(length_m=6.0, node_design=design, progress=False)  # ~5 s a design
    assert out.chain.design == design and out.result["config"]["node_design"] == design
    robot = out.result["robot"]
    # Stated tolerance: 5 cm at the robot of a 6 m s-curve in c = 0.3 /m water (ring28
    # gives 0.01 m here), with an honest σ.
    assert robot["error_m"] is not None and robot["error_m"] < 0.05, robot
    assert robot["verdict"] == "ok", robot
    used = sum(1 for link in out.result["links"] if link["used"])
    assert used >= 12, f"{used} of {len(out.result['links'])} links used"


def test_run_takes_a_node_design_and_lists_them(capsys):
    assert main(["run", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    for name in NODE_DESIGNS:
        assert f"{name}:" in help_text
    assert main(["run", "--node-design", "ring99", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "invalid choice" in err


@pytest.mark.parametrize("design, visible", [("ring28", ()), ("ring70", (1,)), ("ring70-peek", (0, 1, 2))])
def test_which_leds_of_the_node_two_ahead_peek_past_the_next_on_a_straight_run(design, visible):
    import numpy as np

    from camchain import ChainSpec
    from render import WaterModel, make_shape, simulate_chain

    chain = ChainSpec(length_m=3.0, design=design)
    sim = simulate_chain(chain, make_shape("straight", 3.0), WaterModel(turbidity_per_m=0.3),
                         np.random.default_rng(1), progress=False, camera_ids=[0])
    leds = sim.led_truth[0]
    assert tuple(int(k) for k in leds.led_index[(leds.node_ids == 1) & leds.visible]) == (0, 1, 2)
    # Node 2 behind node 1: ring28 is hidden whole; ring70's side LEDs (−30°) graze node
    # 1's body and only its top LED shows; ring70-peek's (−10°) clear it.
    assert tuple(int(k) for k in leds.led_index[(leds.node_ids == 2) & leds.visible]) == visible
