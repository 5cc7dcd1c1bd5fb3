"""A smoothness prior from the tether's bending stiffness, as a gtsam factor.

Between two consecutive nodes a stiff tether bends about evenly: for a constant-curvature
span the chord from node i to node j bisects their tangents, so node j's axis is node
i's axis reflected about the chord, x_j = 2(c·x_i)c − x_i. A real tether's curvature
changes slowly along it (Δκ per span), so the reflection holds to about Δκ·s/2 rad;
the factor penalises the difference with a robust loss so that a genuine kink
(a wrap round a pillar) is fought only linearly (Huber). It constrains the two bending angles of the pair,
not the roll about the tether, and it never uses ground truth: it is the same physical
fact that resolves the P3P ambiguity in `camchain.pnp`.
"""

from __future__ import annotations

import gtsam
import numpy as np

NUMERIC_STEP = 1e-6


def _residual(pose_i: gtsam.Pose3, pose_j: gtsam.Pose3) -> np.ndarray:
    x_i = pose_i.rotation().matrix()[:, 0]
    x_j = pose_j.rotation().matrix()[:, 0]
    chord = pose_j.translation() - pose_i.translation()
    chord = chord / max(np.linalg.norm(chord), 1e-9)
    return x_j - (2.0 * np.dot(chord, x_i) * chord - x_i)


def _error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians) -> np.ndarray:  # type: ignore[no-untyped-def]
    key_i, key_j = this.keys()
    pose_i, pose_j = values.atPose3(key_i), values.atPose3(key_j)
    r = _residual(pose_i, pose_j)
    if jacobians is not None:
        # Central differences in each pose's tangent space (gtsam right retraction).
        for slot, (base, other, first) in enumerate(((pose_i, pose_j, True), (pose_j, pose_i, False))):
            jac = np.zeros((3, 6))
            for k in range(6):
                d = np.zeros(6)
                d[k] = NUMERIC_STEP
                plus, minus = base.retract(d), base.retract(-d)
                rp = _residual(plus, other) if first else _residual(other, plus)
                rm = _residual(minus, other) if first else _residual(other, minus)
                jac[:, k] = (rp - rm) / (2 * NUMERIC_STEP)
            jacobians[slot] = jac
    return r


def smooth_bend_factor(key_i: int, key_j: int, sigma_rad: float, robust_k: float = 2.0) -> gtsam.CustomFactor:
    """Factor pulling node j's axis towards node i's axis reflected about their chord."""
    base = gtsam.noiseModel.Isotropic.Sigma(3, sigma_rad)
    noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(robust_k), base)
    return gtsam.CustomFactor(noise, [key_i, key_j], _error)
