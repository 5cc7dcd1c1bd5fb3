"""How much JPEG compression the localiser tolerates: the default run's frames saved as
JPEG (chroma 4:2:0 or 4:4:4, a few qualities), each set localised through a
hand-written minimal dataset.yaml, the robot scored against the run's truth.

    python3 benchmarks/jpeg_quality.py [--length 30] [--qualities 95,99] [--node-design NAME]

Prints per variant the robot's error, its stated σ and status, and the links used
(PNG, lossless, first). `camchain dataset check` warns below what this finds safe.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from camchain import load_dataset, localise

SAMPLING = {"4:2:0": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420, "4:4:4": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444}


def hand_written(run: Path, folder: Path, length_m: float, params: list[int] | None) -> Path:
    """The run's frames under their own names (JPEG with ``params``, or PNG) and a minimal manifest."""
    folder.mkdir()
    (folder / "intrinsics.yaml").write_bytes((run / "camera.yaml").read_bytes())
    # The run's node design, named: a manifest that names none is read as ring28.
    design = json.loads((run / "dataset.json").read_text())["node_design"]
    lines = [f"length_m: {length_m}", "spacing_m: 1", "camera: intrinsics.yaml", f"node_design: {design}", "images:"]
    for png in sorted((run / "images").glob("node_*.png")):
        node = int(png.stem.split("_")[1])
        name = f"IMG_{1000 + node}.{'jpg' if params else 'png'}"
        cv2.imwrite(str(folder / name), cv2.imread(str(png)), params or [])
        lines.append(f"  {node}: {name}")
    (folder / "dataset.yaml").write_text("\n".join(lines) + "\n")
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--length", type=float, default=30.0)
    parser.add_argument("--qualities", default="95,99")
    parser.add_argument("--node-design", default=None, help="the run's node design (default: camchain run's)")
    args = parser.parse_args()
    design = [] if args.node_design is None else ["--node-design", args.node_design]
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        subprocess.run([sys.executable, "-m", "camchain", "-q", "run", "--length", str(args.length), "--out", str(run),
                        "--no-progress", *design], check=True, stdout=subprocess.DEVNULL)
        truth = np.array(json.loads((run / "result.json").read_text())["robot"]["truth_m"])
        variants: list[tuple[str, list[int] | None]] = [("PNG", None)]
        for quality in (int(q) for q in args.qualities.split(",")):
            for name, flag in SAMPLING.items():
                variants.append((f"JPEG {name} q{quality}", [cv2.IMWRITE_JPEG_QUALITY, quality,
                                                            cv2.IMWRITE_JPEG_SAMPLING_FACTOR, flag]))
        print(f"{'frames':<18} {'robot error m':>13} {'σ m':>7} {'links':>6}  status")
        for k, (label, params) in enumerate(variants):
            data = load_dataset(hand_written(run, Path(tmp) / f"v{k}", args.length, params))
            loc = localise(data.frames, data.chain)
            robot = max(loc.estimate.status)
            pose = loc.estimate.world_from_node.get(robot)
            error = f"{np.linalg.norm(pose[:3, 3] - truth):13.3f}" if pose is not None else f"{'lost':>13}"
            sigma = f"{np.sqrt(np.trace(loc.estimate.position_cov_world[robot])):7.3f}" if pose is not None else "      -"
            used = sum(1 for r in loc.links if r.used)
            print(f"{label:<18} {error} {sigma} {used:>6}  {loc.estimate.status[robot].split(' (')[0]}")


if __name__ == "__main__":
    main()
