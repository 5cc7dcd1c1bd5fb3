"""The streaming smoother's data (`camchain.streaming.Localiser`): what one epoch adds
(`EpochInput`) and its estimate (`StreamEstimate`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from camchain.graph.bundle import LedObservation
from camchain.graph.solve import Link
from camchain.pipeline import Localisation


@dataclass
class EpochInput:
    """What one epoch adds: its time, where its own solve put the nodes (the initial
    values), the LED pixels that are measurements, the sheath-only relative poses and
    the bend prior's σ per span the data gave (None: the config's)."""

    time_s: float
    world_from_node: dict[int, np.ndarray]
    led_observations: list[LedObservation]
    pose_links: list[Link] = field(default_factory=list)
    bend_sigma_rad: float | None = None
    snapshot: Localisation | None = None
    capture_times_s: dict[int, float] = field(default_factory=dict)  # camera -> its capture time

    @classmethod
    def from_localisation(cls, loc: Localisation, time_s: float,
                          capture_times_s: dict[int, float] | None = None) -> "EpochInput":
        """The snapshot's measurements, without the nodes it does not vouch for (status
        "inconsistent": a link contradicts its chain, or a node is beyond the tether's
        reach): the smoother holds those by the motion model instead of taking in
        pixels the snapshot itself doubts."""
        est = loc.estimate
        doubted = {n for n, status in est.status.items() if status.startswith("inconsistent")}
        poses = {n: p for n, p in est.world_from_node.items() if n not in doubted}
        leds = [o for o in loc.led_observations if o.cam_id not in doubted and o.node_id not in doubted]
        links = [ln for ln in loc.pose_links if ln.from_id not in doubted and ln.to_id not in doubted]
        return cls(float(time_s), poses, leds, links, est.bend_sigma_rad, loc, dict(capture_times_s or {}))


@dataclass
class StreamEstimate:
    """The estimate at one epoch: node id -> (4, 4) world pose and 6×6 covariance
    (gtsam tangent order ω, v, at the node), for the nodes the chain reaches (with
    ``Localiser(covariances="robot")``, the robot's covariance only); the epoch's own
    snapshot (the frame-by-frame result), when it had one."""

    epoch: int
    time_s: float
    world_from_node: dict[int, np.ndarray] = field(default_factory=dict)
    covariance: dict[int, np.ndarray] = field(default_factory=dict)
    snapshot: Localisation | None = None
    timings_s: dict[str, float] = field(default_factory=dict)  # its update's: snapshot, smoother (s)

    def position_cov_world(self, node: int) -> np.ndarray:
        rot = self.world_from_node[node][:3, :3]
        return rot @ self.covariance[node][3:, 3:] @ rot.T
