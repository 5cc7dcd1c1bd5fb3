"""`camchain localise DIR`: localise an offline dataset (recorded or rendered frames)."""

from __future__ import annotations

import argparse
import json
import time

from camchain.aiding import AIDING_HELP, SENSOR_MODEL, parse_aiding
from camchain.cli.common import (
    non_negative_float, out_path, prepare_out_dir, staged_output, write_atomic, write_json_atomic,
)
from camchain.cli.recordings import add_recording_options, check_recording_options, open_recordings, scene_frame
from camchain.io.dataset import load_dataset
from camchain.io.results import write_run_report
from camchain.errors import ConfigError
from camchain.evaluate import build_result, format_table
from camchain.graph.aiding import aiding_factors
from camchain.pipeline import LocaliserConfig, localise
from camchain.stream_output import robot_tum, stream_record
from camchain.streaming import Localiser

HELP = """\
Localise the chain from a dataset folder: DIR/dataset.json (chain length, spacing, the
camera model file, optional base pose and node specs) and DIR/images/node_NNN.png.
`camchain run --out DIR` writes this layout, so a simulated run can be re-localised.
Your own images need only a hand-written DIR/dataset.yaml: length_m, spacing_m,
camera (from `camchain calib intrinsics`) and images (node id: file, PNG or JPEG); the
rest takes defaults, which are logged. `camchain dataset check DIR` says what is wrong
with a dataset, file by file. There is no ground truth here: the table shows the
estimate and its stated σ.

A dataset is not trusted: the files dataset.json names must lie inside DIR (no
absolute path, no '..', no symlink leading out; --allow-outside lifts this), must be
regular files (no FIFO or device), and text files may be at most 1 MB; an image larger
than the camera model says is not decoded. --out must not be DIR itself, and a folder
holding another run is refused unless --force.

A sequence dataset (dataset.json's "sequence": frame sets oldest first, each with its
images and capture times; `camchain run --scenario dynamic --frames N --out DIR`
writes one) runs through the streaming smoother (camchain.Localiser): result.json's
"stream" holds every epoch's smoothed robot position and σ and the self-calibrated
mounts; --out adds robot_smoothed.tum. The table is the last frame set's own solve.

--rerun FILE.rrd / --mcap FILE.mcap: the localised frame as a recording for the rerun
viewer / Foxglove (pip install 'camchain[viz]').
"""


def register(subparsers: argparse._SubParsersAction) -> None:  # noqa: SLF001
    p = subparsers.add_parser("localise", help="localise an offline image dataset", description=HELP,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", metavar="DIR", help="dataset folder (with dataset.json)")
    p.add_argument("--bend-sigma-deg", type=non_negative_float, default=None, metavar="DEG",
                   help="σ of the tether's smooth-bend prior per span, degrees (default: from the tether's "
                        "physics, 0.33° at 1 m spacing; 0 = off)")
    p.add_argument("--sheath-spans", action="store_true",
                   help="also measure every span's bend from its camera's view of the yellow sheath (default off)")
    p.add_argument("--aiding", default=None, metavar="SENSOR[,SENSOR...]",
                   help="use these aiding sensors' readings from dataset.json's 'aiding' (written by "
                        "camchain run --aiding); " + AIDING_HELP)
    p.add_argument("--out", metavar="DIR", type=out_path, help="write DIR/result.json and DIR/report.html")
    p.add_argument("--force", action="store_true", help="--out may replace the run already in DIR")
    p.add_argument("--allow-outside", action="store_true",
                   help="let dataset.json name files outside DIR (absolute paths, '..', symlinks out)")
    add_recording_options(p)
    p.add_argument("--json", action="store_true", help="print result.json to stdout instead of the table")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    import numpy as np

    kinds = parse_aiding(args.aiding)
    check_recording_options(args)
    out_dir = (prepare_out_dir(args.out, force=args.force, protect=args.dataset)
               if args.out is not None else None)
    t0 = time.perf_counter()
    data = load_dataset(args.dataset, allow_outside=args.allow_outside)
    bend: float | str | None = "physics"
    if args.bend_sigma_deg is not None:
        bend = float(np.deg2rad(args.bend_sigma_deg)) if args.bend_sigma_deg > 0 else None
    extra = None
    if kinds:
        if data.aiding is None:
            raise ConfigError(f"--aiding {args.aiding}: {args.dataset}/dataset.json has no aiding readings")
        extra = aiding_factors(data.aiding, data.chain, kinds)
    stream = None
    cfg = LocaliserConfig(bend_sigma_rad=bend, sheath_spans=args.sheath_spans)
    if data.sequence:  # a sequence: the streaming smoother over its frame sets, oldest first
        loc, stream = _localise_sequence(data, cfg, extra, not args.no_progress)
    else:
        loc = localise(data.frames, data.chain, cfg, progress=not args.no_progress, extra_factors=extra)
    config = {"dataset": str(args.dataset), "bend_sigma_deg": args.bend_sigma_deg,
              "sheath_spans": args.sheath_spans, "skipped_images": data.problems,
              "dataset_defaults": data.defaults,
              "aiding": {"sensors": [k.value for k in kinds], "sigma": SENSOR_MODEL.to_json(kinds)}}
    result = build_result(config, loc, None, {**loc.timings_s, "total": time.perf_counter() - t0})
    if stream is not None:
        result["stream"] = stream_record(stream)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result))
    if out_dir is not None:  # after the table: a write error must not lose the result
        with staged_output(out_dir) as stage:
            write_json_atomic(stage / "result.json", result)
            if stream is not None:
                write_atomic(stage / "robot_smoothed.tum", robot_tum(stream))
            write_run_report(stage)
        if not args.json:
            print(f"wrote {out_dir / 'result.json'} and {out_dir / 'report.html'}")
    with open_recordings(args, f"camchain localise {args.dataset}") as record:
        if record is not None:
            record(scene_frame(0, loc, data.chain, result, data.frames))
    for option in ("rerun", "mcap"):
        if getattr(args, option) and not args.json:
            print(f"wrote {getattr(args, option)}")
    return 0


def _localise_sequence(data, config: LocaliserConfig, extra, progress: bool):  # type: ignore[no-untyped-def]
    """Every frame set through the streaming `Localiser`; the last epoch's snapshot is the
    table's localisation. Frame sets without capture times are taken 1 s apart. Aiding
    readings (the last frame set's) enter the last epoch only."""
    from dataclasses import replace

    from tqdm import tqdm

    stream = Localiser(data.chain, config)
    est = None
    clockless = not any(f.timestamp_s for frame_set in data.sequence for f in frame_set)  # no capture time at all
    for k, frame_set in enumerate(tqdm(data.sequence, desc="frame sets", unit="set", disable=not progress)):
        for frame in frame_set:
            stream.add_frame(replace(frame, timestamp_s=float(k)) if clockless else frame)
        est = stream.update(extra_factors=extra if k == len(data.sequence) - 1 else None)
    assert est is not None and est.snapshot is not None
    return est.snapshot, stream
