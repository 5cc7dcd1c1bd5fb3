"""File formats: camera models (OpenCV FileStorage, ROS camera_info, Kalibr YAML),
node specs (YAML/JSON), offline datasets (camchain.dataset/1), a run's output folder
(result.json, TUM trajectories, frames, picture), recordings for the rerun and Foxglove
viewers (`SceneFrame` / `CameraView` logged by `rerun_recording` to .rrd and by
`mcap_recording` to .mcap; rerun-sdk and foxglove-sdk are the extra ``camchain[viz]``,
imported only when a recording is opened), and atomic writes.

Datasets by hand and the report: `load_manifest` / `Manifest` read a dataset's
manifest, dataset.json or a hand-written dataset.yaml, saying which defaults it took;
`check_dataset` → `DatasetCheck` lists every problem of a dataset folder, file by file
(``camchain dataset check``); `write_report` / `report_html` write a run's or an
evaluation's folder as one self-contained HTML page (``camchain report``)."""

from camchain.io.camera_yaml import load_camera_model, parse_camera_model, save_camera_model
from camchain.io.dataset import DATASET_SCHEMA, Dataset, dataset_record, load_dataset
from camchain.io.files import write_atomic, write_json_atomic, write_text_atomic
from camchain.io.node_yaml import chain_with_node_specs, load_node_spec, parse_node_spec, save_node_spec
from camchain.io.mcap_log import mcap_recording
from camchain.io.rerun_log import rerun_recording
from camchain.io.dataset_check import DatasetCheck, check_dataset
from camchain.io.manifest import Manifest, load_manifest
from camchain.io.report import report_html, write_report
from camchain.io.results import save_run, tum_text, write_frames
from camchain.io.scene import CameraView, SceneFrame

__all__ = [
    "CameraView", "SceneFrame", "mcap_recording", "rerun_recording",
    "DATASET_SCHEMA", "Dataset", "chain_with_node_specs", "dataset_record", "load_camera_model",
    "load_dataset", "load_node_spec", "parse_camera_model", "parse_node_spec", "save_camera_model",
    "save_node_spec", "save_run", "tum_text", "write_atomic", "write_frames", "write_json_atomic",
    "write_text_atomic",
    "DatasetCheck", "Manifest", "check_dataset", "load_manifest", "report_html", "write_report",
]
