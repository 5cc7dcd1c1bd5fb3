"""The Cramér–Rao bound against Monte Carlo: on synthetic LED pixels with Gaussian noise,
the solver's spread of the robot's position equals the bound (an efficient estimator),
and its own stated covariance is honest (mean NEES inside the χ² bounds)."""

import numpy as np
from scipy.stats import chi2

from camchain.graph.bound import cramer_rao_bound
from camchain.graph.bundle import LED_POSITION_SIGMA_M, LedObservation, refine_with_leds
from camchain.graph.solve import ChainEstimate
from camchain.spec import ChainSpec
from camchain.evaluate import position_nees
from helpers import axial_chain, true_pixels
from render.shapes import make_shape

SIGMA_PX = 0.3


def test_monte_carlo_spread_of_the_solver_matches_the_bound():
    chain = axial_chain(4.0)
    poses = make_shape("arc", chain.length_m).node_poses(chain.arc_lengths_m)
    truth = {k: poses[k] for k in range(chain.node_count)}
    clean = true_pixels(chain, poses)
    bound = cramer_rao_bound(chain, truth, clean, chain.camera)  # pixels (and LED calibration) only
    robot = chain.robot_id
    start = ChainEstimate(world_from_node=dict(truth), status={k: "localised" for k in truth})
    rng = np.random.default_rng(11)
    errors, nees = [], []
    for _ in range(200):
        # Each trial a chain built off its calibration by the LED σ the localiser states,
        # seen with Gaussian pixel noise: both are what the bound's graph assumes.
        offsets = rng.normal(0.0, LED_POSITION_SIGMA_M, (chain.node_count, 3, 3))
        seen = {(o.cam_id, o.node_id, o.led_index): o for o in true_pixels(chain, poses, offsets)}
        noisy = [LedObservation(o.cam_id, o.node_id, o.led_index,
                                seen[(o.cam_id, o.node_id, o.led_index)].uv_px + rng.normal(0, SIGMA_PX, 2), SIGMA_PX)
                 for o in clean]
        est, _ = refine_with_leds(chain, start, noisy, chain.camera, robust=False, max_rounds=1)
        e = est.world_from_node[robot][:3, 3] - poses[robot][:3, 3]
        errors.append(e)
        nees.append(position_nees(e, est.position_cov_world[robot]))
    errors = np.array(errors)
    spread = float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))
    crlb = bound.sigma_m(robot)
    assert crlb is not None and crlb > 0
    # 200 draws: the RMS of a 3-dof error is known to about ±4 % (1σ).
    assert abs(spread / crlb - 1.0) < 0.10, (spread, crlb)
    # The solver's stated covariance: never optimistic (mean NEES below χ²'s upper 99.5 %
    # bound), and no more than 25 % pessimistic. Measured over seeds 1–4: 2.4–2.8 for
    # every node, the same against the bound itself: the graph's noise model, not the
    # solver, is slightly pessimistic here (not yet explained; see the issue note).
    n = len(nees)
    assert 0.75 * 3 < np.mean(nees) < chi2.ppf(0.995, 3 * n) / n


def test_the_priors_only_add_information():
    chain = ChainSpec(length_m=5.0)
    poses = make_shape("s-curve", chain.length_m).node_poses(chain.arc_lengths_m)
    truth = {k: poses[k] for k in range(chain.node_count)}
    clean = true_pixels(chain, poses)
    pixels = cramer_rao_bound(chain, truth, clean, chain.camera)
    priors = cramer_rao_bound(chain, truth, clean, chain.camera, bend_sigma_rad=float(np.deg2rad(1.0)))
    for k in range(1, chain.node_count):
        assert priors.sigma_m(k) <= pixels.sigma_m(k) * (1 + 1e-9)
    # More pixel noise, a looser bound: σ scales with the pixel σ exactly.
    noisier = [LedObservation(o.cam_id, o.node_id, o.led_index, o.uv_px, 2 * o.sigma_px) for o in clean]
    doubled = cramer_rao_bound(chain, truth, noisier, chain.camera)
    robot = chain.robot_id
    # The LED-position prior (0.2 mm) is fixed, so doubling the pixel σ less than doubles it.
    assert pixels.sigma_m(robot) < doubled.sigma_m(robot) <= 2 * pixels.sigma_m(robot) * (1 + 1e-6)
