"""`camchain dataset check DIR`: say what is missing or wrong in a dataset, file by file."""

from __future__ import annotations

import argparse
import json

HELP = """\
Check a dataset folder before localising it: the manifest (DIR/dataset.json, or a
DIR/dataset.yaml written by hand), the camera model, node specs and every image. Each
problem is one line naming its file: a missing or unreadable image, an image whose size
is not the camera model's, a node id the chain does not have, a missing camera model, a
key the manifest format does not know (with the nearest one). A node camera without an
image is a warning (the localiser skips it), and so is a JPEG with chroma subsampling or
a quality below about 99, which loses faint LEDs (save PNG, or JPEG 4:4:4 at 99+).

The minimum manifest, DIR/dataset.yaml (paths relative to DIR):

    length_m: 6.0           # tether length, base node to robot, m
    spacing_m: 1.0          # arc length between nodes, m
    camera: camera.yaml     # from `camchain calib intrinsics` (OpenCV YAML)
    images:                 # which image is which node's camera (0 = base)
      0: base.jpg
      1: IMG_0101.jpg

Left out: schema camchain.dataset/1, world_from_base the identity, node_design ring28
(the thesis's node), no node_specs, and images the folder DIR/images of node_NNN.png /
.jpg files; the check says which defaults it used.

Exit code: 0 when the dataset is usable (warnings allowed), 1 when it has errors or no
usable image, 2 when DIR is not a folder.
"""


def register(subparsers: argparse._SubParsersAction) -> None:  # noqa: SLF001
    p = subparsers.add_parser("dataset", help="check a dataset folder (recorded images, manifest, camera model)",
                              description="Work with offline datasets. `camchain dataset check --help` for details.")
    commands = p.add_subparsers(dest="dataset_command", metavar="COMMAND")
    check = commands.add_parser("check", help="say what is missing or wrong in a dataset, file by file",
                                description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    check.add_argument("dataset", metavar="DIR", help="the dataset folder")
    check.add_argument("--allow-outside", action="store_true",
                       help="let the manifest name files outside DIR (absolute paths, '..', symlinks out)")
    check.add_argument("--json", action="store_true", help="print the findings as JSON")
    check.set_defaults(func=_check)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def _check(args: argparse.Namespace) -> int:
    from camchain.io.dataset_check import ERROR, OK, WARNING, check_dataset

    report = check_dataset(args.dataset, allow_outside=args.allow_outside)
    if args.json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        print(f"dataset {args.dataset}")
        for finding in sorted(report.findings, key=lambda f: (ERROR, WARNING, OK).index(f.level)):
            print(f"  {finding}")
        print(report.summary())
    return 0 if report.ok else 1
