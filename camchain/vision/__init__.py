"""Per-frame, per-camera work: LED detection, triplet identification, P3P, the
yellow-sheath fit. Imports the data model only.

`observe_camera` runs all of it on one frame → `CameraObservation`; `observe_detections`
the same from the blobs alone, e.g. a node's bus message (`encode_detections` /
`decode_detections`, and the CAN load they make: `bus_load`).
"""

from camchain.vision.bus import bus_load, decode_detections, encode_detections
from camchain.vision.detect import DetectorConfig, FrameDetections, LedBlob, detect_leds
from camchain.vision.observe import CameraObservation, observe_camera, observe_detections, solve_candidates
from camchain.vision.pnp import PnpSolution, p3p_solutions, solve_triplet
from camchain.vision.sheath import SheathFit, fit_sheath
from camchain.vision.triplets import Triplet, TripletConfig, select_triplets, triplet_candidates

__all__ = [
    "CameraObservation", "DetectorConfig", "FrameDetections", "LedBlob", "PnpSolution", "SheathFit",
    "Triplet", "TripletConfig", "detect_leds", "fit_sheath", "observe_camera", "p3p_solutions",
    "select_triplets", "solve_candidates", "solve_triplet", "triplet_candidates",
    "bus_load", "decode_detections", "encode_detections", "observe_detections",
]
