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
