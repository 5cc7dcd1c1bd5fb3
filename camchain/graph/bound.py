"""The Cramér–Rao bound of the chain: how well *any* unbiased estimator could place each
node from the same detections, with the same pixel noise and the same priors.

The bound is the inverse of the Fisher information (Kay 1993, *Fundamentals of
Statistical Signal Processing I*, §3.7): for Gaussian measurement noise, the Gauss–Newton
information JᵀΣ⁻¹J of the factor graph linearised at the *true* poses. It is built from
exactly the graph the joint refinement solved (`camchain.graph.bundle.build_led_graph`):
the LEDs the localiser kept, their stated pixel σ, the calibrated LED geometry, the
sheath-only spans, and — for the "with priors" bound — the smooth-bend prior and any
aiding factors. Robust kernels are dropped (unit weight: at the truth every residual is
noise-free). Its marginal position covariances are gtsam's, as for the estimate.

Ground truth enters here only for scoring: the bound says whether the estimator (error
above the bound) or the information (error at the bound) limits the accuracy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from gtsam.symbol_shorthand import X

from camchain.camera import CameraModel
from camchain.graph.bundle import LedObservation, build_led_graph
from camchain.graph.solve import ExtraFactors, Link, marginals_of
from camchain.spec import ChainSpec

#: A node whose bound exceeds this (m, √trace) is reported as unobservable: the
#: information matrix is singular along some direction of its position.
UNOBSERVABLE_M = 1e3


@dataclass
class ChainBound:
    """Cramér–Rao bound per node: (3, 3) world position covariance, m² (nodes of the
    estimate only)."""

    position_cov_world: dict[int, np.ndarray] = field(default_factory=dict)

    def sigma_m(self, node_id: int) -> float | None:
        """√trace of the node's bound covariance (None: not in the graph, or unobservable)."""
        cov = self.position_cov_world.get(node_id)
        if cov is None:
            return None
        value = float(np.sqrt(max(np.trace(cov), 0.0)))
        return value if np.isfinite(value) and value < UNOBSERVABLE_M else None


def cramer_rao_bound(
    chain: ChainSpec,
    true_world_from_node: dict[int, np.ndarray],
    led_observations: list[LedObservation],
    camera: CameraModel,
    *,
    pose_links: list[Link] | None = None,
    bend_sigma_rad: float | None = None,
    extra_factors: ExtraFactors | None = None,
) -> ChainBound:
    """The bound of every node in ``true_world_from_node`` (the nodes the localiser
    placed, at their true poses) from ``led_observations`` (those it used).

    Without ``bend_sigma_rad`` and ``extra_factors`` it is the pixels-only bound.
    ``pose_links`` (sheath spans) are re-measured at the truth with their stated
    covariance.
    """
    nodes = sorted(true_world_from_node)
    inside = set(nodes)
    obs = [o for o in led_observations if o.cam_id in inside and o.node_id in inside]
    sheath = [
        dataclasses.replace(
            ln, node_i_from_node_j=np.linalg.inv(true_world_from_node[ln.from_id]) @ true_world_from_node[ln.to_id])
        for ln in pose_links or [] if ln.from_id in inside and ln.to_id in inside
    ]
    built = build_led_graph(
        chain, true_world_from_node, obs, camera, robust=False, bend_sigma_rad=bend_sigma_rad,
        pose_links=sheath, extra_factors=extra_factors, unit_weights=True,
    )
    marginal = marginals_of(built.graph, built.values, built.keys)
    bound = ChainBound()
    for node in nodes:
        rotation = true_world_from_node[node][:3, :3]
        cov = np.asarray(marginal(X(node)))[3:, 3:]
        bound.position_cov_world[node] = rotation @ cov @ rotation.T
    return bound
