"""`camchain report`: one self-contained HTML page of a run or an evaluation, checked as
a page (every picture an embedded PNG, nothing fetched) and in a real browser (headless
Chromium loads it from disk: no console error, every image decoded, a screenshot that
is not blank)."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import tempfile

import cv2
import numpy as np
import pytest

from camchain.cli.main import main
from camchain.errors import ConfigError
from camchain.io.report import report_html
from camchain.io.report_figures import LINK_CLASSES, link_class
from helpers import small_rendered_run

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
IMG_SRC = re.compile(r"<img [^>]*src='([^']*)'")
# Put at the top of a copy of the page: records script errors, console errors and
# warnings, failed resources, and on load every image's state, into the DOM.
PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  window.__errors.push(String(e.message || (e.target && (e.target.src || e.target.href)) || 'error'));
}, true);
['error', 'warn'].forEach(function (level) {
  var original = console[level];
  console[level] = function () { window.__errors.push(level + ': ' + Array.prototype.join.call(arguments, ' '));
                                 original.apply(console, arguments); };
});
window.addEventListener('load', function () {
  var images = Array.prototype.map.call(document.images, function (img) {
    return {complete: img.complete, width: img.naturalWidth, height: img.naturalHeight}; });
  var probe = document.createElement('pre');
  probe.id = 'probe';
  probe.textContent = JSON.stringify({images: images, errors: window.__errors});
  document.body.appendChild(probe);
});
</script>"""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return small_rendered_run(tmp_path_factory.mktemp("report") / "run", seed=2)


def _images(page: str) -> list[np.ndarray]:
    sources = IMG_SRC.findall(page)
    decoded = []
    for src in sources:
        assert src.startswith("data:image/png;base64,"), src[:40]
        png = np.frombuffer(base64.b64decode(src.split(",", 1)[1]), np.uint8)
        decoded.append(cv2.imdecode(png, cv2.IMREAD_COLOR))
    return decoded


def test_run_out_writes_a_self_contained_report(run_dir):
    page = (run_dir / "report.html").read_text()
    images = _images(page)
    assert len(images) == 4  # chain views, error/σ, link matrix, a camera's frame
    assert all(im is not None and im.shape[0] > 100 and im.std() > 5 for im in images)
    assert "<script" not in page and "http://" not in page and "https://" not in page
    result = json.loads((run_dir / "result.json").read_text())
    assert f"{result['robot']['error_m']:.3f} m" in page
    assert "Not shown" not in page  # a simulated run holds everything the page shows


def test_detections_in_result_json_match_the_links(run_dir):
    result = json.loads((run_dir / "result.json").read_text())
    detections = result["detections"]
    assert set(detections) == {str(k) for k in range(4)}  # every camera (node 4 is the robot)
    for record in detections.values():
        assert len(record["colours"]) == len(record["uv_px"])
        for trip in record["triplets"]:
            assert all(0 <= i < len(record["uv_px"]) for i in trip["blobs"])
    for link in result["links"]:
        if link["used"] and not link["reason"].startswith(("partial", "sheath")):
            nodes = [t["node"] for t in detections[str(link["from"])]["triplets"]]
            assert link["to"] in nodes, link
    flex = result["flex"]["chain_world_m"]
    end = np.array(flex["noise_free"][-1])
    assert np.linalg.norm(end - result["robot"]["truth_m"]) == pytest.approx(result["flex"]["model_error_m"], abs=2e-3)


def test_every_link_reason_has_a_class():
    assert link_class({"used": True, "reason": ""}) == 0
    assert link_class({"used": True, "reason": "partial: 2 of 3 LEDs, found where the chain predicts them"}) == 1
    assert LINK_CLASSES[link_class({"used": False, "reason": "occluded (behind a nearer node)"})][0] == "occluded"
    assert LINK_CLASSES[link_class({"used": False, "reason": "too faint or occluded"})][0] == "too faint"
    assert LINK_CLASSES[link_class({"used": False, "reason": "rejected: no P3P solution"})][0] == "rejected"
    assert LINK_CLASSES[link_class({"used": False, "reason": "frame failed: frame is black"})][0].startswith("no frame")


def test_a_localise_only_result_says_what_it_lacks(run_dir, tmp_path, capsys):
    out = tmp_path / "loc"
    assert main(["localise", str(run_dir), "--out", str(out), "--no-progress"]) == 0
    page = (out / "report.html").read_text()
    assert "Not shown" in page and "no ground truth" in page and "flex-sensor chain" in page
    assert len(_images(page)) == 4  # the frame comes from the dataset the result names
    assert main(["report", str(out), "--camera", "1", "--out", str(tmp_path / "cam1.html")]) == 0
    assert "node 1&#x27;s camera (node_001.png)" in (tmp_path / "cam1.html").read_text()


def test_an_eval_folder_gets_its_distributions_and_nees(tmp_path, capsys):
    out = tmp_path / "ev"
    assert main(["eval", "--trials", "2", "--length", "3", "--resolution", "320x240", "--jobs", "1",
                 "--no-progress", "--out", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert "camchain evaluation report" in page and "mean NEES" in page
    assert len(_images(page)) == 2


def test_bad_folders_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(ConfigError, match="neither result.json"):
        report_html(tmp_path)
    (tmp_path / "result.json").write_text('{"schema": "something/else"}')
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "expected schema 'camchain.result/1'" in err
    (tmp_path / "result.json").write_text('{"schema": "camchain.result/1", "nodes": 3}')
    assert main(["report", str(tmp_path)]) == 2
    assert "is not a complete camchain.result/1 record" in capsys.readouterr().err


def _chromium(*args: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--hide-scrollbars",
             f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0", *args],
            capture_output=True, text=True, timeout=120,
        )


@pytest.mark.skipif(CHROMIUM is None, reason="needs Chromium (apt-get install chromium; .ci/run installs it)")
def test_the_page_renders_in_a_real_browser(run_dir, tmp_path):
    page = (run_dir / "report.html").read_text()
    probed = tmp_path / "probed.html"
    probed.write_text(page.replace("<head>", "<head>" + PROBE, 1))
    dom = _chromium("--dump-dom", probed.as_uri())
    found = re.search(r"<pre id=\"probe\">(.*?)</pre>", dom.stdout, re.S)
    assert found, dom.stderr[-2000:]
    state = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert state["errors"] == []
    assert len(state["images"]) == 4
    assert all(im["complete"] and im["width"] > 0 and im["height"] > 0 for im in state["images"]), state
    assert ":CONSOLE" not in dom.stderr  # the page has no script of its own: nothing may log
    shot = tmp_path / "shot.png"
    _chromium("--window-size=1280,2400", f"--screenshot={shot}", (run_dir / "report.html").as_uri())
    image = cv2.imread(str(shot))
    assert image is not None and image.shape[:2] == (2400, 1280)
    background = np.all(np.abs(image.astype(int) - image[5, 5].astype(int)) < 8, axis=2)
    assert background.mean() < 0.9, "the screenshot is (almost) blank"
    assert len(np.unique(image.reshape(-1, 3) // 16, axis=0)) > 50  # pictures, not just text
