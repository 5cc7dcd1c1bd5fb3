"""Late frames for the streaming localiser (`camchain.streaming.Localiser`): a frame
captured before the last epoch joins the epoch nearest its time, if still in the
smoother's window, each of its triplets gated first by its P3P relative pose against
that epoch's estimate."""

from __future__ import annotations

import bisect

import gtsam
import numpy as np

from camchain.errors import ConfigError
from camchain.geometry import invert_pose
from camchain.graph.bundle import LedObservation
from camchain.graph.solve import Link, floored_covariance, relative_chi2
from camchain.graph.stream_factors import pose_key
from camchain.vision import observe_camera

#: A late triplet this far (χ², 6 pixel coordinates, 99.99 %) from the epoch's prediction
#: is a wrong correspondence, not a measurement.
GATE_CHI2 = 27.9


class LateFrames:
    """`camchain.streaming.Localiser`'s late-frame methods (it holds the state they use:
    the epochs' times, the smoother, the estimate)."""

    def _add_late_frames(self) -> None:
        """Each queued late frame, observed (detection, triplets, P3P), through `add_late`."""
        late, self._late = self._late, []
        cfg = self.config
        for frame in late:
            obs = observe_camera(frame, self.chain, frame.node_id, detector=cfg.detector, triplets=cfg.triplets,
                                 reach_slack=cfg.reach_slack, max_curvature_per_m=cfg.max_curvature_per_m)
            leds = [LedObservation(frame.node_id, trip.node_id, k, trip.uv_px[k], float(trip.sigma_px[k]))
                    for trip in obs.triplets for k in range(3)]
            links = [Link(frame.node_id, j, s.node_i_from_node_j, s.covariance) for j, s in obs.solutions.items()]
            self.add_late(float(frame.timestamp_s), leds, links)

    def add_late(self, time_s: float, observations: list[LedObservation], links: list[Link]) -> int:
        """A late frame's LED pixels (one camera's), joining the epoch nearest ``time_s``:
        each observed node's pixels are kept if its relative-pose ``link`` (that
        triplet's P3P) agrees with the epoch's estimate (`GATE_CHI2`). Returns how many
        nodes' pixels joined."""
        if not self._times:
            raise ConfigError("a late frame needs an epoch to join: none yet")
        epoch = self._nearest_epoch(float(time_s))
        if epoch in self._done:  # out of the smoother's window: too late to use
            self.rejected += [(epoch, o.cam_id, n) for n, o in {o.node_id: o for o in observations}.items()]
            return 0
        poses = self._epoch_poses(epoch)
        by_node = {ln.to_id: ln for ln in links}
        kept: list[LedObservation] = []
        for node in sorted({o.node_id for o in observations}):
            mine = [o for o in observations if o.node_id == node]
            link = by_node.get(node)
            cam = mine[0].cam_id
            if cam in poses and node in poses and link is not None and self._late_chi2(epoch, link, poses) < GATE_CHI2:
                kept += mine
            else:
                self.rejected.append((epoch, cam, node))
        if kept:
            graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
            self._add_observations(epoch, kept, poses, graph, values)
            self._solve(graph, values)
        return len({o.node_id for o in kept})

    def _late_chi2(self, epoch: int, link: Link, poses: dict[int, np.ndarray]) -> float:
        """χ² (6 dof) of a late triplet's P3P relative pose against the epoch's estimate,
        the link's floored covariance widened by both nodes' marginal covariances (their
        correlation ignored: a lenient gate, for wrong correspondences only)."""
        cam, node = link.from_id, link.to_id
        widened = floored_covariance(link) + (self._marginal(pose_key(epoch, cam))
                                              + self._marginal(pose_key(epoch, node)))
        return relative_chi2(link.node_i_from_node_j, widened, invert_pose(poses[cam]) @ poses[node])

    def _nearest_epoch(self, time_s: float) -> int:
        k = bisect.bisect_left(self._times, time_s)
        candidates = [c for c in (k - 1, k) if 0 <= c < len(self._times)]
        return min(candidates, key=lambda c: abs(self._times[c] - time_s))

