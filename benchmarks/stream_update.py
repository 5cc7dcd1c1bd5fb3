"""Cost of one streaming-smoother update (`camchain.Localiser.add_epoch`) on synthetic
LED pixels (no rendering, no batch snapshot): a chain bending evenly and swaying slowly,
every LED of the next four nodes projected with 0.1 px noise, the default hardware
tolerance stated (mount 0.25°, 0.5 mm; LEDs 0.5 mm). Prints the median, mean and largest
update over the epochs after the window fills (all of it, the iSAM2 updates, the robot's
marginal covariance), for each chain length and window, in the same run:

- ``today``: the default schedule, the baseline (every update relinearises whatever
  moved past 1e-4, the static calibration too, and marginalises the epoch leaving,
  keeping its smoothed covariance);
- ``hold``: the same with ``hold_calibration=True`` (the static calibration held until it
  moves 1e-3);
- ``realtime``: the real-time loop (``relinearize_skip=10, marginalise_every=10,
  hold_calibration=True, smoothed_covariances=False``: relinearise in every 10th epoch,
  the one that drops ten epochs at once, and no marginals for the epochs leaving);
- ``split``: the real-time loop with the static calibration on its own loop
  (``calibrate_every=10``: a block solve of the last ten epochs with the calibration,
  held with its covariance by the per-epoch factors in between; `camchain.stream_calib`);
- ``split1``: the same, relinearising at every update (what moved past 1e-4: without the
  static calibration that is no batch step) and without the convergence guard.

Besides the times (and, for ``split``, the block solve's: its median over the updates
that ran one, and the largest), each row gives the robot's position error (the estimate
when its epoch arrived, against the true pose: RMS over the epochs after the window
fills) and its mean NEES (3 for an honest σ).

Note the sway is the same angle per span at every length, so the far end moves faster
on a longer chain (0.8 m/s at 11 nodes, 5.6 m/s at 31) than the motion model's 0.2 m/s:
a stress test of the cost, not of accuracy.

    python3 benchmarks/stream_update.py [--lengths 10,30,120] [--windows 3,10] [--epochs 25]
        [--modes today,hold,realtime,split[,split1]] [--today-max-nodes 40] [--realtime-max-nodes 40]
    python3 benchmarks/stream_update.py --motion [--length 10] [--seed 1]

``--motion`` instead prints how far the dynamic scenario's nodes really move between
10 Hz frame sets (shared trigger, from 2 s on), against the motion model's σ per axis.

Public API only.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from camchain import ChainSpec, EpochInput, Localiser, MotionModel
from camchain.graph import LedObservation
from render import capture_schedule
from render.dynamics import run_dynamic

PIXEL_SIGMA = 0.1


def rotation_from_rotvec(w) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Rodrigues' formula (the benchmark keeps to the public API)."""
    w = np.asarray(w, dtype=float)
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / angle
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def make_pose(rotation: np.ndarray, t) -> np.ndarray:  # type: ignore[no-untyped-def]
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, t
    return pose


def invert_pose(pose: np.ndarray) -> np.ndarray:
    return make_pose(pose[:3, :3].T, -pose[:3, :3].T @ pose[:3, 3])


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ pose[:3, :3].T + pose[:3, 3]


def rotation_angle_rad(rotation: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))


def poses_at(chain: ChainSpec, time_s: float) -> dict[int, np.ndarray]:
    poses = {0: chain.world_from_base}
    for i in range(1, chain.node_count):
        turn = np.array([0.0, 0.08 * np.cos(0.25 * time_s + 0.05 * i), 0.08 * np.sin(0.2 * time_s + 0.04 * i)])
        chord = poses[i - 1][:3, :3] @ rotation_from_rotvec(turn / 2) @ np.array([1.0, 0.0, 0.0])
        poses[i] = make_pose(poses[i - 1][:3, :3] @ rotation_from_rotvec(turn), poses[i - 1][:3, 3] + chord)
    return poses


def pixels(chain: ChainSpec, poses: dict[int, np.ndarray], rng: np.random.Generator) -> list[LedObservation]:
    out = []
    for cam in range(chain.node_count - 1):
        cam_from_world = invert_pose(poses[cam] @ chain.nodes[cam].node_from_cam)
        for node in range(cam + 1, min(cam + 5, chain.node_count)):
            leds = transform_points(cam_from_world, transform_points(poses[node], chain.nodes[node].led_positions_in_node))
            uv = chain.camera.project(leds) + rng.normal(0.0, PIXEL_SIGMA, (3, 2))
            out += [LedObservation(cam, node, k, uv[k], PIXEL_SIGMA) for k in range(3)]
    return out


def motion(length_m: float, seed: int, frames: int = 20, period_s: float = 0.1) -> None:
    """The largest per-frame turn and displacement of any node, against `MotionModel`."""
    chain = ChainSpec(length_m=length_m)
    capture = capture_schedule(chain.camera_ids(), frames, period_s=period_s, rng=np.random.default_rng([seed, 17]),
                               start_s=2.0, free_running=False)
    run = run_dynamic(length_m, frames, rng=np.random.default_rng([seed, 5]), capture=capture)
    poses = [shape.node_poses(chain.arc_lengths_m) for shape in run.shapes]
    turn = max(np.degrees(rotation_angle_rad(a[n][:3, :3].T @ b[n][:3, :3])) for a, b in zip(poses, poses[1:])
               for n in range(chain.node_count))
    move = max(np.linalg.norm(b[n][:3, 3] - a[n][:3, 3]) for a, b in zip(poses, poses[1:]) for n in range(chain.node_count))
    sigma = MotionModel().sigmas(period_s)
    print(f"dynamic scenario, {length_m:g} m, seed {seed}, {1 / period_s:g} Hz: largest node turn per frame "
          f"{turn:.2f}°, displacement {move * 1e3:.1f} mm; motion model σ per axis {np.degrees(sigma[0]):.2f}°, "
          f"{sigma[3] * 1e3:.1f} mm")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--lengths", default="10,30")
    p.add_argument("--windows", default="3,10")
    p.add_argument("--epochs", type=int, default=25)
    p.add_argument("--modes", default="today,hold,realtime,split", help="which schedules (see above)")
    p.add_argument("--today-max-nodes", type=int, default=40, help="skip today's and the default schedule on longer "
                   "chains (slow)")
    p.add_argument("--realtime-max-nodes", type=int, default=40, help="skip the real-time schedule on longer chains "
                   "(at 121 nodes one update took 47 s)")
    p.add_argument("--motion", action="store_true", help="the dynamic scenario's node motion instead")
    p.add_argument("--length", type=float, default=10.0, help="with --motion")
    p.add_argument("--seed", type=int, default=1, help="with --motion")
    args = p.parse_args()
    if args.motion:
        motion(args.length, args.seed)
        return
    for length in (float(v) for v in args.lengths.split(",")):
        chain = ChainSpec(length_m=length)
        chain = dataclasses.replace(chain, nodes=tuple(dataclasses.replace(
            n, mount_sigma_rad=np.deg2rad(0.25), mount_sigma_m=5e-4, led_sigma_m=5e-4) for n in chain.nodes))
        for window in (int(v) for v in args.windows.split(",")):
            for name, options in MODES:
                if name not in args.modes.split(","):
                    continue
                limit = {"realtime": args.realtime_max_nodes, "split": None, "split1": None}.get(name, args.today_max_nodes)
                if limit is not None and chain.node_count > limit:
                    print(f"{chain.node_count:4d} nodes, window {window:2d}, {name:8s}: skipped (--{name}-max-nodes)")
                    continue
                times, errors, nees = _updates(chain, window, args.epochs, options)
                after = times[window + 2:] or times[-1:]  # once the window is full
                tail = slice(window + 2, None) if len(times) > window + 2 else slice(-1, None)
                blocks = [t for t in after if t.get("calibration", 0.0) > 0.0]
                block = f", block solve {_ms(blocks, 'calibration')} in {len(blocks)}" if blocks else ""
                print(f"{chain.node_count:4d} nodes, window {window:2d}, {name:8s}: update median / mean / max "
                      + ", ".join(f"{part} {_ms(after, part)}" for part in ("smoother", "isam2", "marginals"))
                      + f" ms{block} (first epoch, empty smoother: {times[0]['smoother'] * 1e3:5.1f} ms); robot "
                      f"RMS {np.sqrt(np.mean(np.square(errors[tail]))) * 1e3:.1f} mm, NEES "
                      f"{np.nanmean(nees[tail]):.2f}", flush=True)


#: Today's schedule (the default, the baseline), it with the calibration held, and the
#: real-time loop's.
MODES = (("today", {}), ("hold", {"hold_calibration": True}),
         ("realtime", {"relinearize_skip": 10, "marginalise_every": 10, "hold_calibration": True,
                       "smoothed_covariances": False}),
         ("split", {"relinearize_skip": 10, "marginalise_every": 10, "smoothed_covariances": False,
                    "calibrate_every": 10}),
         ("split1", {"marginalise_every": 10, "smoothed_covariances": False, "converge": False,
                     "calibrate_every": 10}))


def _updates(chain: ChainSpec, window: int, epochs: int, options: dict):  # type: ignore[no-untyped-def, type-arg]
    """Each update's timings (s: smoother = all of it, isam2, marginals, calibration)
    over ``epochs``, and the robot's position error (m) and NEES at each."""
    rng = np.random.default_rng(0)
    stream = Localiser(chain, window=window, covariances="robot", **options)
    times, errors, nees = [], [], []
    robot = chain.node_count - 1
    for k in range(epochs):
        truth = poses_at(chain, 0.1 * k)
        start = {n: pose @ make_pose(rotation_from_rotvec(rng.normal(0, 0.002, 3)), rng.normal(0, 0.002, 3))
                 for n, pose in truth.items()}
        est = stream.add_epoch(EpochInput(0.1 * k, start, pixels(chain, truth, rng)))
        times.append(est.timings_s)
        err = est.world_from_node[robot][:3, 3] - truth[robot][:3, 3]
        cov = est.position_cov_world(robot)
        errors.append(float(np.linalg.norm(err)))
        nees.append(float(err @ np.linalg.solve(cov, err)) if np.all(np.isfinite(cov)) else np.nan)
    return times, np.array(errors), np.array(nees)


def _ms(times: list[dict[str, float]], part: str) -> str:
    values = np.array([t.get(part, np.nan) for t in times]) * 1e3
    return f"{np.median(values):.0f} / {np.mean(values):.0f} / {np.max(values):.0f}"

if __name__ == "__main__":
    main()
