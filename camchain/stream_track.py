"""Tracking for the streaming localiser (`camchain.streaming.Localiser`, ``tracking=True``):
after a full snapshot, each camera's LEDs are predicted from the smoother's estimate and
found again near their prediction, instead of running the batch localiser every epoch.

Per camera frame (or bus message) of a new epoch:

1. *predict* every LED the camera measured last: its last pixel moved on by the
   predicted motion, ẑ = z_prev + h(X̂(t)) − h(X̂(t_prev)), both projections from the
   last epoch's estimate with each node moved at its velocity, X̂(t) = X·Exp(ξ·(t − t_k))
   (the estimate's own error about this view cancels); its covariance is the motion
   model's σ over t − t_prev (`MotionModel.sigmas` × `PREDICTION_INFLATION`, nodes
   independent) pushed through the projection, Σ = H·diag(S_node, S_cam)·Hᵀ (first
   order: the LEDs of one node move together);
2. *detect* only in windows round the predictions (`detect_in_windows`: the detector's
   own per-window steps, with the camera's noise model from its last full-frame
   detection), or take the bus message's blobs;
3. *associate* per node (`associate`): each LED's candidates are the blobs of its colour
   inside its own gate (χ², 2 dof), and the node takes the assignment of distinct blobs
   with the least joint d² if it passes the joint gate and no rival comes close; an LED
   with no blob is dropped; a node ahead the camera did not see, and the snapshot did not
   refuse, joins if all three of its LEDs are found where the estimate puts them.

A span the last snapshot placed from the yellow sheath (no LEDs ahead) is held by the
motion model and the bend prior in a tracked epoch: fitting the sheath again takes
about 1 s a frame (`camchain.vision.sheath.fit_sheath`), the snapshot's own cost.

An ambiguous node, a node lost (none of its LEDs found), or
the periodic check (``check_epochs``) makes the epoch a full snapshot again: tracking
never guesses. Ground truth is never used.
"""

from __future__ import annotations

import itertools
import logging
import time
from dataclasses import dataclass, field

import cv2
import gtsam
import numpy as np

from camchain import constants
from camchain.camera import CameraModel
from camchain.graph.bundle import LedObservation
from camchain.graph.stream_factors import MotionModel, mount_key, offset_key
from camchain.spec import ChainSpec
from camchain.stream_data import EpochInput
from camchain.vision import detect
from camchain.vision.detect import DetectorConfig, FrameDetections, LedBlob

log = logging.getLogger(__name__)

#: A blob is a candidate for its LED if d² < this (χ², 2 dof, 99.9 %).
GATE_CHI2 = 13.8
#: A node's assignment is accepted if its joint d² is under this (χ², 2m dof, 99.9 %,
#: for m = 1, 2, 3 LEDs) ...
JOINT_GATE_CHI2 = {1: 13.8, 2: 18.5, 3: 22.5}
#: ... and the next best's is at least this much larger (a likelihood ratio of e^4.5).
AMBIGUITY_MARGIN = 9.0
#: The prediction's σ is the motion model's over the time between the two captures, times
#: this: the model's σ is the largest speed, and the velocity is known (on the dynamic
#: scenario, seed 1, the right assignment's joint d² was mostly < 1 at 1.0).
PREDICTION_INFLATION = 0.5
#: σ in quadrature with each blob's own, px: what the detector's σ does not hold (a blob
#: biased by a neighbour or the sheath, the render's own sampling).
PIXEL_FLOOR_PX = 0.3
#: A node a camera did not see in the last epoch is looked for (``ACQUIRE``) where the
#: estimate puts it, its LEDs shifted together by this σ (px: the camera's mount, lens and
#: the node's error, which a tracked LED's last pixel cancels), each by ACQUIRE_PIXEL_PX.
ACQUIRE = True
ACQUIRE_SHIFT_PX = 4.0
ACQUIRE_PIXEL_PX = 0.5
#: A gate's half-side is at least this (px); a window adds the detector's context.
MIN_GATE_PX = 2.0


@dataclass
class TrackState:
    """What tracking carries from epoch to epoch: per camera the pixel of each LED
    (node, LED index) it measured last and when it captured it, and its detector noise
    model (σ_read, gain) from its last full-frame detection; the bend prior's σ of the
    last snapshot; epochs since the last snapshot."""

    pixels: dict[int, dict[tuple[int, int], tuple[np.ndarray, float]]] = field(default_factory=dict)
    capture_s: dict[int, float] = field(default_factory=dict)
    noise: dict[int, tuple[float, float]] = field(default_factory=dict)
    bend_sigma_rad: float | None = None
    since_snapshot: int = 0
    refused: set[tuple[int, int]] = field(default_factory=set)  # (camera, node) the snapshot saw and did not keep

    def after_snapshot(self, epoch_input: EpochInput) -> None:
        """Start again from a snapshot's LED pixels (its sheath-only links are not
        tracked: a tracked epoch has none, those spans held by the motion model)."""
        self.pixels = {}
        self._measured(epoch_input)
        self.bend_sigma_rad = epoch_input.bend_sigma_rad
        self.since_snapshot = 0
        snap = epoch_input.snapshot
        if snap is not None:
            self.noise.update({cam: (d.noise_dn, d.shot_gain_dn) for cam, d in snap.detections.items()})
            kept = {(o.cam_id, o.node_id) for o in epoch_input.led_observations}
            self.refused = {(r.from_id, r.to_id) for r in snap.links if r.candidates or r.leds_detected} - kept

    def after_tracking(self, epoch_input: EpochInput) -> None:
        """Each tracked camera's pixels (all it had: none was lost) and capture time; a
        camera without a frame this epoch keeps its own for the next."""
        self._measured(epoch_input)
        self.since_snapshot += 1

    def _measured(self, epoch_input: EpochInput) -> None:
        fresh: dict[int, dict[tuple[int, int], tuple[np.ndarray, float]]] = {}
        for o in epoch_input.led_observations:
            fresh.setdefault(o.cam_id, {})[(o.node_id, o.led_index)] = (np.asarray(o.uv_px, dtype=float), o.sigma_px)
        self.pixels.update(fresh)
        self.capture_s.update({cam: epoch_input.capture_times_s.get(cam, epoch_input.time_s) for cam in fresh})


def predict_pixels(camera: CameraModel, world_from_cam: np.ndarray, world_from_node: np.ndarray,
                   led_in_node: np.ndarray, cam_node_from_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predicted pixels (N, 2) of N LEDs and their Jacobians (N, 2, 12) with respect to
    a perturbation (ω, v) of the LED's node (first six) and of the camera's node (last
    six), each in its own frame.

    world_from_cam : (4, 4) the camera's predicted pose; world_from_node : (N, 4, 4)
    each LED's node's predicted pose; led_in_node : (N, 3) m; cam_node_from_cam : (4, 4)
    the camera's mount.

    With p = R_cwᵀ(X_n·P − t_c): a node turn ω and shift v move the LED by
    R_n(ω × P + v) in the world; a camera-node turn ω' and shift v' move a point q of its
    frame to q + q × ω' − v' (Exp(−ξ')q, first order), then R_mᵀ into the camera.
    """
    cam_from_world = np.linalg.inv(world_from_cam)
    led_world = np.einsum("nij,nj->ni", world_from_node[:, :3, :3], led_in_node) + world_from_node[:, :3, 3]
    p = led_world @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    uv = camera.project(p)
    jac = camera.project_jacobian(p)  # (N, 2, 3)
    # node: dp/dω = −R_cw R_n [P]×, dp/dv = R_cw R_n
    a_node = np.einsum("ij,njk->nik", cam_from_world[:3, :3], world_from_node[:, :3, :3])
    j_node = np.concatenate([-a_node @ _skew(led_in_node), a_node], axis=2)  # (N, 3, 6)
    # camera node: q = the point in its frame; dp/dω' = R_mᵀ[q]×, dp/dv' = −R_mᵀ
    r_m = cam_node_from_cam[:3, :3]
    q = p @ r_m.T + cam_node_from_cam[:3, 3]
    j_cam = np.concatenate([np.einsum("ij,njk->nik", r_m.T, _skew(q)), np.broadcast_to(-r_m.T, (len(p), 3, 3))], axis=2)
    return uv, jac @ np.concatenate([j_node, j_cam], axis=2)


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3) cross-product matrices [v]×."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


def associate(blobs: tuple[LedBlob, ...] | list[LedBlob], uv: np.ndarray, cov: np.ndarray, colours: list,
              groups: list[list[int]], sigma_last_px: np.ndarray) -> tuple[list[int | None], list[str]]:
    """Gated nearest neighbour, per node: predicted LEDs uv (N, 2) with their joint
    covariance cov (2N, 2N), colours (N,), ``groups`` (the LEDs of each node) and the σ
    of the last pixel each prediction starts from (N,). A candidate blob's own σ² and
    the last pixel's add to its LED's covariance. Each LED's candidates are the blobs of
    its colour inside its own gate (d² < `GATE_CHI2`): an LED with none is lost (its
    node goes on with the rest). Each node takes the assignment of distinct blobs with
    the least joint d² (its LEDs move together: the joint covariance tells a swap of two
    same-coloured LEDs from the truth) if under the χ² gate of its coordinates and
    clearly better (`AMBIGUITY_MARGIN`) than the next; an LED may be left out, at the
    cost of its own gate (`GATE_CHI2`). Returns each LED's blob index or
    None, and why each failed ("lost"; "node lost", "ambiguous", "outside the joint
    gate": the node fails)."""
    match: list[int | None] = [None] * len(uv)
    why = [""] * len(uv)
    z = np.array([b.uv_px for b in blobs], dtype=float).reshape(-1, 2)
    noise = np.array([b.sigma_px for b in blobs], dtype=float) ** 2 + PIXEL_FLOOR_PX**2
    blob_colour = [b.colour for b in blobs]
    for group in groups:
        options = {}
        for n in group:
            same = [b for b in range(len(z)) if blob_colour[b] == colours[n]]
            d = z[same] - uv[n]
            inside = [b for b, dn in zip(same, d) if dn @ np.linalg.solve(
                cov[2 * n : 2 * n + 2, 2 * n : 2 * n + 2] + np.eye(2) * (noise[b] + sigma_last_px[n] ** 2), dn) < GATE_CHI2]
            if inside:
                options[n] = inside
            else:
                why[n] = "lost"
        seen = [n for n in group if n in options]
        if not seen:
            for n in group:
                why[n] = "node lost"
            continue
        scored = []
        for choice in itertools.product(*(options[n] + [None] for n in seen)):
            taken = [(n, b) for n, b in zip(seen, choice) if b is not None]
            if not taken or len({b for _, b in taken}) < len(taken):
                continue
            rows = np.concatenate([[2 * n, 2 * n + 1] for n, _ in taken])
            var = np.repeat([sigma_last_px[n] ** 2 + noise[b] for n, b in taken], 2)
            r = np.concatenate([z[b] - uv[n] for n, b in taken])
            d2 = float(r @ np.linalg.solve(cov[np.ix_(rows, rows)] + np.diag(var), r))
            # an LED left out (its blob another's, or not there) costs its own gate
            scored.append((d2 + GATE_CHI2 * (len(seen) - len(taken)), d2 < JOINT_GATE_CHI2[len(taken)], choice))
        scored.sort(key=lambda item: item[0])
        log.debug("node LEDs %s: joint d² %s", seen, [round(v, 1) for v, _, _ in scored[:3]])
        best = next((item for item in scored if item[1]), None)
        # a rival: as likely, with some LED on another blob (leaving one out is no rival)
        failed = ("outside the joint gate" if best is None else
                  "ambiguous" if any(item[1] and item[0] < best[0] + AMBIGUITY_MARGIN and any(
                      b is not None and b != c for b, c in zip(item[2], best[2])) for item in scored) else "")
        for i, n in enumerate(seen):
            b = None if failed or best is None else best[2][i]
            match[n], why[n] = (None, failed) if failed else (b, "" if b is not None else "lost")
    claimed = [m for m in match if m is not None]
    for n, m in enumerate(match):
        if m is not None and claimed.count(m) > 1:
            match[n], why[n] = None, "ambiguous (a blob two nodes claim)"
    return match, why


def gate_windows(uv: np.ndarray, cov: np.ndarray, shape: tuple[int, int], context_px: int,
                 gate_chi2: float = GATE_CHI2) -> list[tuple[int, int, int, int]]:
    """Windows (y0, y1, x0, x1) round each prediction: its gate's bounding box
    (half-side √(χ²·Σ_ii)) grown by the detector's context, overlapping ones merged."""
    half = np.sqrt(gate_chi2 * np.maximum(np.diagonal(cov, axis1=1, axis2=2), MIN_GATE_PX**2 / gate_chi2))
    height, width = shape
    boxes = []
    for (u, v), (hu, hv) in zip(uv, half):
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        y0, y1 = int(max(np.floor(v - hv) - context_px, 0)), int(min(np.ceil(v + hv) + context_px + 1, height))
        x0, x1 = int(max(np.floor(u - hu) - context_px, 0)), int(min(np.ceil(u + hu) + context_px + 1, width))
        if y1 > y0 and x1 > x0:
            boxes.append([y0, y1, x0, x1])
    merged = True
    while merged:  # union overlapping boxes until none overlap
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] < b[1] and b[0] < a[1] and a[2] < b[3] and b[2] < a[3]:
                    boxes[i] = [min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])]
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    return [tuple(b) for b in boxes]  # type: ignore[misc]


def detect_in_windows(image_rgb: np.ndarray, node_id: int, windows: list[tuple[int, int, int, int]],
                      noise: tuple[float, float], config: DetectorConfig | None = None) -> FrameDetections:
    """The LED blobs inside ``windows`` of the frame, found by the detector's own
    per-window steps (`camchain.vision.detect`) with the noise model ``noise``
    (σ_read, gain; DN) given, not fitted. A blob at least the detector's context from a
    window's border is the one whole-frame detection finds."""
    cfg = config or DetectorConfig()
    rejected = dict.fromkeys(detect.REJECTIONS, 0)
    found = []
    for y0, y1, x0, x1 in windows:
        crop = image_rgb[y0:y1, x0:x1]
        channels = tuple(cv2.extractChannel(crop, c) for c in range(3))
        brightest = cv2.max(cv2.max(channels[0], channels[1]), channels[2])
        chromas = detect._filled_chromas(channels, brightest)
        found += detect._detect_window(chromas, brightest, crop, (y0, x0), None, noise, cfg, rejected)
    found.sort(key=lambda item: item[0])
    return FrameDetections(node_id, tuple(b for _, b in found), noise[0],
                           float(cfg.threshold_sigma * np.sqrt(2.0) * noise[0]), rejected, noise[1])


@dataclass
class TrackedCamera:
    """One camera's tracked LED pixels, or why it could not be tracked."""

    observations: list[LedObservation]
    problem: str = ""
    timings_s: dict[str, float] = field(default_factory=dict)


def track_camera(chain: ChainSpec, cam: int, last: dict[tuple[int, int], tuple[np.ndarray, float]], last_capture_s: float,
                 capture_s: float, last_epoch_s: float, poses: dict[int, np.ndarray], twists: dict[int, np.ndarray],
                 values: gtsam.Values, motion: MotionModel, *, image_rgb: np.ndarray | None = None,
                 camera: CameraModel | None = None, blobs: FrameDetections | None = None,
                 noise: tuple[float, float] | None = None, detector: DetectorConfig | None = None,
                 refused: set[tuple[int, int]] | frozenset = frozenset()) -> TrackedCamera:
    """Camera ``cam``'s pixels of the LEDs it measured last (``last``: (node, LED index)
    -> (pixel, its σ), captured at ``last_capture_s``) in its frame captured at ``capture_s``
    (``image_rgb``, detected near the predictions with ``noise``) or its bus message's
    ``blobs``; and of each node ahead it did not see, if all its LEDs are found
    (`ACQUIRE_SHIFT_PX`) and the last snapshot did not refuse that view (``refused``:
    (camera, node) it saw and did not keep). ``poses``/``twists``: the last epoch's node poses and
    velocities (`Localiser`); ``values``: the smoother's estimate (mounts M, offsets P).

    A tracked LED's prediction is its last pixel moved on by the predicted motion,
    ẑ = z_prev + h(X̂(t)) − h(X̂(t_prev)), both projections from the same estimate (each
    node at its velocity): what the estimate gets wrong about this camera's view (its
    mount, its lens, its own bias) cancels, only the motion is predicted."""
    t0 = time.perf_counter()
    camera = camera or chain.camera
    order = sorted(last)
    seen = {n for n, _ in order}
    if cam not in poses or any(n not in poses for n in seen):
        return TrackedCamera([], "a tracked node was never placed")
    ahead = [n for n in range(cam + 1, min(cam + constants.VIEWS_AHEAD + 1, chain.node_count))
             if ACQUIRE and n in poses and n not in seen and (cam, n) not in refused]
    fresh = [(n, k) for n in ahead for k in range(3)]
    uv, cov = _prediction(chain, cam, order, fresh, last, capture_s - last_epoch_s, last_capture_s - last_epoch_s,
                          poses, twists, values, motion, camera)
    in_view = camera.in_image(uv, 1.0)
    fresh = [m for i, m in enumerate(fresh) if all(in_view[len(order) + 3 * (i // 3) : len(order) + 3 * (i // 3) + 3])]
    keep = list(range(len(order))) + [len(order) + ahead.index(n) * 3 + k for n, k in fresh]
    uv, cov = uv[keep], cov[np.ix_(np.repeat(keep, 2) * 2 + np.tile([0, 1], len(keep)),
                                   np.repeat(keep, 2) * 2 + np.tile([0, 1], len(keep)))]
    leds = order + fresh
    sigma_last = np.array([np.hypot(last[m][1], PIXEL_FLOOR_PX) for m in order] + [ACQUIRE_PIXEL_PX] * len(fresh))
    t1 = time.perf_counter()
    if blobs is None:
        if image_rgb is None or noise is None:
            return TrackedCamera([], "no image or noise model")
        # each gate with both pixels' σ² in (the new blob's taken as the last one's)
        marginal = np.array([cov[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] for i in range(len(leds))])
        windows = gate_windows(uv, marginal + 2.0 * sigma_last[:, None, None] ** 2 * np.eye(2), image_rgb.shape[:2],
                               detect._context_px(detector or DetectorConfig()))
        blobs = detect_in_windows(image_rgb, cam, windows, noise, detector)
    t2 = time.perf_counter()
    colours = [chain.nodes[n].led_colours[k] for n, k in leds]
    groups = [[i for i, m in enumerate(order) if m[0] == n] for n in sorted(seen)]
    match, why = associate(blobs.blobs, uv, cov, colours, groups, sigma_last)
    bad = [f"node {n} LED {k}: {w}" for (n, k), w in zip(order, why) if w and w != "lost"]
    if bad:
        return TrackedCamera([], f"camera {cam}: " + ", ".join(bad))
    # acquisition: the blobs no tracked LED took; a node only with all three LEDs
    free = [b for b in range(len(blobs.blobs)) if b not in match]
    groups = [[i for i, m in enumerate(leds) if m[0] == n and i >= len(order)] for n in ahead]
    found, _ = associate([blobs.blobs[b] for b in free], uv, cov, colours, [g for g in groups if g], sigma_last)
    for group in groups:
        if group and all(found[i] is not None for i in group):
            match[group[0] : group[-1] + 1] = [free[found[i]] for i in group]  # type: ignore[index]
    timings = {"predict": t1 - t0, "detect": t2 - t1, "associate": time.perf_counter() - t2}
    obs = [LedObservation(cam, n, k, np.asarray(blobs.blobs[m].uv_px, dtype=float), float(blobs.blobs[m].sigma_px))
           for (n, k), m in zip(leds, match) if m is not None]
    return TrackedCamera(obs, "", timings)


def _prediction(chain: ChainSpec, cam: int, order: list[tuple[int, int]], fresh: list[tuple[int, int]],
                last: dict[tuple[int, int], tuple[np.ndarray, float]], dt_now: float, dt_then: float,
                poses: dict[int, np.ndarray], twists: dict[int, np.ndarray], values: gtsam.Values,
                motion: MotionModel, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Predicted pixels (N, 2) and their joint covariance (2N, 2N) of the tracked LEDs
    ``order`` (from their last pixels) and the ``fresh`` ones (straight from the
    estimate, with a shift of `ACQUIRE_SHIFT_PX` common to each node's LEDs).

    Σ = H·diag(S_node, S_cam)·Hᵀ, the motion model's σ over the time between the two
    captures (`PREDICTION_INFLATION`), the nodes independent: LEDs of one node share its
    perturbation, every LED the camera's."""
    leds = order + fresh
    nodes = sorted({n for n, _ in leds})
    mount = _static_pose(values, mount_key(cam), chain.nodes[cam].node_from_cam)
    led_in_node = np.array([_static_point(values, offset_key(n, k), chain.nodes[n].led_positions_in_node[k])
                            for n, k in leds])
    projected = []
    for dt in (dt_now, dt_then):
        moved = {n: _moved(poses[n], twists.get(n), dt) for n in [cam, *nodes]}
        projected.append(predict_pixels(camera, moved[cam] @ mount, np.array([moved[n] for n, _ in leds]),
                                        led_in_node, mount))
    (uv, jac), (uv_then, _) = projected
    if order:
        uv[: len(order)] += np.array([last[m][0] for m in order]) - uv_then[: len(order)]
    sigma = motion.sigmas(dt_now - dt_then) * PREDICTION_INFLATION
    node_of = np.repeat([n for n, _ in leds], 2)
    same_node = node_of[:, None] == node_of[None, :]
    jn, jc = jac[:, :, :6].reshape(-1, 6), jac[:, :, 6:].reshape(-1, 6)
    cov = ((jn * sigma**2) @ jn.T) * same_node + (jc * sigma**2) @ jc.T
    is_fresh = np.repeat(np.arange(len(leds)) >= len(order), 2)
    same_axis = (np.arange(2 * len(leds))[:, None] % 2) == (np.arange(2 * len(leds))[None, :] % 2)
    cov += ACQUIRE_SHIFT_PX**2 * (same_node & same_axis & is_fresh[:, None] & is_fresh[None, :])
    return uv, cov


def _moved(pose: np.ndarray, twist: np.ndarray | None, dt_s: float) -> np.ndarray:
    """X·Exp(ξ·Δt): the constant-velocity step (none without a velocity)."""
    if twist is None or abs(dt_s) < 1e-9:
        return pose
    return pose @ gtsam.Pose3.Expmap(np.asarray(twist, dtype=float) * dt_s).matrix()


def _static_pose(values: gtsam.Values, key: int, nominal: np.ndarray) -> np.ndarray:
    return values.atPose3(key).matrix() if values.exists(key) else np.asarray(nominal, dtype=float)


def _static_point(values: gtsam.Values, key: int, nominal: np.ndarray) -> np.ndarray:
    return np.asarray(values.atPoint3(key), dtype=float) if values.exists(key) else np.asarray(nominal, dtype=float)


def predicted_poses(poses: dict[int, np.ndarray], twists: dict[int, np.ndarray], dt_s: float) -> dict[int, np.ndarray]:
    """Every node's pose ``dt_s`` after the last epoch (the new epoch's start values)."""
    return {n: _moved(p, twists.get(n), dt_s) for n, p in poses.items()}


def track_epoch(chain: ChainSpec, state: TrackState, images: dict[int, tuple[np.ndarray, CameraModel]],
                detections: dict[int, FrameDetections], time_s: float, capture_times_s: dict[int, float],
                last_epoch_s: float, poses: dict[int, np.ndarray], twists: dict[int, np.ndarray],
                values: gtsam.Values, motion: MotionModel,
                detector: DetectorConfig | None = None) -> tuple[EpochInput | None, str, dict[str, float]]:
    """The epoch's input from tracking every camera that sent a frame (``images``:
    camera -> (image, camera model)) or a bus message (``detections``), or (None, why)
    when any camera's tracks are lost or ambiguous. The start values are the last
    epoch's poses moved on to ``time_s`` (`predicted_poses`)."""
    observations: list[LedObservation] = []
    timings = {"predict": 0.0, "detect": 0.0, "associate": 0.0}
    for cam in sorted(set(images) | set(detections)):
        last = state.pixels.get(cam)
        if not last:
            continue  # nothing to track: what it might see waits for the next snapshot
        image, camera = images.get(cam, (None, None))
        one = track_camera(chain, cam, last, state.capture_s[cam], capture_times_s.get(cam, time_s), last_epoch_s,
                           poses, twists, values, motion, image_rgb=image, camera=camera, blobs=detections.get(cam),
                           noise=state.noise.get(cam), detector=detector, refused=state.refused)
        for name, value in one.timings_s.items():
            timings[name] += value
        if one.problem:
            return None, one.problem, timings
        observations += one.observations
    start = predicted_poses(poses, twists, time_s - last_epoch_s)
    return (EpochInput(time_s, start, observations, [], state.bend_sigma_rad, None, dict(capture_times_s)),
            "", timings)


__all__ = ["GATE_CHI2", "TrackState", "TrackedCamera", "associate", "detect_in_windows", "gate_windows",
           "predict_pixels", "predicted_poses", "track_camera", "track_epoch"]
