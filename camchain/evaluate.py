"""Score a solved chain against ground truth and build the ``camchain.result/1`` record.

Ground truth enters here only: after the estimate is made.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from camchain.frames import ChainTruth
from camchain.geometry import quat_wxyz_from_matrix, rotation_angle_rad
from camchain.pipeline import Localisation

RESULT_SCHEMA = "camchain.result/1"
#: χ²(3) at 99.73 %: the 3-dof equivalent of "within 3σ" for a position error.
CHI2_3DOF_3SIGMA = 14.16


@dataclass(frozen=True)
class NodeScore:
    node_id: int
    position_error_m: float | None
    rotation_error_deg: float | None
    position_sigma_m: float | None  # sqrt of the trace of the world position covariance


def score_nodes(localisation: Localisation, truth: ChainTruth) -> list[NodeScore]:
    """Per node: position and rotation error of the estimate, and its stated σ."""
    scores = []
    est = localisation.estimate
    for k in range(len(truth.world_from_node)):
        pose = est.world_from_node.get(k)
        if pose is None:
            scores.append(NodeScore(k, None, None, None))
            continue
        true_pose = truth.world_from_node[k]
        pos_err = float(np.linalg.norm(pose[:3, 3] - true_pose[:3, 3]))
        rot_err = float(np.degrees(rotation_angle_rad(pose[:3, :3].T @ true_pose[:3, :3])))
        sigma = float(np.sqrt(np.trace(est.position_cov_world[k])))
        scores.append(NodeScore(k, pos_err, rot_err, sigma))
    return scores


def position_nees(error_m: np.ndarray, covariance_m2: np.ndarray) -> float:
    """Normalised estimation error squared eᵀ Σ⁻¹ e of a (3,) position error against its
    (3, 3) stated covariance (Bar-Shalom, Li & Kirubarajan 2001, §5.4): χ²(3)-distributed,
    mean 3, when the σ is honest."""
    e = np.asarray(error_m, dtype=float).reshape(3)
    try:
        return float(e @ np.linalg.solve(np.asarray(covariance_m2, dtype=float), e))
    except np.linalg.LinAlgError:
        return float("inf")


def robot_verdict(error_m: float | None, nees: float | None, status: str = "") -> str:
    """"lost" (no estimate), "flagged" (the localiser says its chain contradicts
    itself), "ok" (within 3σ: NEES below χ²(3) at 99.73 %) or "CONFIDENT WRONG" (the
    stated σ does not cover the error)."""
    if error_m is None or nees is None:
        return "lost"
    if status.startswith("inconsistent"):
        return "flagged"
    return "ok" if nees <= CHI2_3DOF_3SIGMA else "CONFIDENT WRONG"


def _pose_record(pose: np.ndarray) -> dict[str, list[float]]:
    return {"t_m": [float(v) for v in pose[:3, 3]], "quat_wxyz": [float(v) for v in quat_wxyz_from_matrix(pose[:3, :3])]}


def build_result(
    config: dict[str, Any],
    localisation: Localisation,
    truth: ChainTruth | None,
    timings_s: dict[str, float],
    truth_reasons: dict[tuple[int, int], str] | None = None,
    extra: dict[str, Any] | None = None,
    truth_leds_visible: dict[tuple[int, int], int] | None = None,
) -> dict[str, Any]:
    """The result.json record (schema ``camchain.result/1``).

    Every link's ``reason`` is the localiser's own. A simulator may add, for scoring
    only, ``truth_reasons`` (its account of why a link cannot be measured, kept as
    ``truth_reason``) and ``truth_leds_visible`` ((camera, node) -> how many of the
    node's LEDs were really in the image): a triplet identified for a node none of whose
    LEDs was in the image is a *false triplet* (``false_triplet`` on the link, counted
    in ``false_triplets``).
    """
    est = localisation.estimate
    scores = score_nodes(localisation, truth) if truth is not None else None
    robot_id = max(est.status)
    nodes = _node_records(localisation, truth, scores)
    links = _link_records(localisation, truth_reasons, truth_leds_visible)
    robot_pose = est.world_from_node.get(robot_id)
    nees = None
    if truth is not None and robot_pose is not None:
        nees = position_nees(robot_pose[:3, 3] - truth.world_from_node[robot_id][:3, 3], est.position_cov_world[robot_id])
    robot = {
        "id": robot_id,
        "truth_m": [float(v) for v in truth.world_from_node[robot_id][:3, 3]] if truth is not None else None,
        "estimate_m": [float(v) for v in robot_pose[:3, 3]] if robot_pose is not None else None,
        "error_m": scores[robot_id].position_error_m if scores else None,
        "sigma_m": float(np.sqrt(np.trace(est.position_cov_world[robot_id]))) if robot_pose is not None else None,
        "nees": nees,
        "status": est.status[robot_id],
        "verdict": robot_verdict(scores[robot_id].position_error_m, nees, est.status[robot_id]) if scores else None,
    }
    result = {
        "schema": RESULT_SCHEMA,
        "config": config,
        "robot": robot,
        "nodes": nodes,
        "links": links,
        "failed_frames": {str(k): v for k, v in localisation.failed_frames.items()},
        "false_triplets": (_false_triplets(links) if truth_leds_visible is not None else None),
        "detections": detection_records(localisation),
        "timings_s": {k: float(v) for k, v in timings_s.items()},
    }
    if extra:
        result.update(extra)
    return result


def _node_records(
    localisation: Localisation, truth: ChainTruth | None, scores: list[NodeScore] | None
) -> list[dict[str, Any]]:
    """result["nodes"]: per node its truth, estimate (pose, σ, covariance), error, status
    and the cameras whose views of it were used."""
    est = localisation.estimate
    nodes = []
    for k in sorted(est.status):
        pose = est.world_from_node.get(k)
        record: dict[str, Any] = {"id": k}
        if truth is not None:
            record["truth"] = _pose_record(truth.world_from_node[k])
        record["estimate"] = None
        if pose is not None:
            cov = est.position_cov_world[k]
            record["estimate"] = {
                **_pose_record(pose),
                "position_sigma_m": [float(np.sqrt(max(cov[a, a], 0.0))) for a in range(3)],
                "covariance_rot_trans": [[float(v) for v in row] for row in est.covariance[k]],
            }
        record["error_m"] = scores[k].position_error_m if scores else None
        record["rotation_error_deg"] = scores[k].rotation_error_deg if scores else None
        record["status"] = est.status[k]
        record["seen_by"] = sorted(r.from_id for r in localisation.links if r.to_id == k and r.used)
        nodes.append(record)
    return nodes


def _link_records(
    localisation: Localisation,
    truth_reasons: dict[tuple[int, int], str] | None,
    truth_leds_visible: dict[tuple[int, int], int] | None,
) -> list[dict[str, Any]]:
    """result["links"]: every candidate link, the localiser's reason, and (simulated
    runs) the simulator's account beside it."""
    links = []
    for r in sorted(localisation.links, key=lambda r: (r.from_id, r.to_id)):
        entry: dict[str, Any] = {
            "from": r.from_id,
            "to": r.to_id,
            "leds_detected": int(r.leds_detected),
            "triplet_candidates": int(r.candidates),
            "used": bool(r.used),
            "reason": r.reason,
        }
        if truth_reasons is not None:
            entry["truth_reason"] = truth_reasons.get((r.from_id, r.to_id), "")
        if truth_leds_visible is not None:
            visible = int(truth_leds_visible.get((r.from_id, r.to_id), 0))
            entry["truth_leds_visible"] = visible
            entry["false_triplet"] = bool(r.candidates > 0 and visible == 0)
        if r.solution is not None:
            entry["range_m"] = float(np.linalg.norm(r.solution.node_i_from_node_j[:3, 3]))
            entry["pnp_solutions"] = r.solution.candidates
            entry["pnp_plausible"] = r.solution.plausible
        links.append(entry)
    return links


def detection_records(localisation: Localisation) -> dict[str, Any]:
    """result["detections"], compact: per camera (its node id as the key) every LED blob
    it found, ``uv_px`` (centroid, pixels, 0.01 px), ``colours`` (one letter per blob: the
    channel it was found in, R, G, B or - ), and the ``triplets`` it identified (``node``
    and the indices of its three ``blobs``, in the node's LED order)."""
    out: dict[str, Any] = {}
    for cam_id in sorted(localisation.detections):
        blobs = localisation.detections[cam_id].blobs
        out[str(cam_id)] = {
            "uv_px": [[round(float(b.uv_px[0]), 2), round(float(b.uv_px[1]), 2)] for b in blobs],
            "colours": "".join(b.colour.letter if b.colour is not None else "-" for b in blobs),
            "triplets": [{"node": int(t.node_id), "blobs": [int(i) for i in t.blob_index]}
                         for t in localisation.triplets.get(cam_id, [])],
        }
    return out


def _false_triplets(links: list[dict[str, Any]]) -> dict[str, int]:
    """False triplets: identified (their colour code read) for a node none of whose LEDs
    was in the image; how many of them the solve used."""
    false = [ln for ln in links if ln.get("false_triplet")]
    return {"identified": len(false), "used": sum(1 for ln in false if ln["used"])}


def _reason_key(reason: str) -> str:
    """The table's group of an unused link's reason: its text up to a comma or a '('."""
    if reason.startswith("frame failed"):
        return "frame failed"
    return reason.split(" (")[0].split(",")[0] or "unused"


def _metres(value: float | None) -> str:
    return "unobservable" if value is None else f"{value:.3f} m"


def format_table(result: dict[str, Any]) -> str:
    """A short human-readable table: per node, who saw it, its error, its σ."""
    lines = [f"{'node':>4}  {'status':<12} {'seen by':<16} {'error m':>8} {'σ m':>8}"]
    for node in result["nodes"]:
        est = node["estimate"]
        sigma = f"{np.linalg.norm(est['position_sigma_m']):8.3f}" if est else f"{'-':>8}"
        err = f"{node['error_m']:8.3f}" if node.get("error_m") is not None else f"{'-':>8}"
        seen = ",".join(str(s) for s in node["seen_by"]) or "-"
        status = node["status"].split(" (")[0] if node["status"].startswith("inconsistent") else node["status"]
        lines.append(f"{node['id']:>4}  {status:<12} {seen:<16} {err} {sigma}")
    used = sum(1 for ln in result["links"] if ln["used"])
    lines.append(f"links used: {used} of {len(result['links'])} candidates")
    reasons: dict[str, int] = {}
    for ln in result["links"]:
        if not ln["used"]:
            key = _reason_key(ln["reason"])
            reasons[key] = reasons.get(key, 0) + 1
    if reasons:
        lines.append("unused links: " + ", ".join(f"{v} {k}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])))
    false = result.get("false_triplets")
    if false:
        lines.append(f"false triplets (scored against the simulator): {false['identified']} identified for a node "
                     f"none of whose LEDs was in the image, {false['used']} of them used")
    failed = {k: v for k, v in result.get("failed_frames", {}).items() if v != "no frame"}
    missing = [k for k, v in result.get("failed_frames", {}).items() if v == "no frame"]
    if missing:
        lines.append(f"no frame from camera(s): {', '.join(missing)}")
    for node, why in failed.items():
        lines.append(f"frame of camera {node} failed: {why}")
    robot = result["robot"]
    if robot["estimate_m"] is None:
        lines.append(f"robot (node {robot['id']}): NOT LOCALISED — the chain does not reach it")
    elif str(robot.get("status", "")).startswith("inconsistent"):
        err = f"; error {robot['error_m']:.3f} m" if robot["error_m"] is not None else ""
        lines.append(f"robot (node {robot['id']}): NOT VOUCHED FOR — {robot['status']}; "
                     f"stated 1-σ {robot['sigma_m']:.3f} m{err}")
    elif robot["error_m"] is not None:
        nees = f", NEES {robot['nees']:.1f}: {robot['verdict']}" if robot.get("nees") is not None else ""
        lines.append(
            f"robot (node {robot['id']}): position error {robot['error_m']:.3f} m "
            f"(stated 1-σ {robot['sigma_m']:.3f} m{nees})"
        )
        bound = result.get("bound") or {}
        if "robot_with_priors_m" in bound:
            lines.append(f"Cramér–Rao bound of the robot (same detections, √trace): {_metres(bound['robot_with_priors_m'])} "
                         f"with the priors in use, {_metres(bound['robot_pixels_only_m'])} from the pixels only")
    else:
        xyz = ", ".join(f"{v:.3f}" for v in robot["estimate_m"])
        lines.append(f"robot (node {robot['id']}): estimate ({xyz}) m, stated 1-σ {robot['sigma_m']:.3f} m")
    flex = result.get("flex") or {}
    if flex.get("error_m") is not None and "draws" in flex:
        lines.append(
            f"flex-sensor chain on the same tether (method {flex['method']} {flex['method_name']}, best of 4; "
            f"{flex['draws']} draws of σ {flex['sigma_deg']:.2f}° noise): RMS end-point error "
            f"{flex['error_m']:.2f} m (median {flex['median_error_m']:.2f}, 10–90 % "
            f"{flex['p10_error_m']:.2f}–{flex['p90_error_m']:.2f} m; {flex['model_error_m']:.2f} m noise-free)"
        )
    return "\n".join(lines)
