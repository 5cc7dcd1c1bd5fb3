"""`camchain report DIR`: the run or evaluation in DIR as one HTML page (camchain.io.report)."""

from __future__ import annotations

import argparse

from camchain.cli.common import non_negative_int, out_path

HELP = """\
Write one self-contained HTML page (DIR/report.html; the pictures are embedded PNGs,
nothing is fetched) that shows a run at a glance. DIR is the --out folder of
`camchain run` or `camchain localise` (result.json) or of `camchain eval` (eval.json);
`run --out` and `localise --out` write the report themselves.

For a run: the robot's verdict, error, stated σ, NEES and Cramér–Rao bound; the chain
from above and from the side (truth, the estimate with 2-σ ellipses, the flex-sensor
chain); error, σ and bound against node index; every candidate link as a camera × node
matrix (used, partial, sheath, rejected, occluded, out of view, too faint, not
detected, no frame); and one camera's frame with the LED blobs it found and the
triplets it identified (--camera, default: the camera with the most links used). For
an evaluation: its summary, the error distributions and the NEES against its bounds.
What the folder does not hold (no truth in a localise-only result, no flex chain, no
frames) is listed on the page.
"""


def register(subparsers: argparse._SubParsersAction) -> None:  # noqa: SLF001
    p = subparsers.add_parser(
        "report", help="one HTML page of a run or an evaluation, for a person to read at a glance",
        description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("folder", metavar="DIR", help="a run's or an evaluation's --out folder")
    p.add_argument("--out", metavar="FILE", type=out_path, help="write the page here (default DIR/report.html)")
    p.add_argument("--camera", type=non_negative_int, default=None, metavar="N",
                   help="show the frame of node N's camera (default: the one with the most links used)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from camchain.io.report import write_report

    path = write_report(args.folder, out=args.out, camera_id=args.camera)
    print(f"wrote {path}")
    return 0
