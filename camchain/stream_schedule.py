"""The streaming smoother's iSAM2 schedule (`camchain.streaming.Localiser`): what is
relinearised when, counted in epochs.

iSAM2 (Kaess et al., IJRR 31, 2012, Alg. 6: "fluid relinearisation") relinearises a
variable whose update since its linearisation point exceeds a threshold, and then
re-eliminates every clique from that variable up to the root. The static calibration
(mounts M, LED offsets P, intrinsics K) sits in the root clique and is tied to every
epoch in the window, so relinearising it re-eliminates the whole window (a batch step:
~1 s on a 30 m chain), where an update that only adds the newest epoch re-eliminates
that epoch, the one before it and the root. Its factors are nearly linear in it (the
ties C = X·M and L = X·P, the projection through K), so it is held at its linearisation
point until it has moved by `CALIBRATION_HOLD`: the Jacobians then differ by that
relative amount, the estimate itself (linearisation point + δ) keeps all of δ.
"""

from __future__ import annotations

import gtsam
import numpy as np

#: iSAM2 relinearises a per-epoch variable (X, C, L, Q, B) whose update exceeds this (rad, m).
RELINEARIZE_THRESHOLD = 1e-4
#: ... and a static one (M, P: rad, m; K: px for fx, fy, s, u0, v0, 1 for the distortion)
#: only past these: 1e-3 rad is 0.06°, a quarter of a 0.25° mount σ; 1e-3 m two LED σ;
#: 0.05 px a tenth of a pixel's σ. A tie's error is second order in the static's step
#: (~1e-6 rad against its 1e-4 σ). On in the real-time loop (~10 % less CPU per update
#: there at 31 nodes, `benchmarks/stream_update.py`); off by default: on the default
#: schedule it saved 1–30 % at 11 nodes but moved seed 2 of
#: `benchmarks/stream_vs_batch.py` from 0.417 to 0.450 m smoothed.
CALIBRATION_HOLD = {"m": np.full(6, 1e-3), "p": np.full(3, 1e-3), "k": np.array([0.05] * 5 + [1e-4] * 4)}
#: Each relinearising epoch adds its factors and then takes this many further Gauss–Newton
#: steps (relinearise, re-eliminate, solve).
UPDATE_STEPS = 2
#: gtsam's key characters of the per-epoch variables (`camchain.graph.stream_factors`).
EPOCH_VARIABLES = "xclqb"


def smoother_params(relinearize_skip: int, hold_calibration: bool = False) -> gtsam.ISAM2Params:
    """iSAM2's parameters: Cholesky, the thresholds above (``hold_calibration=False``:
    `RELINEARIZE_THRESHOLD` for every variable, as before the hold), and
    relinearisation either at every ``update()`` (``relinearize_skip=1``) or only when
    `relinearise` forces it (every ``relinearize_skip`` epochs)."""
    params = gtsam.ISAM2Params()
    if hold_calibration:
        thresholds = gtsam.ISAM2ThresholdMap()
        dims = {"x": 6, "c": 6, "l": 3, "q": 3, "b": 3}
        for char in EPOCH_VARIABLES:
            thresholds.insert((char, np.full(dims[char], RELINEARIZE_THRESHOLD)))
        for char, hold in CALIBRATION_HOLD.items():
            thresholds.insert((char, hold))
        params.setRelinearizeThreshold(thresholds)
    else:
        params.setRelinearizeThreshold(RELINEARIZE_THRESHOLD)
    params.relinearizeSkip = 1
    # Relinearising only on request counts the skip in epochs (each relinearising epoch
    # is 1 + UPDATE_STEPS update() calls), and makes the epoch that marginalises (itself
    # a batch step) the one that relinearises.
    params.enableRelinearization = relinearize_skip == 1
    # Cholesky first; the ties (σ 1e-4) beside the weak start priors (σ 10 rad, 100 m)
    # span twelve orders of information, and Cholesky gave up on a 10 Hz sequence's
    # first epoch: then the smoother restarts with QR (about 4× slower per update
    # here), as the batch refinement falls back to QR for the same reason.
    params.setFactorization("CHOLESKY")
    return params


def relinearise(smoother: gtsam.IncrementalFixedLagSmoother, relinearize_skip: int, epoch: int,
                last_keys: list[int]) -> None:
    """The Gauss–Newton steps after epoch ``epoch``'s factors joined: `UPDATE_STEPS`
    relinearising updates when ``relinearize_skip`` is 1 (iSAM2 relinearises at every
    call) or ``epoch`` is a multiple of it, none in between (an update without new
    factors or relinearisation changes nothing). A forced step re-eliminates what moved
    in a new order, ``last_keys`` (the newest epoch's) last, as iSAM2 orders new keys:
    at the root, where the next update re-eliminates anyway and the robot's marginal is
    short (unordered, it took up to 5.2 s after such a step at 31 nodes; so, 0.15 s)."""
    if relinearize_skip == 1:
        for _ in range(UPDATE_STEPS):
            smoother.update()
        return
    if epoch % relinearize_skip:
        return
    isam = smoother.getISAM2()  # the smoother's own (a reference): no new keys, so no stamps
    for _ in range(UPDATE_STEPS):
        last = gtsam.KeyGroupMap()
        for key in last_keys:
            last.insert2(key, 1)
        isam.update(constrainedKeys=last, force_relinearize=True)
