"""A run's output folder: result.json (schema ``camchain.result/1``), the frames the
localiser saw, TUM trajectories, a picture, and the dataset manifest that makes the
folder an offline dataset for ``camchain localise``."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from camchain.aiding import AidingReadings
from camchain.frames import Frame
from camchain.io.camera_yaml import save_camera_model
from camchain.io.dataset import dataset_record
from camchain.io.files import write_atomic, write_json_atomic
from camchain.io.node_yaml import SIGMA_KEYS, save_node_spec
from camchain.spec import ChainSpec, NodeSpec, default_node_spec

log = logging.getLogger(__name__)


def tum_text(result: dict[str, Any], key: str) -> str:
    """TUM trajectory of ``result``'s nodes (``key`` "estimate" or "truth"): one line
    per node, the node index as the timestamp, ``x y z qx qy qz qw``."""
    lines = ["# timestamp=node_id x y z qx qy qz qw"]
    for node in result["nodes"]:
        pose = node.get(key)
        if not pose:
            continue
        w, x, y, z = pose["quat_wxyz"]
        t = pose["t_m"]
        lines.append(f"{node['id']} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} {x:.9f} {y:.9f} {z:.9f} {w:.9f}")
    return "\n".join(lines) + "\n"


def write_frames(folder: Path, frames: Sequence[Frame]) -> None:
    """One PNG per node camera, ``folder/node_NNN.png`` (RGB as stored)."""
    import cv2

    folder.mkdir(exist_ok=True)
    for frame in frames:
        ok, png = cv2.imencode(".png", cv2.cvtColor(frame.image_rgb, cv2.COLOR_RGB2BGR))
        if ok:
            write_atomic(folder / f"node_{frame.node_id:03d}.png", png.tobytes())


def same_node_spec(a: NodeSpec, b: NodeSpec) -> bool:
    """True when two node specs describe the same hardware (every field equal)."""
    poses_equal = (a.node_from_cam is None and b.node_from_cam is None) or (
        a.node_from_cam is not None and b.node_from_cam is not None
        and np.array_equal(a.node_from_cam, b.node_from_cam))
    return (poses_equal and np.array_equal(a.led_positions_in_node, b.led_positions_in_node)
            and a.led_colours == b.led_colours and a.body_radius_m == b.body_radius_m
            and a.body_length_m == b.body_length_m and a.led_intensity == b.led_intensity
            and all(getattr(a, k) == getattr(b, k) for k in SIGMA_KEYS))


def write_node_specs(out_dir: Path, chain: ChainSpec, folder: str = "node_specs") -> dict[int, str]:
    """Write every node spec of ``chain`` that is not the design's
    (``out_dir/node_specs/node_NNN.yaml``); returns node id -> file, relative to ``out_dir``."""
    written: dict[int, str] = {}
    for node_id, spec in enumerate(chain.nodes):
        design = default_node_spec(node_id, is_robot=(node_id == chain.robot_id), design=chain.design)
        if same_node_spec(spec, design):
            continue
        (out_dir / folder).mkdir(exist_ok=True)
        name = f"{folder}/node_{node_id:03d}.yaml"
        save_node_spec(spec, out_dir / name)
        written[node_id] = name
    return written


def save_run(
    out_dir: Path,
    *,
    result: dict[str, Any],
    frames: Sequence[Frame],
    chain: ChainSpec,
    frame_sequence: Sequence[Sequence[Frame]] | None = None,
    tether_points_m: np.ndarray | None = None,
    pillars: Sequence[Any] = (),
    position_cov_world: dict[int, np.ndarray] | None = None,
    aiding: AidingReadings | None = None,
) -> None:
    """Write the run folder (a dataset too: calibrated node specs go to ``node_specs/``).

    frames : the (last) frame set the result describes
    frame_sequence : every frame set of a sequence (``images/frame_KKK/``), or None
    tether_points_m : (N, 3) the true tether, for the picture only
    position_cov_world : node id -> (3, 3) position covariance, m², for the ellipses
    aiding : the (last) frame's aiding readings, kept in dataset.json, or None
    """
    images = out_dir / "images"
    images.mkdir(exist_ok=True)
    sets = [(images, frames)] if not frame_sequence else [
        (images / f"frame_{k:03d}", fs) for k, fs in enumerate(frame_sequence)
    ]
    for folder, frame_set in sets:
        write_frames(folder, frame_set)
    # The output folder is also a dataset (camchain.dataset/1) for `camchain localise`.
    save_camera_model(frames[0].camera, out_dir / "camera.yaml", fmt="ros")
    last = f"images/frame_{len(frame_sequence) - 1:03d}" if frame_sequence else "images"
    node_specs = write_node_specs(out_dir, chain)
    sequence = [(str(folder.relative_to(out_dir)), _times(fs)) for folder, fs in sets] if frame_sequence else None
    write_json_atomic(out_dir / "dataset.json", dataset_record(chain, images=last, node_specs=node_specs,
                                                                   aiding=aiding, capture_times_s=_times(frames),
                                                                   sequence=sequence))
    write_atomic(out_dir / "estimate.tum", tum_text(result, "estimate"))
    write_atomic(out_dir / "truth.tum", tum_text(result, "truth"))
    try:
        from camchain.io.plot import plot_chain

        plot_chain(result, out_dir / "chain.png", tether_points_m=tether_points_m, pillars=pillars,
                   position_cov_world=position_cov_world or {})
    except ImportError:
        log.warning("matplotlib missing: no chain.png (pip install matplotlib)")
    write_json_atomic(out_dir / "result.json", result)
    write_run_report(out_dir)


def _times(frames: Sequence[Frame]) -> dict[int, float] | None:
    """node id -> capture time of the frames, None for a still run (every time 0)."""
    return {f.node_id: float(f.timestamp_s) for f in frames} if any(f.timestamp_s for f in frames) else None


def write_run_report(out_dir: Path) -> None:
    """``out_dir/report.html`` (camchain.io.report) of the run just written there; without
    matplotlib, a warning and no report."""
    try:
        from camchain.io.report import write_report

        write_report(out_dir)
    except ImportError:
        log.warning("matplotlib missing: no report.html (pip install matplotlib)")
