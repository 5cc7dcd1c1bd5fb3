"""`camchain calib node`: measure a node's LED positions and its camera's pose.

What the localiser needs from each node is *where its LEDs are relative to its own
camera* (the chain is built from "camera i sees the LEDs of node i+k"), written as LED
positions and ``node_from_cam`` in the node frame. Nothing on the bench measures the
node frame directly, so it is defined from the LEDs: the design's node frame placed
where it best fits the measured LEDs (`node_frame_from_leds`, Kabsch/Umeyama; Umeyama,
PAMI 1991, eq. 39–42 without scale). Manufacturing errors of the LEDs then show up in
the LED positions, errors of the camera mount in ``node_from_cam``.

Bench procedure (needs one printed board and one calibrated reference camera)
------------------------------------------------------------------------------
1. Calibrate the reference camera R and the node's camera C (`camchain calib
   intrinsics`; in air for a bench measurement — the LED geometry does not depend on
   the water, and C's in-water intrinsics come from a pool calibration. A thin flat
   port at the entrance pupil keeps the camera's centre of projection, so the
   ``node_from_cam`` measured in air holds in water to within the port's thickness
   effect, which the single-viewpoint model ignores anyway).
2. Fix the printed board B (chessboard or ChArUco, `camchain calib board`) upright.
   Stand the node in front of it, *beside* it rather than straight in front, its
   camera C turned to see the whole board; its LEDs (on the back face) then face away
   from the board.
3. Put R behind the node, looking past it at the board, so that R sees the lit LEDs
   and the whole board in one image (the node must not hide any board corner: use a
   ChArUco board if it does).
4. Take K ≥ 4 shots. In each, turn the node on its stand (yaw/pitch ±10–20°, small
   shifts) keeping both views, and take an image with C and one with R while the node
   is still. R may stay put or move; the board must not move within a shot.
5. Run ``camchain calib node --node-camera C.yaml --reference-camera R.yaml --board ...
   --node-images c1.png c2.png ... --reference-images r1.png r2.png ... --out node.yaml``.

The maths. In shot k, PnP on the board gives cam_from_board_k (C) and ref_from_board_k
(R). An LED at p_j in C's frame images in R at π_R(ref_from_board_k ·
board_from_cam_k · p_j). Turning the node between shots turns these rays in C's frame,
so the LEDs are triangulated (linear least squares on the rays, then a bundle
adjustment of the LEDs and every board pose on all board corners of both cameras and
all LED centroids; the covariance comes from its Jacobian). LEDs are found with
`camchain.vision.detect.detect_leds` and identified by their colours in image cyclic order
(R sees the back face from behind, like the chain's cameras; see `camchain.spec`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import OptimizeResult, least_squares
from scipy.spatial.transform import Rotation

from calib.boards import BoardDetection, BoardSpec, detect_board
from camchain.camera import CameraModel
from camchain.errors import CalibrationError
from camchain.geometry import invert_pose, make_pose, transform_points
from camchain.spec import LedColour, NodeSpec

log = logging.getLogger(__name__)

MIN_SHOTS = 3


@dataclass(frozen=True)
class BenchShot:
    """One node pose on the bench: the node camera's and the reference camera's image.

    Images are (H, W, 3) uint8 RGB (the reference image must show the lit LEDs).
    """

    name: str
    node_image: np.ndarray
    reference_image: np.ndarray


@dataclass(frozen=True)
class ShotMeasurement:
    name: str
    node_board: BoardDetection
    reference_board: BoardDetection
    leds_uv: np.ndarray  # (3, 2) LED centroids in R, in code order
    leds_sigma_px: np.ndarray  # (3,)


@dataclass(frozen=True)
class NodeCalibration:
    """The measured node and how well it is determined.

    Parameters
    ----------
    spec : the node in the node-spec format (node frame from `node_frame_from_leds`)
    leds_in_cam_m : (3, 3) LED positions in the node camera's optical frame, metres —
        the frame-free result (independent of the node-frame convention)
    leds_in_cam_sigma_m : (3, 3) 1-σ of each coordinate, metres
    shots_used, dropped : which shots went in, and which did not and why
    rms_px : RMS residual (px) of node-camera corners, reference corners and LEDs
    """

    spec: NodeSpec
    leds_in_cam_m: np.ndarray
    leds_in_cam_sigma_m: np.ndarray
    shots_used: tuple[str, ...]
    dropped: dict[str, str]
    rms_px: dict[str, float]

    def summary(self) -> dict:
        return {
            "shots_used": list(self.shots_used),
            "dropped": self.dropped,
            "rms_px": self.rms_px,
            "led_positions_in_node_m": self.spec.led_positions_in_node.tolist(),
            "node_from_cam": None if self.spec.node_from_cam is None else self.spec.node_from_cam.tolist(),
            "leds_in_cam_m": self.leds_in_cam_m.tolist(),
            "leds_in_cam_sigma_mm_max": float(1e3 * self.leds_in_cam_sigma_m.max()),
        }


# --- node frame ------------------------------------------------------------------------
def node_frame_from_leds(leds_in_cam: np.ndarray, nominal_leds_in_node: np.ndarray) -> np.ndarray:
    """node_from_cam (4, 4): the rigid motion that best maps the measured LEDs (in the
    camera frame) onto the design's LED positions (Kabsch: least squares, no scale)."""
    src_centre = leds_in_cam.mean(axis=0)
    dst_centre = nominal_leds_in_node.mean(axis=0)
    rotation, _ = Rotation.align_vectors(nominal_leds_in_node - dst_centre, leds_in_cam - src_centre)
    matrix = rotation.as_matrix()
    return make_pose(matrix, dst_centre - matrix @ src_centre)


def spec_from_leds_in_cam(leds_in_cam: np.ndarray, nominal: NodeSpec) -> NodeSpec:
    """A NodeSpec from LED positions in the camera frame, in the LED-fitted node frame."""
    node_from_cam = node_frame_from_leds(leds_in_cam, nominal.led_positions_in_node)
    return NodeSpec(
        led_positions_in_node=transform_points(node_from_cam, leds_in_cam),
        led_colours=nominal.led_colours,
        node_from_cam=node_from_cam,
        body_radius_m=nominal.body_radius_m,
        body_length_m=nominal.body_length_m,
        led_intensity=nominal.led_intensity,
    )


# --- measurement ------------------------------------------------------------------------
def identify_leds(blobs_uv: np.ndarray, blob_colours: Sequence[LedColour | None],
                  code: Sequence[LedColour]) -> np.ndarray | None:
    """Order three blobs as the node's LEDs, from their colours in image cyclic order.

    Seen from behind the back face, increasing LED angle about the node's +x runs with
    increasing image angle atan2(v − v̄, u − ū) (v down), whatever the camera's roll;
    the code has no rotational symmetry, so one cyclic shift matches. Returns (3, 2)
    in code order, or None.
    """
    if len(blobs_uv) != 3:
        return None
    centre = blobs_uv.mean(axis=0)
    order = np.argsort(np.arctan2(blobs_uv[:, 1] - centre[1], blobs_uv[:, 0] - centre[0]))
    letters = [blob_colours[k] for k in order]
    for shift in range(3):
        rolled = letters[shift:] + letters[:shift]
        if list(rolled) == list(code):
            return blobs_uv[np.roll(order, -shift)]
    return None


def _pnp(detection: BoardDetection, camera: CameraModel) -> np.ndarray:
    ok, rvec, tvec = cv2.solvePnP(
        detection.points_in_board, detection.pixels_uv, camera.K, camera.dist, flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok:
        raise CalibrationError("PnP on the board failed")
    return make_pose(cv2.Rodrigues(rvec)[0], tvec.ravel())


def measure_shots(
    shots: Sequence[BenchShot], board: BoardSpec, code: Sequence[LedColour]
) -> tuple[list[ShotMeasurement], dict[str, str]]:
    """Board corners in both images and the three LED centroids in the reference image."""
    from camchain.vision.detect import detect_leds

    measured, dropped = [], {}
    for shot in shots:
        node_board = detect_board(shot.node_image, board)
        reference_board = detect_board(shot.reference_image, board)
        if node_board is None or reference_board is None:
            which = "node" if node_board is None else "reference"
            dropped[shot.name] = f"board {board} not found in the {which} image"
            continue
        blobs = [b for b in detect_leds(shot.reference_image).blobs if b.colour is not None]
        # The node is the only light on the bench: its three LEDs are the brightest blobs.
        blobs = sorted(blobs, key=lambda b: -b.peak_dn)[:3]
        uv = np.array([b.uv_px for b in blobs]).reshape(-1, 2)
        ordered = identify_leds(uv, [b.colour for b in blobs], code)
        if ordered is None:
            letters = "".join(b.colour.letter for b in blobs)
            wanted = "".join(c.letter for c in code)
            dropped[shot.name] = f"LEDs not identified: found {len(blobs)} blobs {letters!r}, want code {wanted!r}"
            continue
        by_uv = {tuple(b.uv_px): b.sigma_px for b in blobs}
        sigma = np.array([max(by_uv[tuple(p)], 0.02) for p in ordered])
        measured.append(ShotMeasurement(shot.name, node_board, reference_board, ordered, sigma))
    return measured, dropped


def triangulate_rays(origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(3,) point nearest (least squares) to rays o_k + t d_k; (K, 3) each."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    projector = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    return np.linalg.solve(projector.sum(axis=0), np.einsum("kij,kj->i", projector, origins))


def _pose_params(pose: np.ndarray) -> np.ndarray:
    return np.concatenate([cv2.Rodrigues(pose[:3, :3])[0].ravel(), pose[:3, 3]])


def _pose_from(params: np.ndarray) -> np.ndarray:
    return make_pose(Rotation.from_rotvec(params[:3]).as_matrix(), params[3:6])


def _initial_leds(
    measured: Sequence[ShotMeasurement],
    cam_from_board: Sequence[np.ndarray],
    ref_from_board: Sequence[np.ndarray],
    reference_camera: CameraModel,
) -> list[np.ndarray]:
    """Linear start: each LED's rays from R, expressed in C's frame, triangulated; 3 × (3,) points, m."""
    leds0 = []
    for j in range(3):
        origins, directions = [], []
        for m, c_b, r_b in zip(measured, cam_from_board, ref_from_board):
            cam_from_ref = c_b @ invert_pose(r_b)
            ray = reference_camera.unproject(m.leds_uv[j : j + 1])[0]
            origins.append(cam_from_ref[:3, 3])
            directions.append(cam_from_ref[:3, :3] @ ray)
        leds0.append(triangulate_rays(np.array(origins), np.array(directions)))
    return leds0


def _bundle_residuals(
    measured: Sequence[ShotMeasurement],
    *,
    node_camera: CameraModel,
    reference_camera: CameraModel,
    corner_sigma_px: float,
    reference_fixed: bool,
    offset_ref: int,
    offset_leds: int,
) -> Callable[[np.ndarray], np.ndarray]:
    """x -> the bundle adjustment's weighted residuals, per shot: C's corners, R's corners, the LEDs in R."""

    def residuals(x: np.ndarray) -> np.ndarray:
        leds = x[offset_leds:].reshape(3, 3)
        out = []
        for k, m in enumerate(measured):
            c_b = _pose_from(x[6 * k : 6 * k + 6])
            r = 0 if reference_fixed else k
            r_b = _pose_from(x[offset_ref + 6 * r : offset_ref + 6 * r + 6])
            for det, cam, pose in ((m.node_board, node_camera, c_b), (m.reference_board, reference_camera, r_b)):
                uv = cam.project(transform_points(pose, det.points_in_board))
                out.append(((uv - det.pixels_uv) / corner_sigma_px).ravel())
            leds_in_ref = transform_points(r_b @ invert_pose(c_b), leds)
            uv = reference_camera.project(leds_in_ref)
            out.append(((uv - m.leds_uv) / m.leds_sigma_px[:, None]).ravel())
        return np.concatenate(out)

    return residuals


def _leds_sigma_m(solution: OptimizeResult) -> np.ndarray:
    """(3, 3) 1-σ of the LEDs (the last 9 parameters), m, from the Jacobian; NaN if it is singular."""
    dof = max(len(solution.fun) - len(solution.x), 1)
    variance_scale = float(solution.fun @ solution.fun) / dof
    jac = solution.jac
    try:
        cov = np.linalg.inv(jac.T @ jac)[-9:, -9:] * variance_scale
        sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None)).reshape(3, 3)
    except np.linalg.LinAlgError:
        sigma = np.full((3, 3), np.nan)
    return sigma


def calibrate_node(
    shots: Sequence[BenchShot],
    *,
    node_camera: CameraModel,
    reference_camera: CameraModel,
    board: BoardSpec,
    nominal: NodeSpec,
    corner_sigma_px: float = 0.1,
    reference_fixed: bool = True,
) -> NodeCalibration:
    """Measure the node's LEDs in its camera frame and build its NodeSpec.

    Parameters
    ----------
    shots : the bench shots (at least 3 usable)
    node_camera, reference_camera : calibrated models of C and R
    board : the printed board
    nominal : the node's design (LED colours in code order, body size; its LED
        positions define the node frame, `node_frame_from_leds`)
    corner_sigma_px : 1-σ of a board corner, weights corners against LED centroids
    reference_fixed : R did not move between shots (one R pose for all; the board's
        pose in R is then measured from every shot's corners together)
    """
    measured, dropped = measure_shots(shots, board, nominal.led_colours)
    if len(measured) < MIN_SHOTS:
        listing = "; ".join(f"{k}: {v}" for k, v in dropped.items()) or "none dropped"
        raise CalibrationError(f"need {MIN_SHOTS} usable bench shots, got {len(measured)} ({listing})")
    cam_from_board = [_pnp(m.node_board, node_camera) for m in measured]
    ref_from_board = [_pnp(m.reference_board, reference_camera) for m in measured]
    leds0 = _initial_leds(measured, cam_from_board, ref_from_board, reference_camera)
    count = len(measured)
    ref_poses = 1 if reference_fixed else count
    if reference_fixed:  # one R pose for all shots: start from the best-fitting shot's
        ref_from_board = [ref_from_board[int(np.argmax([len(m.reference_board) for m in measured]))]] * count
    x0 = np.concatenate(
        [_pose_params(c) for c in cam_from_board]
        + [_pose_params(r) for r in ref_from_board[:ref_poses]]
        + [np.ravel(leds0)]
    )
    offset_ref = 6 * count
    offset_leds = offset_ref + 6 * ref_poses
    residuals = _bundle_residuals(
        measured, node_camera=node_camera, reference_camera=reference_camera, corner_sigma_px=corner_sigma_px,
        reference_fixed=reference_fixed, offset_ref=offset_ref, offset_leds=offset_leds,
    )
    solution = least_squares(residuals, x0, method="lm", x_scale="jac")
    if not solution.success or not np.all(np.isfinite(solution.x)):
        raise CalibrationError(f"node bundle adjustment failed: {solution.message}")
    leds = solution.x[offset_leds:].reshape(3, 3)
    sigma = _leds_sigma_m(solution)
    final = residuals(solution.x)
    rms = _split_rms(final, measured, corner_sigma_px)
    spec = spec_from_leds_in_cam(leds, nominal)
    return NodeCalibration(spec, leds, sigma, tuple(m.name for m in measured), dropped, rms)


def _split_rms(weighted: np.ndarray, measured: Sequence[ShotMeasurement], corner_sigma_px: float) -> dict[str, float]:
    node, ref, led = [], [], []
    offset = 0
    for m in measured:
        n1, n2 = 2 * len(m.node_board), 2 * len(m.reference_board)
        node.append(weighted[offset : offset + n1] * corner_sigma_px)
        ref.append(weighted[offset + n1 : offset + n1 + n2] * corner_sigma_px)
        led.append(weighted[offset + n1 + n2 : offset + n1 + n2 + 6] * np.repeat(m.leds_sigma_px, 2))
        offset += n1 + n2 + 6

    def rms(parts: list[np.ndarray]) -> float:
        values = np.concatenate(parts).reshape(-1, 2)
        return float(np.sqrt(np.mean(np.sum(values**2, axis=1))))

    return {"node_corners": rms(node), "reference_corners": rms(ref), "leds": rms(led)}


def compare_with_truth(calibration: NodeCalibration, truth: NodeSpec, nominal: NodeSpec) -> dict[str, float]:
    """Errors of a node calibration against a known node (simulation), in millimetres
    and degrees.

    ``leds_in_cam_mm``: LED position errors in the node camera's frame (frame-free).
    ``leds_in_node_mm``, ``camera_position_mm``, ``camera_rotation_deg``: in the node
    frame, the truth being put in the same LED-fitted frame (`spec_from_leds_in_cam`).
    """
    from camchain.geometry import rotation_angle_rad

    if truth.node_from_cam is None or calibration.spec.node_from_cam is None:
        raise CalibrationError("both specs need a camera to compare")
    true_in_cam = transform_points(invert_pose(truth.node_from_cam), truth.led_positions_in_node)
    canonical = spec_from_leds_in_cam(true_in_cam, nominal)
    led_cam = np.linalg.norm(calibration.leds_in_cam_m - true_in_cam, axis=1)
    led_node = np.linalg.norm(calibration.spec.led_positions_in_node - canonical.led_positions_in_node, axis=1)
    est, ref = calibration.spec.node_from_cam, canonical.node_from_cam
    assert ref is not None
    return {
        "leds_in_cam_mm_max": float(1e3 * led_cam.max()),
        "leds_in_cam_mm_rms": float(1e3 * np.sqrt(np.mean(led_cam**2))),
        "leds_in_node_mm_max": float(1e3 * led_node.max()),
        "camera_position_mm": float(1e3 * np.linalg.norm(est[:3, 3] - ref[:3, 3])),
        "camera_rotation_deg": float(np.degrees(rotation_angle_rad(est[:3, :3].T @ ref[:3, :3]))),
        "leds_in_cam_sigma_mm_max": float(1e3 * calibration.leds_in_cam_sigma_m.max()),
    }
