"""The streaming localiser on synthetic LED pixels (no rendering): its factors'
Jacobians, the smoother against the batch solution of its own graph, honest σ, a
missing and a late frame, and self-calibration of a known mount error."""

from __future__ import annotations

from dataclasses import replace

import gtsam
import numpy as np
import pytest

from camchain import ChainSpec
from camchain.errors import ConfigError
from camchain.geometry import invert_pose, make_pose, rotation_from_rotvec, transform_points
from camchain.graph.bundle import LedObservation
from camchain.graph.solve import Link
from camchain.spec import DEFAULT_DESIGN
from camchain.graph.stream_factors import (
    MotionModel, bend_key, bend_tie, camera_key, led_key, moved_led_tie, seen_led_key, led_tie, motion_factor, mount_key, mount_tie, offset_key, pose_key,
)
from camchain.stream_converge import window_graph
from camchain.stream_data import EpochInput
from camchain.streaming import Localiser

PIXEL_SIGMA = 0.1
PERIOD_S = 0.1
MOUNT_SIGMA = np.deg2rad(0.5)


def chain(mount_sigma_rad: float = 0.0, design: str = DEFAULT_DESIGN) -> ChainSpec:
    spec = ChainSpec(length_m=5.0, design=design)  # nodes 0..5, 1 m apart
    return replace(spec, nodes=tuple(replace(n, mount_sigma_rad=mount_sigma_rad) for n in spec.nodes))


def true_poses(spec: ChainSpec, time_s: float) -> dict[int, np.ndarray]:
    """A chain of even bends whose curvature changes slowly along it and over time (it
    sways, so a mount error is seen from changing shapes): each span turns the tangent
    by θᵢ and its chord runs at θᵢ/2, as the smooth-bend prior assumes."""
    poses = {0: spec.world_from_base}
    for i in range(1, spec.node_count):
        turn = np.array([0.0, 0.08 * np.cos(0.25 * time_s + 0.05 * i), 0.08 * np.sin(0.2 * time_s + 0.04 * i)])
        chord = poses[i - 1][:3, :3] @ rotation_from_rotvec(turn / 2) @ np.array([1.0, 0.0, 0.0])
        poses[i] = make_pose(poses[i - 1][:3, :3] @ rotation_from_rotvec(turn), poses[i - 1][:3, 3] + chord)
    return poses


def pixels(spec: ChainSpec, poses, rng, cameras=None, mount_error=None, lenses=None) -> list[LedObservation]:
    """Every LED of the next four nodes, projected through the true camera (``lenses``:
    node id -> its own camera model), with noise."""
    out = []
    for cam in cameras if cameras is not None else range(spec.node_count - 1):
        mount = spec.nodes[cam].node_from_cam @ (mount_error or {}).get(cam, np.eye(4))
        cam_from_world = invert_pose(poses[cam] @ mount)
        for node in range(cam + 1, min(cam + 5, spec.node_count)):
            leds = transform_points(cam_from_world, transform_points(poses[node], spec.nodes[node].led_positions_in_node))
            uv = (lenses or {}).get(cam, spec.camera).project(leds) + rng.normal(0.0, PIXEL_SIGMA, (3, 2))
            out += [LedObservation(cam, node, k, uv[k], PIXEL_SIGMA) for k in range(3)]
    return out


def start_near(poses, rng, sigma=0.01):
    return {n: p @ make_pose(rotation_from_rotvec(rng.normal(0, sigma, 3)), rng.normal(0, sigma, 3))
            for n, p in poses.items()}


def run(spec, epochs, seed=0, mount_error=None, cameras_at=None, lenses=None, options=None):
    rng = np.random.default_rng(seed)
    loc = Localiser(spec, **(options or {}))
    for k in range(epochs):
        poses = true_poses(spec, k * PERIOD_S)
        cameras = cameras_at(k) if cameras_at else None
        loc.add_epoch(EpochInput(k * PERIOD_S, start_near(poses, rng),
                                 pixels(spec, poses, rng, cameras, mount_error, lenses)))
    return loc


def _numerical_jacobian_check(factor, values, keys):
    linear = factor.linearize(values)
    jac, _ = linear.jacobian()
    base = factor.whitenedError(values)
    eps, col = 1e-7, 0
    numeric = np.zeros_like(jac)
    for key in keys:
        is_pose = gtsam.Symbol(key).chr() in (ord("x"), ord("c"), ord("m"))
        for d in range(6 if is_pose else 3):
            delta = np.zeros(6 if is_pose else 3)
            delta[d] = eps
            moved = gtsam.Values()
            for other in keys:
                if gtsam.Symbol(other).chr() in (ord("x"), ord("c"), ord("m")):
                    pose = values.atPose3(other)
                    moved.insert(other, pose.retract(delta) if other == key else pose)
                else:
                    moved.insertPoint3(other, values.atPoint3(other) + (delta if other == key else 0.0))
            numeric[:, col] = (factor.whitenedError(moved) - base) / eps
            col += 1
    # gtsam's linearisation is −J·δ = e convention-free here: compare magnitudes and signs
    np.testing.assert_allclose(jac, numeric, atol=2e-3 * np.abs(jac).max(), rtol=1e-3)


def _pose(seed):
    rng = np.random.default_rng(seed)
    return gtsam.Pose3(gtsam.Rot3.Rodrigues(*rng.normal(0, 0.5, 3)), rng.normal(0, 1.0, 3))


def test_the_motion_and_tie_factors_jacobians_match_numerical_derivatives():
    values = gtsam.Values()
    values.insert(pose_key(0, 1), _pose(1))
    values.insert(pose_key(1, 1), _pose(2))
    _numerical_jacobian_check(motion_factor(pose_key(0, 1), pose_key(1, 1), 0.1, MotionModel()), values,
                              [pose_key(0, 1), pose_key(1, 1)])
    values.insert(mount_key(1), _pose(3))
    values.insert(camera_key(1, 1), _pose(4))
    _numerical_jacobian_check(mount_tie(1, 1), values, [pose_key(1, 1), mount_key(1), camera_key(1, 1)])
    step = gtsam.Pose3.Expmap(np.array([0.02, -0.01, 0.03, 0.01, 0.002, -0.004]))
    _numerical_jacobian_check(mount_tie(1, 1, step), values, [pose_key(1, 1), mount_key(1), camera_key(1, 1)])
    values.insert(pose_key(1, 2), _pose(5))
    values.insertPoint3(bend_key(1, 1), np.array([0.01, -0.02, 0.005]))
    _numerical_jacobian_check(bend_tie(1, 1, 2), values, [pose_key(1, 1), pose_key(1, 2), bend_key(1, 1)])
    values.insertPoint3(offset_key(1, 2), np.array([0.01, 0.02, -0.03]))
    values.insertPoint3(led_key(1, 1, 2), np.array([0.5, -0.2, 1.0]))
    _numerical_jacobian_check(led_tie(1, 1, 2), values, [offset_key(1, 2), pose_key(1, 1), led_key(1, 1, 2)])
    values.insertPoint3(seen_led_key(1, 0, 1, 2), np.array([0.4, -0.1, 1.1]))
    _numerical_jacobian_check(moved_led_tie(1, 0, 1, 2, step), values, [pose_key(1, 1), offset_key(1, 2),
                                                                        seen_led_key(1, 0, 1, 2)])
    # and it ties what it says: zero where L = X·P
    x, p = values.atPose3(pose_key(1, 1)), values.atPoint3(offset_key(1, 2))
    tied = gtsam.Values(values)
    tied.erase(led_key(1, 1, 2))
    tied.insertPoint3(led_key(1, 1, 2), x.transformFrom(p))
    assert np.allclose(led_tie(1, 1, 2).unwhitenedError(tied), 0.0, atol=1e-12)


def test_the_motion_model_grows_with_the_time_between_epochs():
    model = MotionModel()
    assert np.allclose(model.sigmas(1.0), 10 * model.sigmas(0.1))
    assert np.all(model.sigmas(0.0) > 0)  # floored: never a singular factor


def test_the_smoother_agrees_with_the_batch_solution_of_its_own_graph_and_is_honest():
    spec = chain()
    loc = run(spec, epochs=5)
    graph, values = loc._isam.getFactors(), loc._isam.calculateEstimate()
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-12)
    batch = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    nees = []
    for epoch in range(5):
        est = loc.estimate(epoch)
        truth = true_poses(spec, epoch * PERIOD_S)
        for node, pose in est.world_from_node.items():
            # iSAM2 relinearises only what moved more than its threshold: within 0.1 σ of the optimum
            sigma = np.sqrt(np.diag(est.position_cov_world(node)))
            assert np.all(np.abs(pose[:3, 3] - batch.atPose3(pose_key(epoch, node)).translation()) < 0.1 * sigma)
            if node:
                err = truth[node][:3, 3] - pose[:3, 3]
                nees.append(err @ np.linalg.solve(est.position_cov_world(node), err))
    # 25 correlated 3-dof samples; this shape bends more evenly and moves more slowly than
    # the bend prior and motion model allow, so the σ is honest on the pessimistic side
    # (mean 0.55-1.05 over seeds 0-7): never overconfident, never absurdly wide
    assert 0.3 < np.mean(nees) < 7.0


def test_smoothing_beats_each_epoch_on_its_own():
    spec = chain()
    rng = np.random.default_rng(7)
    epochs = 8
    stream = run(spec, epochs, seed=7)
    single_err, smooth_err = [], []
    for k in range(epochs):
        poses = true_poses(spec, k * PERIOD_S)
        alone = Localiser(spec)
        est = alone.add_epoch(EpochInput(0.0, start_near(poses, rng), pixels(spec, poses, rng)))
        single_err.append(np.linalg.norm(est.world_from_node[5][:3, 3] - poses[5][:3, 3]))
        smooth_err.append(np.linalg.norm(stream.estimate(k).world_from_node[5][:3, 3] - poses[5][:3, 3]))
        assert stream.estimate(k).position_cov_world(5).trace() < est.position_cov_world(5).trace()
    assert np.sqrt(np.mean(np.square(smooth_err))) < np.sqrt(np.mean(np.square(single_err)))


def test_a_missing_frame_and_a_late_one():
    spec = chain()
    rng = np.random.default_rng(3)
    loc = Localiser(spec)
    for k, cameras in enumerate([None, [0, 1, 3, 4], None]):  # epoch 1: camera 2 sends nothing
        poses = true_poses(spec, k * PERIOD_S)
        est = loc.add_epoch(EpochInput(k * PERIOD_S, start_near(poses, rng), pixels(spec, poses, rng, cameras)))
        assert set(est.world_from_node) == set(range(spec.node_count))
    before = loc.estimate(1).covariance[3][3:, 3:].trace()
    # camera 2's frame of t = 0.1 arrives late: it joins epoch 1 and tightens node 3 there
    poses = true_poses(spec, PERIOD_S)
    late = pixels(spec, poses, rng, cameras=[2])
    links = [Link(2, j, invert_pose(poses[2]) @ poses[j], np.eye(6) * 1e-4) for j in (3, 4, 5)]
    wrong = Link(2, 4, links[1].node_i_from_node_j @ make_pose(np.eye(3), [0.0, 0.6, 0.0]), links[1].covariance)
    assert loc.add_late(0.11, late, [links[0], wrong, links[2]]) == 2  # the wrong one is gated out
    assert loc.rejected == [(1, 2, 4)]
    assert loc.estimate(1).covariance[3][3:, 3:].trace() < before
    with pytest.raises(ConfigError, match="before the last epoch"):
        loc.add_epoch(EpochInput(0.15, {}, []))


#: The static calibration in the smoother (today's), on its own loop (a block solve every
#: 4 epochs, `camchain.stream_calib`), and that with the real-time schedule.
CALIBRATION_PATHS = pytest.mark.parametrize("options", [
    {}, {"calibrate_every": 4},
    {"calibrate_every": 4, "relinearize_skip": 10, "marginalise_every": 10, "smoothed_covariances": False}],
    ids=["in the smoother", "own loop", "own loop, real time"])


@CALIBRATION_PATHS
def test_self_calibration_recovers_a_known_mount_error(options):
    spec = chain(MOUNT_SIGMA)
    error = make_pose(rotation_from_rotvec([0.0, 0.006, -0.008]), [0.0, 0.0, 0.0])  # 0.57°, within 1.2 σ
    loc = run(spec, epochs=12, seed=11, mount_error={2: error}, options=options)
    mount, cov = loc.calibration()[2]
    nominal = spec.nodes[2].node_from_cam
    found = invert_pose(nominal) @ mount
    est_rotvec = _rotvec(found[:3, :3])
    true_rotvec = _rotvec(error[:3, :3])
    sigma = np.sqrt(np.diag(cov)[:3])
    assert np.all(np.abs(est_rotvec - true_rotvec) < 3 * sigma + 1e-4), (est_rotvec, true_rotvec, sigma)
    assert np.linalg.norm(est_rotvec - true_rotvec) < 0.5 * np.linalg.norm(true_rotvec)
    assert np.all(sigma < MOUNT_SIGMA)


def _rotvec(rotation):
    return np.asarray(gtsam.Rot3.Logmap(gtsam.Rot3(rotation)), dtype=float)


@CALIBRATION_PATHS
def test_self_calibration_estimates_a_cameras_focal_length(options):
    spec = chain(MOUNT_SIGMA)
    spec = replace(spec, nodes=tuple(replace(n, focal_sigma_frac=0.01, principal_sigma_px=1.0) for n in spec.nodes))
    lens = replace(spec.camera, fx=spec.camera.fx * 1.012, fy=spec.camera.fy * 1.012)  # 1.2 σ long
    loc = run(spec, epochs=12, seed=13, lenses={1: lens}, options=options)
    found, sigma = loc.intrinsics()[1]
    assert sigma[0] < 0.01 * spec.camera.fx  # the data say more than the prior
    assert abs(found[0] - lens.fx) < 3 * sigma[0] and abs(found[0] - lens.fx) < 0.5 * abs(lens.fx - spec.camera.fx)
    others = loc.intrinsics()[3][0]  # a camera as specified stays near its model
    assert abs(others[0] - spec.camera.fx) < 0.5 * abs(lens.fx - spec.camera.fx)


def test_each_cameras_capture_time_is_used():
    """Free-running cameras capture up to ±50 ms off the epoch while the chain sways fast
    (8× the other tests: the far node moves 2 m/s): told their capture times, the
    smoother moves each camera's view on by the nodes' velocity and its σ becomes honest;
    not told, it is overconfident (a wrong sign would be far worse than either). The
    error itself does not improve here: the velocity comes from the estimates of the
    last epochs, whose noise at this speed costs as much as it saves."""
    spec = chain(design="ring28")  # its bounds were set on the face-on ring
    moving = MotionModel(speed_m_s=1.0, turn_rad_s=1.0)
    phase = {cam: 0.05 * np.sin(2.0 * cam) for cam in range(spec.node_count - 1)}  # fixed per camera
    nees = {}
    for told in (False, True):
        rng = np.random.default_rng(17)
        loc = Localiser(spec, motion=moving)
        chi2 = []
        for k in range(10):
            t = k * PERIOD_S
            obs = []
            for cam, dt in phase.items():  # each camera sees the chain at its own time
                obs += pixels(spec, true_poses(spec, 8 * (t + dt)), rng, cameras=[cam])
            est = loc.add_epoch(EpochInput(t, start_near(true_poses(spec, 8 * t), rng), obs,
                                           capture_times_s={c: t + dt for c, dt in phase.items()} if told else {}))
            truth = true_poses(spec, 8 * t)
            for node in range(1, spec.node_count):
                e = truth[node][:3, 3] - est.world_from_node[node][:3, 3]
                chi2.append(e @ np.linalg.solve(est.position_cov_world(node), e))
        nees[told] = np.mean(chi2[20:])
    assert nees[False] > 7.0 and 1.0 < nees[True] < 5.0, nees


def test_a_failed_update_restarts_the_smoother_and_keeps_the_sequence():
    spec = chain()
    loc = run(spec, epochs=3, seed=19)
    before = loc.estimate(2).world_from_node[5].copy()
    class FailsOnce:  # gtsam's elimination gives up once (an ill-conditioned system)
        def __init__(self, inner):
            self.inner, self.failed = inner, False

        def update(self, *args):
            if not self.failed:
                self.failed = True
                raise RuntimeError("Indeterminate linear system detected while working near variable x300005")
            return self.inner.update(*args)

        def __getattr__(self, name):
            return getattr(self.inner, name)

    loc._isam = FailsOnce(loc._isam)
    rng = np.random.default_rng(20)
    poses = true_poses(spec, 3 * PERIOD_S)
    est = loc.add_epoch(EpochInput(3 * PERIOD_S, start_near(poses, rng), pixels(spec, poses, rng)))
    assert loc.epochs == 4 and set(est.world_from_node) == set(range(spec.node_count))
    assert np.linalg.norm(est.world_from_node[5][:3, 3] - poses[5][:3, 3]) < 0.1
    assert np.allclose(loc.estimate(2).world_from_node[5], before)  # kept as it was ...
    assert np.isnan(loc.estimate(2).covariance[5]).all()  # ... its σ no longer known
    poses = true_poses(spec, 4 * PERIOD_S)
    loc.add_epoch(EpochInput(4 * PERIOD_S, start_near(poses, rng), pixels(spec, poses, rng)))  # and it goes on
    assert np.isfinite(loc.estimate(4).covariance[5]).all()


def test_the_real_time_schedule_keeps_the_estimate_and_leaves_the_old_covariances_out():
    """Relinearising every third epoch (the one that marginalises three at once), the
    leaving epochs' marginals skipped: after a relinearising epoch (the last, 9), the
    same poses as relinearising every update, within a fraction of their σ, and every
    epoch's poses kept; holding the static calibration agrees with relinearising it at
    the per-epoch threshold."""
    spec = chain(MOUNT_SIGMA)
    runs = {}
    for name, options in (("before", {}), ("hold", {"hold_calibration": True}),
                          ("realtime", {"relinearize_skip": 3, "marginalise_every": 3, "hold_calibration": True,
                                        "smoothed_covariances": False})):
        rng = np.random.default_rng(23)
        loc = Localiser(spec, window=3, **options)
        for k in range(10):
            poses = true_poses(spec, k * PERIOD_S)
            loc.add_epoch(EpochInput(k * PERIOD_S, start_near(poses, rng), pixels(spec, poses, rng)))
        runs[name] = loc
    for k in range(10):
        ref = runs["before"].estimate(k)
        for name, within in (("hold", 0.05), ("realtime", 0.5)):  # (seen: 0.001 σ, 0.36 σ)
            est = runs[name].estimate(k)
            assert set(est.world_from_node) == set(ref.world_from_node)
            for node, pose in est.world_from_node.items():
                sigma = np.sqrt(np.diag(ref.position_cov_world(node)))
                assert np.all(np.abs(pose[:3, 3] - ref.world_from_node[node][:3, 3]) < within * sigma + 1e-9), (name, k, node)
    assert np.isnan(runs["realtime"].estimate(0).covariance[5]).all()  # left the window, not computed
    assert np.isfinite(runs["before"].estimate(0).covariance[5]).all()
    assert np.isfinite(runs["realtime"].estimate(9).covariance[5]).all()  # the latest epoch's, as ever


def test_a_real_time_schedule_leaves_the_leaving_epochs_covariances_out_unless_asked():
    from camchain import ChainSpec, Localiser

    chain = ChainSpec(length_m=3.0)
    assert Localiser(chain).smoothed_covariances
    assert not Localiser(chain, relinearize_skip=10).smoothed_covariances  # minutes each at 31 nodes
    assert Localiser(chain, relinearize_skip=10, smoothed_covariances=True).smoothed_covariances
    assert not Localiser(chain, smoothed_covariances=False).smoothed_covariances


def test_the_estimate_is_the_windows_optimum_when_gauss_newton_diverges():
    """Frame sets 2.5 s apart (the dynamic scenario's 8 over its drive), each epoch's
    start 0.1 rad off: iSAM2's Gauss–Newton steps alone left the window's error at
    351-2e4 where a trust-region solve of the same factors reaches 75-105
    (`camchain.stream_converge`). The estimate must be the window's optimum, and its σ
    that of the optimum (iSAM2 rebuilt there)."""
    spec = chain(mount_sigma_rad=MOUNT_SIGMA)
    rng = np.random.default_rng(0)
    loc = Localiser(spec)
    params = gtsam.DoglegParams()
    params.setRelativeErrorTol(1e-10)
    for k in range(4):
        poses = true_poses(spec, 2.5 * k)
        loc.add_epoch(EpochInput(2.5 * k, start_near(poses, rng, 0.1), pixels(spec, poses, rng)))
        graph = window_graph(loc._isam)
        optimum = gtsam.DoglegOptimizer(graph, loc._values, params).optimize()
        assert graph.error(loc._values) < 1.001 * graph.error(optimum)
        est = loc.estimate(k)
        sigma = np.sqrt(np.diag(est.position_cov_world(5)))
        assert np.all(np.abs(est.world_from_node[5][:3, 3] - optimum.atPose3(pose_key(k, 5)).translation()) < 0.1 * sigma)


def test_with_the_calibration_on_its_own_loop_the_smoother_holds_none_and_is_as_accurate():
    """`calibrate_every`: the smoother has no static variable (the block solve holds
    them), and after the first block solve its robot is as good as today's, honestly:
    on a 0.57° mount error, RMS over epochs 4–15 within 1.5× today's + 1 mm (seen: 4.0
    against 3.3 mm), mean NEES of the robot's position ≤ 3.5 (3 degrees of freedom; seen
    2.4, today's 0.3), and the mount within 3σ of the truth after each block."""
    spec = chain(MOUNT_SIGMA)
    error = make_pose(rotation_from_rotvec([0.0, 0.006, -0.008]), [0.0, 0.0, 0.0])
    found = {}
    for name, options in (("today", {}), ("own loop", {"calibrate_every": 4})):
        rng = np.random.default_rng(11)
        loc = Localiser(spec, **options)
        errors, nees = [], []
        for k in range(16):
            poses = true_poses(spec, k * PERIOD_S)
            est = loc.add_epoch(EpochInput(k * PERIOD_S, start_near(poses, rng),
                                           pixels(spec, poses, rng, None, {2: error})))
            err = est.world_from_node[5][:3, 3] - poses[5][:3, 3]
            errors.append(np.linalg.norm(err))
            nees.append(err @ np.linalg.solve(est.position_cov_world(5), err))
            if options and k % 4 == 3:
                assert est.timings_s["calibration"] > 0.0  # a block solve ran in this update
                mount, cov = loc.calibration()[2]
                off = _rotvec((invert_pose(spec.nodes[2].node_from_cam @ error) @ mount)[:3, :3])
                assert np.all(np.abs(off) < 3 * np.sqrt(np.diag(cov)[:3])), (k, off)
        found[name] = (np.sqrt(np.mean(np.square(errors[4:]))), np.mean(nees[4:]))
        static = [key for key in loc._isam.calculateEstimate().keys() if gtsam.Symbol(key).chr() in b"mpk"]
        assert bool(static) == (not options), name
    assert found["own loop"][0] < 1.5 * found["today"][0] + 1e-3, found
    assert found["own loop"][1] <= 3.5, found


def test_the_calibration_loop_takes_a_whole_number_of_epochs():
    spec = chain(MOUNT_SIGMA)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ConfigError, match="calibrate_every"):
            Localiser(spec, calibrate_every=bad)
    assert Localiser(spec)._held is None  # the default: the calibration in the smoother
