"""Take the README's picture of the report: run the README's default command with
``--out``, open DIR/report.html in headless Chromium and save a screenshot of the page
(trailing background cropped), and print how long the report took to write and how big
it is.

    python3 benchmarks/report_screenshot.py [--out benchmarks/figures/report.png] [--width 1300]

Needs Debian's ``chromium`` (``apt-get install chromium``).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from camchain.io import write_report


def screenshot(page: Path, png: Path, width: int, height: int) -> None:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        sys.exit("needs Chromium: apt-get install chromium")
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                        f"--user-data-dir={profile}", f"--window-size={width},{height}", f"--screenshot={png}",
                        page.resolve().as_uri()], check=True, capture_output=True, timeout=120)


def crop_background(png: Path) -> tuple[int, int]:
    """Cut the rows of page background below the content and keep 256 colours (the
    picture is for the README: a third of the bytes); the picture's (width, height)."""
    from PIL import Image  # matplotlib's own dependency

    image = cv2.imread(str(png))
    rows = np.any(np.abs(image.astype(int) - image[-1, -1].astype(int)).max(axis=2) > 6, axis=1)
    last = int(np.flatnonzero(rows)[-1]) + 16 if rows.any() else image.shape[0]
    rgb = cv2.cvtColor(image[:last], cv2.COLOR_BGR2RGB)
    Image.fromarray(rgb).quantize(colors=256, dither=Image.Dither.NONE).save(png, optimize=True)
    return image.shape[1], last


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "figures" / "report.png")
    parser.add_argument("--width", type=int, default=1300)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        subprocess.run([sys.executable, "-m", "camchain", "-q", "run", "--turbidity", "0.3", "--out", str(run),
                        "--no-progress"], check=True, stdout=subprocess.DEVNULL)
        t0 = time.perf_counter()
        page = write_report(run)
        seconds = time.perf_counter() - t0
        screenshot(page, args.out, args.width, 4000)
        size = crop_background(args.out)
        print(f"report.html: {page.stat().st_size / 1e6:.2f} MB, written in {seconds:.1f} s; "
              f"screenshot {args.out} {size[0]}x{size[1]} px")


if __name__ == "__main__":
    main()
