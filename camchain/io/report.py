"""A run's report: one self-contained HTML page a person reads at a glance.

`write_report(DIR)` reads DIR/result.json (schema ``camchain.result/1``, from ``camchain
run`` or ``camchain localise``) and/or DIR/eval.json (``camchain.eval/1``, from
``camchain eval``) and writes DIR/report.html: the headline figures, then top and side
views of the chain (truth, estimate with 2-σ ellipses, flex chain), error and σ along
the chain with the Cramér–Rao bound, the links as a camera × node matrix, one camera's
frame with its detections, and for an evaluation the error distributions and the NEES
against its bounds. The pictures are PNGs embedded as base64 data URIs: the page needs
nothing else (no script, no network). What a result does not hold (no truth in a
localise-only result, no flex chain, no frame) is listed on the page, not an error.
"""

from __future__ import annotations

import base64
import html
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from camchain.errors import ConfigError
from camchain.io.files import read_bounded, read_text_bounded, write_text_atomic

REPORT_NAME = "report.html"
RESULT_SCHEMA = "camchain.result/1"
EVAL_SCHEMA = "camchain.eval/1"
MAX_RECORD_BYTES = 256 << 20  # a 1000-node result.json is a few tens of MB
MAX_IMAGE_BYTES = 256 << 20

STYLE = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:0 auto;max-width:1250px;padding:16px 24px;
color:#222;background:#fafafa}
h1{font-size:22px;margin:4px 0}h2{font-size:17px;margin:26px 0 6px;border-bottom:1px solid #ddd}
.sub{color:#666;font-size:13px}.glance{display:flex;flex-wrap:wrap;gap:10px;margin:12px 0}
.card{background:#fff;border:1px solid #ddd;border-radius:6px;padding:8px 12px;min-width:150px;max-width:380px}
.card b{display:block;font-size:20px}.card span{color:#666;font-size:12px}
.ok{color:#2e7d32}.bad{color:#c62828}.warn{color:#ef6c00}
figure{margin:8px 0;background:#fff;border:1px solid #ddd;border-radius:6px;padding:6px}
figure img{max-width:100%;height:auto;display:block}figcaption{font-size:13px;color:#444;padding:4px}
.missing{background:#fff8e1;border:1px solid #ffe082;border-radius:6px;padding:6px 12px;font-size:13px}
table{border-collapse:collapse;font-size:13px}td,th{padding:2px 10px;border-bottom:1px solid #eee;text-align:left}
"""


def write_report(folder: str | os.PathLike[str], *, out: str | os.PathLike[str] | None = None,
                 camera_id: int | None = None) -> Path:
    """Write the report of the run or evaluation in ``folder`` (atomically) and return its
    path: ``out``, or ``folder/report.html``. ``camera_id``: the camera whose frame is
    shown (default: the one with the most links used). `ConfigError` for a folder with
    neither result.json nor eval.json, or a record that is not one."""
    target = Path(out) if out is not None else Path(folder) / REPORT_NAME
    write_text_atomic(target, report_html(folder, camera_id=camera_id), "report")
    return target


def report_html(folder: str | os.PathLike[str], *, camera_id: int | None = None) -> str:
    """The report page of ``folder`` (see `write_report`), as a string."""
    root = Path(folder)
    if not root.is_dir():
        raise ConfigError(f"{str(root)!r} is not a folder (give a run's --out folder or an eval's)")
    parts: list[str] = []
    title = "camchain report"
    for name, schema, sections in (("result.json", RESULT_SCHEMA, lambda r: run_sections(root, r, camera_id)),
                                   ("eval.json", EVAL_SCHEMA, eval_sections)):
        if not (root / name).exists():
            continue
        record = _read_record(root / name, schema)
        try:
            parts += sections(record)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise ConfigError(f"{str(root / name)!r} is not a complete {schema} record "
                              f"({type(exc).__name__}: {str(exc)[:60]})") from None
        title = title if title != "camchain report" else (
            "camchain run report" if name == "result.json" else "camchain evaluation report")
    if not parts:
        raise ConfigError(f"{str(root)!r} holds neither result.json (camchain run / localise --out) nor "
                          "eval.json (camchain eval --out)")
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style></head>\n<body>\n"
            f"<h1>{html.escape(title)}</h1>\n"
            + "\n".join(parts) + "\n</body></html>\n")


def _read_record(path: Path, schema: str) -> dict[str, Any]:
    text = read_text_bounded(path, "record", MAX_RECORD_BYTES)
    try:
        record = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ConfigError(f"{str(path)!r} is not valid JSON: {str(exc)[:80]}") from None
    if not isinstance(record, dict) or record.get("schema") != schema:
        raise ConfigError(f"{str(path)!r}: expected schema {schema!r}")
    return record


# --- pieces of the page -----------------------------------------------------------------
def _figure(png: bytes, caption: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return (f"<figure><img alt='{html.escape(caption, quote=True)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _card(value: str, label: str, tone: str = "") -> str:
    return f"<div class='card'><b class='{tone}'>{html.escape(value)}</b><span>{html.escape(label)}</span></div>"


def _missing(items: list[str]) -> str:
    if not items:
        return ""
    rows = "".join(f"<li>{html.escape(item)}</li>" for item in items)
    return f"<div class='missing'><b>Not shown (not in this result):</b><ul>{rows}</ul></div>"


def _drawn(draw: Callable[..., tuple[bytes, list[str]]], *args: Any) -> tuple[bytes, list[str]]:
    """A picture and what it misses; a record too broken to draw is a missing picture."""
    try:
        return draw(*args)
    except (KeyError, TypeError, ValueError, IndexError, np.linalg.LinAlgError) as exc:
        return b"", [f"{draw.__name__.replace('_png', '').replace('_', ' ')} (the record could not be drawn: "
                     f"{type(exc).__name__} {str(exc)[:60]})"]


def _figures(specs: tuple[tuple[Callable[..., tuple[bytes, list[str]]], str], ...],
             record: dict[str, Any]) -> tuple[list[str], list[str]]:
    """Each (draw, caption) of ``specs`` drawn from ``record``: the figures' HTML and what
    they miss."""
    figures: list[str] = []
    missing: list[str] = []
    for draw, caption in specs:
        png, lacks = _drawn(draw, record)
        missing += lacks
        if png:
            figures.append(_figure(png, caption))
    return figures, missing


def _metres(value: Any) -> str:
    return "-" if value is None else f"{float(value):.3f} m"


# --- a run ----------------------------------------------------------------------------------
def run_sections(root: Path, result: dict[str, Any], camera_id: int | None) -> list[str]:
    """The page's sections for a result.json."""
    from camchain.io import report_figures as figs

    parts = [_run_glance(result)]
    body, missing = _figures((
        (figs.chain_views_png, "The chain from above and from the side: truth, the camera chain's estimate with "
                               "2-σ ellipses, and the thesis's flex-sensor chain on the same tether."),
        (figs.error_sigma_png, "Per node: error against truth, stated 1-σ and the Cramér–Rao bound for the same "
                               "detections (the best any estimator could do with them)."),
        (figs.link_matrix_png, "Every candidate link, camera (row) × node it looks for (column), coloured by what "
                               "the localiser made of it, in its own words (no truth)."),
    ), result)
    frame_part, lacks = _frame_section(root, result, camera_id)
    missing += lacks
    body.append(frame_part)
    if result.get("frames"):
        count = len(result["frames"])
        missing.append(f"the sequence's first {count - 1} frame(s) (the report shows its last, frame {count - 1})")
    parts.append(_missing(missing))
    parts += body
    return parts


def _run_glance(result: dict[str, Any]) -> str:
    """The headline figures: the robot's verdict, error, σ, NEES and bound; the nodes and
    links; the flex chain's error."""
    robot = result["robot"]
    config = result.get("config") or {}
    where = (f"dataset {config['dataset']}" if config.get("dataset") else
             f"{config.get('scenario', '?')}, {config.get('length_m', '?')} m at {config.get('spacing_m', '?')} m, "
             f"turbidity {config.get('turbidity_per_m', '?')} /m ({config.get('water_type', '?')}), seed "
             f"{config.get('seed', '?')}")
    faults = ", ".join(str(f.get("spec", f)) if isinstance(f, dict) else str(f) for f in config.get("faults") or [])
    status = str(robot.get("status") or "")
    verdict = robot.get("verdict") or ("not localised" if robot.get("estimate_m") is None else status)
    if status.startswith("inconsistent"):
        verdict = "flagged"
    tone = {"ok": "ok", "CONFIDENT WRONG": "bad", "lost": "bad", "not localised": "bad", "flagged": "warn"}.get(
        str(verdict), "")
    if verdict == "flagged":
        verdict = "not vouched for"
    placed = sum(1 for n in result["nodes"] if n.get("estimate"))
    used = sum(1 for ln in result.get("links", []) if ln.get("used"))
    cards = [
        _card(str(verdict), f"robot (node {robot['id']})" + (f": {status}" if status.startswith("inconsistent")
                                                             else ""), tone),
        _card(_metres(robot.get("error_m")), "robot error (against truth)"),
        _card(_metres(robot.get("sigma_m")), "stated 1-σ (√trace)"),
        _card("-" if robot.get("nees") is None else f"{robot['nees']:.1f}", "NEES (χ²(3): mean 3, ok ≤ 14.2)"),
        _card(_metres((result.get("bound") or {}).get("robot_with_priors_m")), "Cramér–Rao bound, priors in use"),
        _card(f"{placed} / {len(result['nodes'])}", "nodes localised"),
        _card(f"{used} / {len(result.get('links', []))}", "links used"),
    ]
    flex = result.get("flex") or {}
    if flex.get("error_m") is not None:
        cards.append(_card(_metres(flex["error_m"]), f"flex chain RMS end error ({flex.get('draws', '?')} draws)"))
    line = html.escape(where) + (f"; faults: {html.escape(faults)}" if faults else "")
    return f"<p class='sub'>{line}</p><div class='glance'>{''.join(cards)}</div>"


def _frame_section(root: Path, result: dict[str, Any], camera_id: int | None) -> tuple[str, list[str]]:
    """The chosen camera's frame with its detections, or why there is none."""
    from camchain.io import report_figures as figs

    images = _image_files(root, result)
    detections = result.get("detections") or {}
    cameras = sorted(images) if images else []
    if camera_id is None:
        camera_id = _busiest_camera(result, [c for c in cameras if str(c) in detections] or cameras)
    if camera_id is None:
        return "", ["a camera's frame (no images/node_NNN.png beside result.json or in its dataset)"]
    if camera_id not in images:
        return "", [f"the frame of camera {camera_id} (no image of it found)"]
    try:
        image = _read_image(images[camera_id])
    except ConfigError as exc:
        return "", [f"the frame of camera {camera_id} ({exc})"]
    png, missing = _drawn(figs.frame_png, image, camera_id, detections.get(str(camera_id)), result.get("links", []))
    caption = (f"The frame of node {camera_id}'s camera ({images[camera_id].name}) with every LED blob it found "
               "(ringed in the colour channel it was found in) and the triplets it identified (solid: link used; "
               "dashed: not, and why).")
    return (_figure(png, caption) if png else ""), missing


def _busiest_camera(result: dict[str, Any], cameras: list[int]) -> int | None:
    """The camera with the most links used (then the lowest id)."""
    if not cameras:
        return None
    used: dict[int, int] = {}
    for link in result.get("links", []):
        if link.get("used"):
            used[link["from"]] = used.get(link["from"], 0) + 1
    return max(cameras, key=lambda c: (used.get(c, 0), -c))


def _image_files(root: Path, result: dict[str, Any]) -> dict[int, Path]:
    """node id -> frame file: the folder's own dataset (a run's --out), else the dataset
    a localise result names, if it is still there."""
    from camchain.io.manifest import node_image_files

    candidates = [root]
    dataset = (result.get("config") or {}).get("dataset")
    if isinstance(dataset, str) and dataset:
        candidates.append(Path(dataset))
    for folder in candidates:
        try:
            files = node_image_files(folder)
        except ConfigError:
            continue
        if files:
            return files
    return {}


def _read_image(file: Path) -> np.ndarray:
    import cv2

    data = read_bounded(file, "image", MAX_IMAGE_BYTES)
    bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ConfigError(f"{file.name} is not a readable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# --- an evaluation ----------------------------------------------------------------------------
def eval_sections(document: dict[str, Any]) -> list[str]:
    """The page's sections for an eval.json."""
    from camchain.io import report_figures as figs

    summary = document.get("summary") or {}
    robot = summary.get("robot") or {}
    options = document.get("options") or {}
    verdicts = robot.get("verdicts") or {}
    nees, bounds = robot.get("mean_nees"), robot.get("nees_bounds_95")
    honest = nees is not None and bounds and bounds[0] <= nees <= bounds[1]
    cards = [
        _card(str(summary.get("trials", len(document.get("trials", [])))), "trials"),
        _card(_metres(robot.get("rms_m")), "robot RMS error"),
        _card(_metres(robot.get("median_m")), "robot median error"),
        _card(_metres(robot.get("mean_sigma_m")), "mean stated σ"),
        _card("-" if nees is None else f"{nees:.2f}", "mean NEES" + (f" (95 %: {bounds[0]:.2f}–{bounds[1]:.2f})"
                                                                     if bounds else ""), "ok" if honest else "warn"),
        _card(_metres(robot.get("rms_bound_m")), "RMS Cramér–Rao bound"),
        _card(", ".join(f"{k} {v}" for k, v in verdicts.items() if v) or "-", "verdicts"),
    ]
    setting = ", ".join(f"{k} {v}" for k, v in options.items() if v not in (None, [], ""))
    parts = ["<h2>Evaluation</h2>", f"<p class='sub'>{html.escape(setting)}</p>",
             f"<div class='glance'>{''.join(cards)}</div>"]
    figures, missing = _figures((
        (figs.eval_errors_png, "Error distributions: the robot's error over the trials and every localised node's."),
        (figs.eval_nees_png, "Is the stated σ honest? The robot's NEES per trial against the band one honest "
                             "trial stays in, and the mean NEES against the 95 % band of the mean."),
    ), document)
    return parts + [_missing(missing)] + figures
