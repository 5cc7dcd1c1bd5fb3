"""File formats: camera models (OpenCV FileStorage, ROS camera_info, Kalibr YAML),
node specs (YAML/JSON), offline datasets (camchain.dataset/1), a run's output folder
(result.json, TUM trajectories, frames, picture), recordings for the rerun and Foxglove
viewers (`SceneFrame` / `CameraView` logged by `rerun_recording` to .rrd and by
`mcap_recording` to .mcap; rerun-sdk and foxglove-sdk are the extra ``camchain[viz]``,
imported only when a recording is opened), and atomic writes."""

from camchain.io.camera_yaml import load_camera_model, parse_camera_model, save_camera_model
from camchain.io.dataset import DATASET_SCHEMA, Dataset, dataset_record, load_dataset
from camchain.io.files import write_atomic, write_json_atomic, write_text_atomic
from camchain.io.node_yaml import chain_with_node_specs, load_node_spec, parse_node_spec, save_node_spec
from camchain.io.mcap_log import mcap_recording
from camchain.io.rerun_log import rerun_recording
from camchain.io.results import save_run, tum_text, write_frames
from camchain.io.scene import CameraView, SceneFrame

__all__ = [
    "CameraView", "SceneFrame", "mcap_recording", "rerun_recording",
    "DATASET_SCHEMA", "Dataset", "chain_with_node_specs", "dataset_record", "load_camera_model",
    "load_dataset", "load_node_spec", "parse_camera_model", "parse_node_spec", "save_camera_model",
    "save_node_spec", "save_run", "tum_text", "write_atomic", "write_frames", "write_json_atomic",
    "write_text_atomic",
]
