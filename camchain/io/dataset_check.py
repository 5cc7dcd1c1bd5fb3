"""Validate a dataset folder and say exactly what is missing or wrong, file by file
(``camchain dataset check DIR``).

Unlike `camchain.io.dataset.load_dataset`, which stops at the first fatal problem, the
check goes on: every manifest problem, the camera model, each node spec, each image
(missing, unreadable, the wrong size for the camera model, a node the chain does not
have) and the aiding readings are findings of their own. It reads what the loader reads,
with the same functions, so a dataset the check passes is one `load_dataset` loads.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from camchain.camera import CameraModel
from camchain.errors import CamchainError, ConfigError
from camchain.io.dataset import frame_problem, node_frame_files, read_image
from camchain.io.manifest import (
    IMAGE_NAME,
    Manifest,
    find_manifest,
    images_entry,
    member_path,
    parse_manifest,
    read_manifest,
)
from camchain.spec import ChainSpec

ERROR, WARNING, OK = "error", "warning", "ok"
# A JPEG whose mean quantiser step exceeds this (about IJG quality 99) or whose chroma is
# subsampled loses the faint LEDs and their colour codes: the default 30 m run's frames
# as JPEG 4:2:0 quality 99 put the robot 16.7 m off, 4:4:4 quality 95 used 69 of PNG's
# 95 links, 4:4:4 quality 99 matched PNG (benchmarks/jpeg_quality.py; README).
MAX_JPEG_QUANTISER = 2.0


@dataclass(frozen=True)
class Finding:
    """One thing the check found: ``level`` error / warning / ok, ``where`` (a file,
    relative to the dataset folder, or a node) and what."""

    level: str
    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.level.upper():<7} {self.where}: {self.message}"


@dataclass
class DatasetCheck:
    """Every finding of a dataset's check; ``usable_frames`` counts the images the
    localiser would use."""

    root: Path
    findings: list[Finding] = field(default_factory=list)
    usable_frames: int = 0

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.level == ERROR]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.level == WARNING]

    @property
    def ok(self) -> bool:
        """No error, and at least one image the localiser can use."""
        return not self.errors and self.usable_frames > 0

    def add(self, level: str, where: str, message: str) -> None:
        self.findings.append(Finding(level, where, message))

    def summary(self) -> str:
        verdict = "usable: `camchain localise` will read it" if self.ok else "NOT usable as it is"
        return (f"{len(self.errors)} error(s), {len(self.warnings)} warning(s), {self.usable_frames} usable "
                f"image(s): {verdict}")

    def to_json(self) -> dict[str, Any]:
        return {"dataset": str(self.root), "ok": self.ok, "usable_frames": self.usable_frames,
                "findings": [{"level": f.level, "where": f.where, "message": f.message} for f in self.findings]}


def check_dataset(path: str | os.PathLike[str], *, allow_outside: bool = False) -> DatasetCheck:
    """Check dataset folder ``path``; `ConfigError` only when it is not a folder."""
    root = Path(path)
    if not root.is_dir():
        raise ConfigError(f"{str(root)!r} is not a folder")
    report = DatasetCheck(root)
    try:
        meta, manifest_path = read_manifest(root, allow_outside)
    except ConfigError as exc:
        try:
            where = find_manifest(root).name
        except ConfigError:
            where = "dataset.json"
        hint = _MINIMUM_HINT if where == "dataset.json" else ""
        report.add(ERROR, where, _short(exc, root) + hint)
        return report
    name = manifest_path.name
    manifest, problems, _ = parse_manifest(root, allow_outside=allow_outside)
    for problem in problems:
        report.add(ERROR, name, problem)
    if manifest is not None:
        extra = f"; defaults used: {'; '.join(manifest.defaults)}" if manifest.defaults else ""
        report.add(OK, name, f"{manifest.length_m:g} m of tether, a node every {manifest.spacing_m:g} m "
                             f"({manifest.node_count} nodes, 0 = base, {manifest.node_count - 1} = robot){extra}")
    camera = _check_camera(report, root, meta, allow_outside)
    chain = _check_chain(report, name, manifest, camera)
    _check_images(report, root, meta, manifest, chain, camera, allow_outside)
    return report


_MINIMUM_HINT = ("; write DIR/dataset.yaml with at least length_m, spacing_m, camera and images "
                 "(see `camchain dataset check --help`)")


def _short(exc: Exception, root: Path) -> str:
    """A message with the dataset folder's own path taken out (the findings name files
    relative to it)."""
    return str(exc).replace(f"{str(root)!r}", "the dataset folder").replace(str(root) + os.sep, "")


def _check_camera(report: DatasetCheck, root: Path, meta: dict[str, Any], allow_outside: bool) -> CameraModel | None:
    from camchain.io.camera_yaml import load_camera_model

    value = meta.get("camera") or "camera.yaml"
    try:
        file = member_path(root, value, "camera", allow_outside=allow_outside)
    except ConfigError:
        return None  # already a manifest finding
    where = str(value)
    if not (file.exists() or file.is_symlink()):
        report.add(ERROR, where, "missing: the camera model (OpenCV YAML from `camchain calib intrinsics`, ROS "
                                 "camera_info or Kalibr) the manifest's 'camera' names")
        return None
    try:
        camera = load_camera_model(file)
    except CamchainError as exc:
        report.add(ERROR, where, _short(exc, root))
        return None
    report.add(OK, where, f"camera model {camera.width}x{camera.height}, fx {camera.fx:.1f} px, "
                          f"fy {camera.fy:.1f} px")
    return camera


def _check_chain(report: DatasetCheck, name: str, manifest: Manifest | None,
                 camera: CameraModel | None) -> ChainSpec | None:
    """The chain the localiser would build, its node specs and aiding readings checked."""
    from camchain.aiding import readings_from_json
    from camchain.io.node_yaml import load_node_spec

    if manifest is None or camera is None:
        return None
    for node, file in sorted(manifest.node_spec_files.items()):
        where = _relative(file, report.root)
        try:
            load_node_spec(file)
            report.add(OK, where, f"node spec of node {node}")
        except CamchainError as exc:
            report.add(ERROR, where, _short(exc, report.root))
    try:
        chain = ChainSpec(length_m=manifest.length_m, spacing_m=manifest.spacing_m, camera=camera,
                          world_from_base=manifest.world_from_base, design=manifest.design)
        if manifest.aiding is not None:
            readings_from_json(manifest.aiding, chain.node_count)
    except CamchainError as exc:
        report.add(ERROR, name, str(exc))
        return None
    return chain


def _relative(file: Path, root: Path) -> str:
    try:
        return str(file.relative_to(root))
    except ValueError:
        return str(file)


def _check_images(report: DatasetCheck, root: Path, meta: dict[str, Any], manifest: Manifest | None,
                  chain: ChainSpec | None, camera: CameraModel | None, allow_outside: bool) -> None:
    """Each image named or found: readable, the camera model's size, a node with a
    camera; and each node camera without an image."""
    if manifest is not None:
        entry = manifest.images
    else:
        try:
            entry = images_entry(root, meta.get("images", "images"), None, allow_outside)
        except ConfigError:
            return  # already a manifest finding
    try:
        files = node_frame_files(entry, root)
    except ConfigError as exc:
        report.add(ERROR, _relative(entry, root) if isinstance(entry, Path) else "images", _short(exc, root))
        return
    if isinstance(entry, Path):
        _ignored_files(report, entry, root)
    for node, (file, name) in files.items():
        where = f"{_relative(file, root)} (node {node})"
        if chain is not None:
            why = frame_problem(node, file, chain, root=root, allow_outside=allow_outside)
        else:
            why = "" if file.exists() or file.is_symlink() else "no such file"
        if not why and camera is not None:
            image = read_image(file, camera)
            why = image if isinstance(image, str) else ""
        if why:
            report.add(ERROR, where, why)
        elif chain is not None and camera is not None:
            report.usable_frames += 1
    if chain is not None:
        for node in chain.camera_ids():
            if node not in files:
                report.add(WARNING, f"node {node}", "no image: the localiser skips this camera (the chain can "
                                                    "skip a node, not many in a row)")
    if files and report.usable_frames:
        report.add(OK, "images", f"{report.usable_frames} of {len(files)} image(s) usable")
    _lossy_jpegs(report, [file for file, _ in files.values()], root)


def jpeg_encoding(data: bytes) -> tuple[bool, float] | None:
    """(chroma subsampled, mean quantiser step of the coarsest table) of a baseline or
    progressive JPEG, read from its SOF and DQT segments (ITU-T T.81, B.2.2 and B.2.4.1);
    None when ``data`` is not a JPEG."""
    if data[:2] != b"\xff\xd8":
        return None
    i, steps, sampling = 2, [], []
    while i + 4 <= len(data) and data[i] == 0xFF:
        marker = data[i + 1]
        if marker == 0xFF or marker == 0x01 or 0xD0 <= marker <= 0xD8:
            i += 1 if marker == 0xFF else 2
            continue
        length = int.from_bytes(data[i + 2 : i + 4], "big")
        segment = data[i + 4 : i + 2 + length]
        if marker == 0xDB:  # one or more tables: Pq|Tq, then 64 steps of 8 or 16 bits
            j = 0
            while j < len(segment):
                wide = 1 if segment[j] >> 4 else 0
                raw = segment[j + 1 : j + 1 + 64 * (1 + wide)]
                table = np.frombuffer(raw[: len(raw) // (1 + wide) * (1 + wide)], dtype=">u2" if wide else np.uint8)
                steps.append(float(table.mean()) if len(table) else 0.0)
                j += 1 + 64 * (1 + wide)
        elif marker in (0xC0, 0xC1, 0xC2) and len(segment) >= 6:
            sampling = [segment[6 + 3 * k + 1] for k in range(segment[5]) if 6 + 3 * k + 1 < len(segment)]
        elif marker == 0xDA:
            break
        i += 2 + length
    return (len(set(sampling)) > 1, max(steps, default=0.0))


def _lossy_jpegs(report: DatasetCheck, files: list[Path], root: Path) -> None:
    """One warning for the JPEGs compressed enough to lose faint LEDs."""
    from camchain.io.files import read_bounded

    lossy = []
    for file in files:
        if file.suffix.lower() not in (".jpg", ".jpeg") or not file.is_file():
            continue
        try:
            encoding = jpeg_encoding(read_bounded(file, "image", 1 << 28))
        except ConfigError:
            continue
        if encoding is not None and (encoding[0] or encoding[1] > MAX_JPEG_QUANTISER):
            lossy.append(_relative(file, root))
    if lossy:
        report.add(WARNING, "images", f"{len(lossy)} JPEG(s) with chroma subsampling or a quality below about 99 "
                                      f"(e.g. {lossy[0]}): faint LEDs and their colour codes suffer; save PNG, "
                                      "or JPEG 4:4:4 at quality 99 or more")


def _ignored_files(report: DatasetCheck, folder: Path, root: Path) -> None:
    """Image files in the image folder that are not named node_NNN: the loader ignores them."""
    try:
        names = sorted(p.name for p in folder.iterdir())
    except OSError:
        return
    strays = [n for n in names if Path(n).suffix.lower() in (".png", ".jpg", ".jpeg") and not IMAGE_NAME.match(n)]
    if strays:
        shown = ", ".join(strays[:5]) + (f" and {len(strays) - 5} more" if len(strays) > 5 else "")
        report.add(WARNING, _relative(folder, root), f"ignored, not named node_NNN.png / .jpg: {shown} (name "
                                                     "them so, or map node ids to files under 'images')")
