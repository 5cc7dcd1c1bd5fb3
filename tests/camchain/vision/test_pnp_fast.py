"""The fast P3P path's rules (`camchain.vision.pnp_fast`): Grunert's quartic holds every
P3P root, the roots noise made complex are still recovered from it, as often as by the
jittered solves it replaces, and the tight bend gate it skips where a triple has one
plausible root ranks as the gate on every root would. (Its choices against the
per-candidate reference: `test_pnp_batch`.)"""

from __future__ import annotations

import numpy as np

from camchain.camera import rpi_v2_camera
from camchain.geometry import make_pose, rotation_angle_rad, rotation_from_rotvec, transform_points
from camchain.spec import default_led_positions
from camchain.vision.p3p_quartic import bearings, grunert_quartics, poses_from_ratios, quartic_roots
from camchain.vision.pnp import near_double_roots, p3p_solutions
from camchain.vision.pnp_batch import beyond_tight_gate
from camchain.vision.pnp_fast import ranked_roots, recovered_roots

from test_pnp_batch import random_views  # the chosen poses: test_pnp_batch

CAM = rpi_v2_camera()
LEDS = default_led_positions()
# cam_from_node rotation of a face-on view: node x (the tether, LEDs facing −x) along the optical axis.
FACE_ON = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def test_the_quartic_holds_every_p3p_root_and_gives_back_its_pose():
    poses = random_views(np.random.default_rng(7), 100)
    leds = np.repeat(LEDS[None], len(poses), axis=0)
    pixels = np.array([CAM.project(transform_points(p, LEDS)) for p in poses])
    rays = bearings(pixels, CAM)
    roots = quartic_roots(grunert_quartics(rays, leds))
    checked = 0
    for k, pose in enumerate(poses):
        points = transform_points(pose, LEDS)
        v = np.linalg.norm(points[2]) / np.linalg.norm(points[0])  # s₃/s₁ of the truth
        nearest = roots[k][np.argmin(np.abs(roots[k] - v))]
        if abs(nearest.imag) > 1e-6:
            continue  # the truth sits on a double root: the eigenvalues split it (seeded below)
        assert abs(nearest.real - v) < 1e-5 * v
        rebuilt = poses_from_ratios(rays[k:k + 1], leds[k:k + 1], np.array([v]))[0]
        np.testing.assert_allclose(rebuilt, pose, atol=1e-7)
        checked += 1
    assert checked > 90


def _best_errors_deg(trials: int, seed: int) -> dict[str, np.ndarray]:
    """Per noisy near face-on view (0.5–1.2 m, 0–6° tilt, 0.05–0.12 px), the rotation
    error of the root nearest the truth: P3P's real roots alone, with the jittered
    recovery, with the quartic's."""
    rng = np.random.default_rng(seed)
    errors: dict[str, list[float]] = {"real": [], "jittered": [], "quartic": []}
    for _ in range(trials):
        tilt, heading = np.deg2rad(rng.uniform(0.0, 6.0)), rng.uniform(0.0, 2.0 * np.pi)
        truth = make_pose(FACE_ON @ rotation_from_rotvec([0.0, tilt * np.cos(heading), tilt * np.sin(heading)]),
                          [rng.normal(0.0, 0.1), rng.normal(0.0, 0.1), rng.uniform(0.5, 1.2)])
        sigma = np.full(3, rng.uniform(0.05, 0.12))
        uv = CAM.project(transform_points(truth, LEDS)) + rng.normal(0.0, sigma[0], (3, 2))
        real = p3p_solutions(LEDS, uv, CAM)
        found = np.array(real).reshape(-1, 4, 4)
        sets = {"real": real, "jittered": real + near_double_roots(LEDS, uv, CAM, sigma, real),
                "quartic": real + list(recovered_roots(LEDS[None], uv[None], sigma[None], CAM, found, np.zeros(len(found), int), np.zeros(1, int))[0])}
        for name, roots in sets.items():
            errors[name].append(min((rotation_angle_rad(truth[:3, :3].T @ r[:3, :3]) for r in roots), default=np.pi))
    return {name: np.rad2deg(e) for name, e in errors.items()}


def test_roots_noise_made_complex_are_recovered_from_the_quartic():
    errors = _best_errors_deg(300, seed=11)
    lost = errors["real"] > 2.0
    assert lost.sum() > 100  # the case recovery exists for: noise hid the truth's root
    for limit in (2.0, 5.0):
        # at least as often within the limit as with the jittered solves (measured over
        # 600 views: > 2°: real roots 60.0 %, jittered 59.7 %, quartic 58.7 %)
        assert np.mean(errors["quartic"] <= limit) >= np.mean(errors["jittered"] <= limit) - 0.01
    assert np.any(errors["quartic"][lost] < 1.0)  # a lost root brought back, not only kept


def test_the_tight_gate_is_skipped_only_where_it_cannot_change_the_ranking():
    # ranked_roots computes the tight bend gate (a covariance per root) only for triples
    # with two plausible roots or more; against the gate on every plausible root.
    rng = np.random.default_rng(12)
    poses = random_views(rng, 300)
    leds = np.repeat(LEDS[None], len(poses), axis=0)
    sigma = rng.uniform(0.05, 0.4, (len(poses), 3))
    spans = rng.integers(1, 5, len(poses)).astype(float)
    cost = rng.uniform(0.0, 0.75, len(poses))
    ok = rng.random(len(poses)) < 0.7
    owner = np.sort(rng.integers(0, 120, len(poses)))
    rows = ranked_roots(ok, cost, poses, leds, sigma, CAM, spans, owner, 120)
    loose = beyond_tight_gate(poses, leds, sigma, CAM, cost, spans, ok)
    for c in range(120):
        mine = np.flatnonzero(owner == c)
        tight = [r for r in mine if ok[r] and not loose[r]]
        wide = [r for r in mine if ok[r] and loose[r]]
        # as solve_triplet ranks them: within the tight gate first, then beyond it
        assert rows[c] == sorted(tight, key=lambda r: cost[r]) + sorted(wide, key=lambda r: cost[r])
    assert loose[ok].any() and not loose[ok].all()  # the gate decided some
