"""A streaming localiser: node cameras' frames arrive one at a time, each with its capture
time, and one incremental gtsam problem (iSAM2: Kaess et al., "iSAM2: Incremental
smoothing and mapping using the Bayes tree", IJRR 31, 2012) holds every node's pose at
every epoch, plus the chain's static calibration; the current estimate of every node,
with its covariance, is there at any time.

One `update` makes an epoch of the frames that arrived since the last:

1. the epoch's own snapshot: the batch localiser (`camchain.localise`) on those frames
   — detection, triplets, P3P, the consensus start, outlier rounds, the sheath fallback
   and the partial views — decides which LED pixels are measurements and where the
   nodes start; the snapshot is what a frame-by-frame localiser reports;
2. the epoch's factors join the smoother: the surveyed base, the smooth-bend prior
   (the σ the snapshot's data gave it), the sheath links, and every LED pixel it kept as
   a projection factor from the camera C(k, i) to the LED L(k, ·) — each tied rigidly to
   its node through the *static* mount M(i) and LED offset P(·) (`camchain.graph.stream_factors`):
   calibration error is a bias shared by every epoch, estimated as the chain changes
   shape (self-calibration), never averaged as noise;
3. the motion model ties X(k−1, i) to X(k, i) (`MotionModel`); a node the epoch's
   frames do not reach is held by it and by the bend prior.

A frame captured before the last epoch (late) adds its LED pixels to the epoch nearest
its time, each triplet gated first against that epoch's estimate. A camera with no
frame in an epoch adds nothing. Aiding sensors enter the snapshot (``extra_factors``)
but not the smoother yet.
"""

from __future__ import annotations

import logging
import time

import gtsam
import numpy as np

from camchain.errors import ConfigError, SolveError
from camchain.frames import Frame
from camchain.graph.bundle import gtsam_calibration
from camchain.graph.solve import BASE_SIGMA, pose3
from camchain.graph.stream_factors import (
    EPOCH_STRIDE, MotionModel, bend_key, bend_offset_drift, bend_offset_prior, bend_tie, intrinsics_key, motion_factor,
    mount_key, pose_key, seen_led_epoch,
)
from camchain.pipeline import LocaliserConfig, localise
from camchain.stream_calib import CalibrationLoop
from camchain.stream_converge import converged
from camchain.stream_observe import ObservationFactors
from camchain.stream_late import GATE_CHI2, LateFrames  # noqa: F401 (GATE_CHI2: where it was)
from camchain.stream_schedule import RELINEARIZE_THRESHOLD, UPDATE_STEPS, relinearise, smoother_params  # noqa: F401
from camchain.stream_track import TrackState, track_epoch
from camchain.stream_data import EpochInput, StreamEstimate
from camchain.spec import ChainSpec
from camchain.vision import decode_detections
from camchain.vision.detect import FrameDetections

log = logging.getLogger(__name__)

#: A real-time loop (`Localiser`'s ``relinearize_skip``, ``marginalise_every``): iSAM2
#: relinearises only every 10th epoch, the one that drops 10 epochs at once. Each
#: relinearisation of the calibration shared by every epoch, and each marginalisation,
#: re-eliminates the whole window (`camchain.stream_schedule`); between them an update
#: is a partial elimination of the newest epoch.
REALTIME_RELINEARIZE_SKIP = 10
REALTIME_MARGINALISE_EVERY = 10
#: Epochs a node's velocity is taken over (`Localiser._twist_estimate`), for the motion
#: between an epoch's time and each camera's own capture. On a fast synthetic sway
#: (tests/camchain/test_streaming.py) 1, 2, 3, 5 epochs gave nodes NEES 3.0, 3.5, 4.5,
#: 6.0: a longer baseline lags a turn more than it averages.
VELOCITY_EPOCHS = 1
#: Epochs kept in the smoother: 1 s at 10 Hz; the cost of an update grows with it (older
#: epochs still move when the static calibration does).
WINDOW_EPOCHS = 10
#: With tracking, a full snapshot at least every this many epochs (0.5 s at 10 Hz), the
#: tracks checked against it (10 let the robot drift further: stream_track.py, seed 1).
CHECK_EPOCHS = 5


class Localiser(ObservationFactors, LateFrames):
    """Streaming localiser over a chain (see the module docstring).

    ``add_frame`` queues one camera's frame; ``update`` makes an epoch of everything
    queued and returns its estimate; ``estimate(epoch)`` is any epoch's estimate given
    everything so far (smoothed); ``calibration()`` the self-calibrated mounts.
    ``add_epoch`` takes an epoch's measurements directly (LED pixels from the bus, or a
    snapshot already computed).

    iSAM2's schedule (`camchain.stream_schedule`): ``relinearize_skip`` epochs between
    relinearisations (1: at every update), ``marginalise_every`` epochs dropped at once,
    ``hold_calibration`` (the static calibration relinearised only once it has moved by
    `stream_schedule.CALIBRATION_HOLD`; default False: at the per-epoch threshold),
    ``smoothed_covariances`` (False: an epoch leaving the window keeps its poses, its
    covariances NaN; None, the default: False with ``relinearize_skip`` > 1, where each
    takes minutes at 31 nodes), ``converge`` (`camchain.stream_converge`; None: with skip 1).
    ``calibrate_every`` (None, the default: the static calibration is a variable of the
    smoother): the calibration on its own loop, a block solve every that many epochs,
    held with its covariance by the per-epoch factors in between (`camchain.stream_calib`).
    """

    def __init__(self, chain: ChainSpec, config: LocaliserConfig | None = None, motion: MotionModel | None = None,
                 *, window: int = WINDOW_EPOCHS, covariances: str = "all", tracking: bool = False,
                 check_epochs: int = CHECK_EPOCHS, relinearize_skip: int = 1, marginalise_every: int = 1,
                 hold_calibration: bool = False, smoothed_covariances: bool | None = None, converge: bool | None = None,
                 calibrate_every: int | None = None):
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
            raise ConfigError(f"the smoother's window must be a whole number of epochs >= 1, got {window!r}")
        if covariances not in ("all", "robot", "none"):
            raise ConfigError(f"covariances must be 'all', 'robot' or 'none', got {covariances!r}")
        # Each node's marginal costs a walk of iSAM2's Bayes tree (about 20 ms on a 10 m
        # chain): "robot" computes only the robot's, for a real-time loop; "none" none
        # (`covariance(node)` gives one on request).
        self.covariances = covariances
        # Tracking (`camchain.stream_track`): after a snapshot, each camera's LEDs are found
        # near their prediction; a full snapshot at least every `check_epochs` epochs.
        if isinstance(check_epochs, bool) or not isinstance(check_epochs, (int, np.integer)) or check_epochs < 1:
            raise ConfigError(f"check_epochs must be a whole number of epochs >= 1, got {check_epochs!r}")
        self.tracking, self.check_epochs = bool(tracking), int(check_epochs)
        for name, value in (("relinearize_skip", relinearize_skip), ("marginalise_every", marginalise_every)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"{name} must be a whole number >= 1, got {value!r}")
        self.relinearize_skip, self.marginalise_every = int(relinearize_skip), int(marginalise_every)
        # A leaving epoch's covariance walks the Bayes tree from deep below the root: ~0.3 s
        # at 31 nodes, minutes after nine partial updates (relinearize_skip 10).
        self.smoothed_covariances = (self.relinearize_skip == 1 if smoothed_covariances is None
                                     else bool(smoothed_covariances))
        self.converge = self.relinearize_skip == 1 if converge is None else bool(converge)  # a batch step an epoch
        self._track = TrackState()
        self.track_log: list[tuple[int, str]] = []  # (epoch, why) of each snapshot tracking fell back to
        self.chain = chain
        self.config = config or LocaliserConfig()
        self.motion = motion or MotionModel()
        self.window = int(window)
        params = smoother_params(self.relinearize_skip, hold_calibration)
        # Fixed lag over epoch numbers (the keys' timestamps): an epoch more than `window`
        # behind the latest is marginalised into a prior on what remains; the static
        # calibration is always kept (its timestamp is renewed every update).
        self._isam = gtsam.IncrementalFixedLagSmoother(float(window), params)
        self._static: set[int] = set()
        self._done: dict[int, StreamEstimate] = {}  # epochs marginalised out: their last estimate
        self._spans: list[dict[int, int]] = []  # per epoch, the spans with a bend residual B: i -> j
        self._twists: list[dict[int, np.ndarray]] = []  # per epoch, each node's velocity before it
        self._first_live = 0  # the first epoch of the current smoother (`_restart`)
        self._cal = gtsam_calibration(chain.camera)
        if calibrate_every is not None and (isinstance(calibrate_every, bool) or not isinstance(
                calibrate_every, (int, np.integer)) or calibrate_every < 1):
            raise ConfigError(f"calibrate_every must be None or a whole number of epochs >= 1, got {calibrate_every!r}")
        self._held = None if calibrate_every is None else CalibrationLoop(chain, int(calibrate_every), self._cal)
        self._times: list[float] = []
        self._placed: list[set[int]] = []
        self._pending: list[Frame] = []
        self._messages: list[tuple[float, FrameDetections]] = []
        self._late: list[Frame] = []
        self._values = gtsam.Values()  # the latest estimate of every variable
        self._solve_s = (0.0, 0.0)  # the last `_solve`'s (iSAM2, marginals of epochs leaving), s
        self.rejected: list[tuple[int, int, int]] = []  # (epoch, camera, node): late triplets gated out

    # --- input ----------------------------------------------------------------------
    def add_frame(self, frame: Frame) -> None:
        """Queue ``frame`` (its ``timestamp_s`` is its capture time) for the next
        `update`; a frame captured before the last epoch is late and joins the epoch
        nearest its time."""
        if not (0 <= frame.node_id < self.chain.node_count and self.chain.nodes[frame.node_id].has_camera):
            raise ConfigError(f"frame of node {frame.node_id}, which has no camera in this chain")
        t = frame.timestamp_s
        if t is not None and not np.isfinite(t):
            raise ConfigError(f"frame of node {frame.node_id}: capture time must be finite, got {t}")
        if t is not None and self._times and t < self._times[-1] - 1e-9:
            self._late.append(frame)
        else:
            self._pending.append(frame)

    def add_message(self, message: bytes) -> None:
        """Queue one camera's bus message (`camchain.vision.encode_detections`: its blobs,
        detected on the node, with its capture time) for the next `update`."""
        det, time_s, _exposure = decode_detections(message)
        if not (0 <= det.node_id < self.chain.node_count and self.chain.nodes[det.node_id].has_camera):
            raise ConfigError(f"bus message of node {det.node_id}, which has no camera in this chain")
        if self._times and time_s < self._times[-1] - 1e-9:
            raise ConfigError(f"bus message of node {det.node_id} at {time_s} s is older than the last epoch "
                              f"({self._times[-1]} s): late detections are not taken yet, only late frames")
        self._messages.append((time_s, det))

    def update(self, time_s: float | None = None, *, extra_factors=None) -> StreamEstimate:  # type: ignore[no-untyped-def]
        """A new epoch of the queued frames (one per camera: a camera's latest); its
        time is ``time_s`` or the median of their capture times. Late frames join their
        epochs first. ``extra_factors``: aiding factors for the snapshot."""
        self._add_late_frames()
        latest: dict[int, Frame] = {}
        for frame in self._pending:
            if frame.node_id not in latest or (frame.timestamp_s or 0.0) >= (latest[frame.node_id].timestamp_s or 0.0):
                latest[frame.node_id] = frame
        frames = [latest[k] for k in sorted(latest)]
        detections = {det.node_id: det for _, det in sorted(self._messages, key=lambda m: m[0]) if det.node_id not in latest}
        stamps = [f.timestamp_s for f in frames] + [t for t, det in self._messages if det.node_id not in latest]
        messages, self._pending, self._messages = self._messages, [], []
        t = time_s if time_s is not None else (float(np.median(stamps)) if stamps else (self._times or [0.0])[-1])
        times = {f.node_id: float(f.timestamp_s) for f in frames}
        times.update({det.node_id: float(tm) for tm, det in messages if det.node_id in detections})
        t0 = time.perf_counter()
        if self.tracking and extra_factors is None and (frames or detections):
            epoch_input, why, track_s = self._tracked_input(frames, detections, t, times)
            if epoch_input is not None:
                track_time = time.perf_counter() - t0
                est = self.add_epoch(epoch_input)
                self._track.after_tracking(epoch_input)
                est.timings_s.update({"track": track_time, **{f"track_{k}": v for k, v in track_s.items()}})
                return est
            self.track_log.append((len(self._times), why))
        snapshot = (localise(frames, self.chain, self.config, extra_factors=extra_factors, detections=detections)
                    if frames or detections else None)
        snapshot_s = time.perf_counter() - t0
        epoch_input = EpochInput.from_localisation(snapshot, t, times) if snapshot else EpochInput(t, {}, [])
        est = self.add_epoch(epoch_input)
        self._track.after_snapshot(epoch_input)
        est.timings_s["snapshot"] = snapshot_s
        return est

    def _tracked_input(self, frames: list[Frame], detections: dict[int, FrameDetections], t: float,
                       times: dict[int, float]) -> tuple[EpochInput | None, str, dict[str, float]]:
        """The epoch's input by tracking (`stream_track.track_epoch`), or (None, why) when
        it must be a snapshot: the first epoch, the periodic check, a lost or ambiguous
        track."""
        if not self._times:
            return None, "first epoch", {}
        if self._track.since_snapshot + 1 >= self.check_epochs:
            return None, "periodic check", {}
        last = len(self._times) - 1
        return track_epoch(self.chain, self._track, {f.node_id: (f.image_rgb, f.camera) for f in frames}, detections,
                           t, times, self._times[last], self._epoch_poses(last), self._twist_estimate(last + 1),
                           self._values, self.motion, self.config.detector)

    def add_epoch(self, epoch_input: EpochInput) -> StreamEstimate:
        """Add one epoch's measurements (see `EpochInput`) and return its estimate."""
        t = float(epoch_input.time_s)
        if not np.isfinite(t):
            raise ConfigError(f"epoch time must be finite, got {t}")
        if self._times and t < self._times[-1]:
            raise ConfigError(f"epoch time {t} s is before the last epoch's {self._times[-1]} s")
        t0 = time.perf_counter()
        epoch = len(self._times)
        previous = self._epoch_poses(epoch - 1) if epoch else {}
        start = {**previous, **epoch_input.world_from_node}
        if not start:
            start = {0: self.chain.world_from_base}
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        # Very weak priors at the start (σ 10 rad, 100 m: the batch solve's last resort): a
        # node seen only through a partial view (one or two LEDs) and the bend prior has a
        # direction nothing measures, and iSAM2's elimination must not fail on it.
        weak = gtsam.noiseModel.Diagonal.Sigmas(np.array([10.0] * 3 + [100.0] * 3))
        for node, pose in start.items():
            values.insert(pose_key(epoch, node), pose3(pose))
            graph.add(gtsam.PriorFactorPose3(pose_key(epoch, node), pose3(pose), weak))
        graph.add(gtsam.PriorFactorPose3(pose_key(epoch, 0), pose3(self.chain.world_from_base),
                                         gtsam.noiseModel.Isotropic.Sigma(6, BASE_SIGMA)))
        self._spans.append({})
        self._times.append(t)
        self._add_bend(epoch, sorted(start), epoch_input, graph, values)
        self._times.pop()
        for link in epoch_input.pose_links:
            if link.from_id in start and link.to_id in start:
                graph.add(gtsam.BetweenFactorPose3(pose_key(epoch, link.from_id), pose_key(epoch, link.to_id),
                                                   pose3(link.node_i_from_node_j),
                                                   gtsam.noiseModel.Gaussian.Covariance(link.covariance)))
        if epoch > self._first_live:
            dt = t - self._times[-1]
            for node in sorted(set(start) & self._placed[-1]):
                graph.add(motion_factor(pose_key(epoch - 1, node), pose_key(epoch, node), dt, self.motion))
        self._twists.append(self._twist_estimate(epoch))
        self._times.append(t)
        self._placed.append(set(start))
        obs = [o for o in epoch_input.led_observations if o.cam_id in start and o.node_id in start]
        delays, pose_level = {cam: tm - t for cam, tm in epoch_input.capture_times_s.items()}, graph.size()
        self._add_observations(epoch, obs, start, graph, values, delays)
        try:
            self._solve(graph, values)
        except RuntimeError as exc:  # gtsam's elimination failed: never lose the sequence for it
            why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            qr = self._isam.params().getFactorization() == "QR"
            if self._first_live == epoch and qr:
                raise SolveError(f"the streaming smoother cannot solve epoch {epoch}: {why}") from None
            log.warning("the smoother's update failed at epoch %d (%s): it restarts there with QR, the epochs "
                        "before kept as they were", epoch, why)
            for kept in (self._times, self._placed, self._twists, self._spans):
                kept.pop()
            self._restart(epoch)
            return self.add_epoch(epoch_input)
        calibration_s = self._calibrate(epoch, graph, values, pose_level, (obs, start, delays))
        t1 = time.perf_counter()
        est = self.estimate(epoch)
        est.snapshot = epoch_input.snapshot
        done = time.perf_counter()
        # smoother = all of it; isam2 = the updates; marginals = the covariances reported
        est.timings_s = {"smoother": done - t0, "isam2": self._solve_s[0],
                         "marginals": self._solve_s[1] + done - t1,
                         "graph": t1 - t0 - sum(self._solve_s) - calibration_s}
        if self._held is not None:
            est.timings_s["calibration"] = calibration_s
        return est

    def _calibrate(self, epoch: int, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, pose_level: int,
                   pixels: tuple) -> float:  # type: ignore[type-arg]
        """With the calibration on its own loop: record the epoch (its first
        ``pose_level`` factors and values, its ``pixels``: observations, starts,
        capture delays) and run the block solve when it is due; its time (s)."""
        if self._held is None:
            return 0.0
        block = gtsam.NonlinearFactorGraph()
        for i in range(pose_level):
            block.push_back(graph.at(i))
        if not self._held.record((epoch, block, values, pixels)):
            return 0.0
        return self._held.solve(self._values, self._static_form)

    def _static_form(self, recorded: tuple) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:  # type: ignore[type-arg]
        """A recorded epoch's factors with its pixels in the static form (the
        calibration as variables, `ObservationFactors` with ``full``)."""
        epoch, block, values, (obs, start, delays) = recorded
        graph, pixel_values = gtsam.NonlinearFactorGraph(block), gtsam.Values()
        self._add_observations(epoch, obs, start, graph, pixel_values, delays, full=True)
        kept = gtsam.Values(values)
        kept.insert_or_assign(pixel_values)
        return graph, kept

    # --- output ---------------------------------------------------------------------
    @property
    def epochs(self) -> int:
        return len(self._times)

    def estimate(self, epoch: int | None = None) -> StreamEstimate:
        """Epoch ``epoch``'s estimate (default the latest) given everything so far."""
        if not self._times:
            raise ConfigError("no epoch yet: call update() after adding frames")
        epoch = len(self._times) - 1 if epoch is None else int(epoch)
        if not 0 <= epoch < len(self._times):
            raise ConfigError(f"no epoch {epoch}: there are {len(self._times)}")
        if epoch in self._done:
            return self._done[epoch]
        out = StreamEstimate(epoch, self._times[epoch])
        robot = self.chain.node_count - 1
        for node in sorted(self._placed[epoch]):
            key = pose_key(epoch, node)
            out.world_from_node[node] = self._values.atPose3(key).matrix()
            if self.covariances == "all" or (self.covariances == "robot" and node == robot):
                out.covariance[node] = self._marginal(key)
        return out

    def covariance(self, node: int, epoch: int | None = None) -> np.ndarray:
        """Node ``node``'s 6×6 marginal covariance at ``epoch`` (default the latest), on
        request (with ``covariances="none"`` or for a node "robot" leaves out)."""
        epoch = len(self._times) - 1 if epoch is None else int(epoch)
        if epoch in self._done or not 0 <= epoch < len(self._times) or node not in self._placed[epoch]:
            raise ConfigError(f"no covariance of node {node} at epoch {epoch}: not placed, or out of the window")
        return self._marginal(pose_key(epoch, node))

    def calibration(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Camera node id -> (estimated node_from_cam (4, 4), its 6×6 covariance), for
        every camera that has contributed a pixel."""
        out, (values, marginal) = {}, self._static_source()
        for node in range(self.chain.node_count):
            key = mount_key(node)
            if values.exists(key):
                out[node] = (values.atPose3(key).matrix(), marginal(key))
        return out

    def _static_source(self):  # type: ignore[no-untyped-def]
        """Where the static calibration is: its values and marginal covariance."""
        return (self._held.values, self._held.marginal) if self._held is not None else (self._values, self._marginal)

    def intrinsics(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Camera node id -> (its estimated fx, fy, cx, cy in px, their 1-σ), for every
        camera whose intrinsics are self-calibrated (its spec states an intrinsics σ)."""
        out, (values, marginal) = {}, self._static_source()
        for node in range(self.chain.node_count):
            key = intrinsics_key(node)
            if values.exists(key):
                cal = values.atCal3DS2(key)
                cov = marginal(key)
                sigma = np.sqrt(np.diag(cov)[[0, 1, 3, 4]]) if cov.shape == (9, 9) else np.full(4, np.nan)
                out[node] = (np.array([cal.fx(), cal.fy(), cal.px(), cal.py()]), sigma)
        return out

    # --- internals ------------------------------------------------------------------
    def _marginal(self, key: int) -> np.ndarray:
        """The marginal covariance of ``key``; NaN (and a warning) where the smoother's
        elimination cannot give one (an ill-conditioned system): a σ it cannot state is
        no σ, never a guess."""
        try:
            return np.asarray(self._isam.marginalCovariance(key))
        except RuntimeError as exc:
            log.warning("no covariance for %s: %s", gtsam.DefaultKeyFormatter(key),
                        str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__)
            return np.full((9, 9) if gtsam.Symbol(key).chr() == ord("k") else (6, 6), np.nan)

    def _restart(self, epoch: int) -> None:
        """A fresh smoother from ``epoch`` on (static calibration back to its stated
        prior: what the old one learnt cannot be carried without its information); the
        epochs before keep their last poses, their covariances unknown (NaN)."""
        for old in range(len(self._done), epoch):
            poses = {n: self._values.atPose3(pose_key(old, n)).matrix() for n in self._placed[old]}
            self._done[old] = StreamEstimate(old, self._times[old], poses, {n: np.full((6, 6), np.nan) for n in poses})
        params = self._isam.params()
        params.setFactorization("QR")
        self._isam = gtsam.IncrementalFixedLagSmoother(float(self.window), params)
        self._static, self._values, self._first_live = set(), gtsam.Values(), epoch

    def _poses_only(self, epoch: int) -> StreamEstimate:
        """Epoch ``epoch``'s smoothed poses, its covariances not computed (NaN)."""
        poses = self._epoch_poses(epoch)
        return StreamEstimate(epoch, self._times[epoch], poses, {n: np.full((6, 6), np.nan) for n in poses})

    def _epoch_poses(self, epoch: int) -> dict[int, np.ndarray]:
        if epoch in self._done:
            return dict(self._done[epoch].world_from_node)
        return {n: self._values.atPose3(pose_key(epoch, n)).matrix() for n in self._placed[epoch]}

    def _add_bend(self, epoch: int, nodes: list[int], epoch_input: EpochInput, graph: gtsam.NonlinearFactorGraph,
                  values: gtsam.Values) -> None:
        """The smooth-bend prior between consecutive nodes (σ grows as span², as in the
        batch refinement), none across a sheath span. Its residual is a property of the
        shape, the same in frames taken a moment apart: each span's residual is a variable
        B(k, i) (`stream_factors.bend_tie`), carried from epoch to epoch as the shape
        changes (`bend_offset_drift`), with the prior's σ where it first enters."""
        sigma = epoch_input.bend_sigma_rad
        if sigma is None:
            sigma = self.config.span_bend_sigma_rad(self.chain.spacing_m)
        if sigma is None:
            return
        sheath = {(ln.from_id, ln.to_id) for ln in epoch_input.pose_links}
        dt = self._times[-1] - self._times[-2] if epoch else 0.0
        for a, b in zip(nodes[:-1], nodes[1:]):
            if (a, b) in sheath:
                continue
            span_sigma = sigma * (b - a) ** 2
            previous = self._spans[-2].get(a) if epoch > self._first_live and len(self._spans) > 1 else None
            drift = bend_offset_drift(epoch, a, dt, span_sigma) if previous == b else None
            start = self._values.atPoint3(bend_key(epoch - 1, a)) if drift is not None else np.zeros(3)
            values.insertPoint3(bend_key(epoch, a), np.asarray(start, dtype=float))
            graph.add(bend_tie(epoch, a, b))
            graph.add(drift if drift is not None else bend_offset_prior(epoch, a, span_sigma))
            self._spans[-1][a] = b

    def _twist_estimate(self, epoch: int) -> dict[int, np.ndarray]:
        """Node id -> its velocity (body frame, gtsam order ω, v; per s) over the last
        `VELOCITY_EPOCHS` epochs: Log(X(k−1−n)⁻¹·X(k−1))/Δt (a longer baseline averages
        the epochs' own errors, a shorter one follows a turn); empty before two epochs."""
        back = min(VELOCITY_EPOCHS, epoch - 1)
        if back < 1 or self._times[-1] - self._times[-1 - back] <= 0:
            return {}
        dt = self._times[-1] - self._times[-1 - back]
        older, newer = self._epoch_poses(epoch - 1 - back), self._epoch_poses(epoch - 1)
        return {n: np.asarray(gtsam.Pose3.Logmap(pose3(older[n]).between(pose3(newer[n]))), dtype=float) / dt
                for n in newer if n in older}

    def _solve(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> None:
        """One smoother update: each new key stamped with its epoch, the static keys
        renewed; epochs falling out of the window are kept as their last estimate."""
        latest = len(self._times) - 1
        # Marginalising costs a re-elimination of the window whatever is dropped: drop
        # ``marginalise_every`` epochs at once (the lag grows by latest mod n in between).
        lag = self.window + latest % self.marginalise_every
        self._isam.setSmootherLag(float(lag))
        t0 = time.perf_counter()
        for epoch in range(len(self._done), latest - lag):  # keys stamped < latest − lag go
            self._done[epoch] = self.estimate(epoch) if self.smoothed_covariances else self._poses_only(epoch)
        t1 = time.perf_counter()
        stamps: dict[int, float] = {}
        for key in values.keys():
            if gtsam.Symbol(key).chr() in (ord("m"), ord("p"), ord("k")):
                self._static.add(key)
            elif gtsam.Symbol(key).chr() == ord("q"):
                stamps[key] = float(seen_led_epoch(key))
            else:
                stamps[key] = float(gtsam.Symbol(key).index() // EPOCH_STRIDE)
        stamps.update({key: float(latest) for key in self._static})
        self._isam.update(graph, values, stamps)
        relinearise(self._isam, self.relinearize_skip, latest, [k for k in values.keys() if k not in self._static])
        # iSAM2's Gauss–Newton can diverge: checked by a trust-region solve (`stream_converge`)
        self._values, self._isam = converged(self._isam, self._values, values, self.converge)
        self._solve_s = (time.perf_counter() - t1, t1 - t0)
