"""A run's output folder: result.json (schema ``camchain.result/1``), the frames the
localiser saw, TUM trajectories, a picture, and the dataset manifest that makes the
folder an offline dataset for ``camchain localise``."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from camchain.frames import Frame
from camchain.io.camera_yaml import save_camera_model
from camchain.io.dataset import dataset_record
from camchain.io.files import write_atomic, write_json_atomic
from camchain.spec import ChainSpec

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
) -> None:
    """Write the run folder.

    frames : the (last) frame set the result describes
    frame_sequence : every frame set of a sequence (``images/frame_KKK/``), or None
    tether_points_m : (N, 3) the true tether, for the picture only
    position_cov_world : node id -> (3, 3) position covariance, m², for the ellipses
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
    write_json_atomic(out_dir / "dataset.json", dataset_record(chain, images=last))
    write_atomic(out_dir / "estimate.tum", tum_text(result, "estimate"))
    write_atomic(out_dir / "truth.tum", tum_text(result, "truth"))
    try:
        from camchain.io.plot import plot_chain

        plot_chain(result, out_dir / "chain.png", tether_points_m=tether_points_m, pillars=pillars,
                   position_cov_world=position_cov_world or {})
    except ImportError:
        log.warning("matplotlib missing: no chain.png (pip install matplotlib)")
    write_json_atomic(out_dir / "result.json", result)
