"""Incremental, consensus-based start for the chain solve (robust to bad links).

Cameras look forward, so node j's pose is predicted by every link (i, j) with i < j
from node i's pose, once node i is placed. Walking the chain from the base, each node
is placed by the largest set of links whose predicted positions agree (every P3P
alternative of a link is a candidate), links outside that set are rejected as
inconsistent with the other views of the node, and the node starts from the agreeing
prediction of the nearest camera. This is RANSAC-style voting on a chain (Fischler &
Bolles 1981): a wrong link is outvoted where the node has several views, and a node
with a single view keeps it. It costs O(links) and gives the global solve a start in
the right basin, which a 120-node chain composed along single paths does not have.

A link's position is good, but a face-on triplet's tilt is not (its stated σ is several
degrees, and on hardware with calibration error the chosen root was measured 17° off on
held-out shape 104): composed along the chain, those tilts put the start tens of
degrees and metres out, where the solve's robust bend prior can no longer pull it back.
So each placed node's axis is also pulled towards the smooth-bend prediction (node i's
axis reflected about the chord, `camchain.graph.tether_prior`), by the precision-weighted
mean of the two (a one-step Kalman update of the tilt), its roll kept from the link.

The position vote cannot see a face-on triplet's mirror ambiguity: seen obliquely, its
two P3P roots put node j at the same place, tilted apart by tens of degrees, and only
the smooth-bend prior chose between them — wrongly where the tether kinks (at a wall).
The tilt decides what node j's own camera sees: under the wrong tilt its views of the
nodes ahead land metres from where the cameras behind it see them. So after the
position vote, the node's tilt is voted too (`_orient`): each root of each agreeing
link is a hypothesis, supported by the agreeing links with a root of the same tilt and
by the links out of node j whose predictions of a node ahead agree with another
camera's; the prior's own choice wins ties.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camchain.geometry import rotation_from_rotvec
from camchain.graph.solve import LINK_MIN_SIGMA_ROT_RAD, Link

# Predictions of one node from different cameras agree when their positions are closer
# than this: a base tolerance plus a share of the range, since a camera's small
# orientation error (a few degrees) moves what it sees by range × angle.
GATE_BASE_M = 0.08
GATE_PER_M = 0.08
# Two roots' tilts (node j's axis in the world) are one hypothesis when the angle between
# them is within χ²(2 dof, 99.9 %) of their stated tilt variances plus the solve's floor
# (`LINK_MIN_SIGMA_ROT_RAD`) each: the axis direction has two degrees of freedom.
TILT_CHI2_2DOF = 13.82


@dataclass
class ConsensusStart:
    """world_from_node: initial poses; links: kept links (with the chosen alternative);
    rejected: (from, to) -> reason."""

    world_from_node: dict[int, np.ndarray]
    links: list[Link]
    rejected: dict[tuple[int, int], str]


def consensus_start(
    node_count: int, links: list[Link], world_from_base: np.ndarray, bend_sigma_rad: float | None = None,
) -> ConsensusStart:
    """Place nodes 1..N−1 in order by voting among the links into each; with
    ``bend_sigma_rad`` (the bend prior's σ per span) each node's tilt is fused with the
    smooth-bend prediction (`bend_fused_start`).

    A vote is local, and one wrong link that wins it (a triplet with another node's LED,
    alone into its node) makes every later view from the cameras behind it disagree with
    the chain it starts, so they are rejected and the wrong link stands. So the walk is
    also judged as a whole, RANSAC-style by the links it keeps: for each contested node
    the vote is run again with that node's winners banned, and a walk that keeps more
    links replaces it, until none does."""
    into: dict[int, list[Link]] = {}
    for link in links:
        if link.from_id < link.to_id:
            into.setdefault(link.to_id, []).append(link)
    best = _walk(node_count, into, world_from_base, bend_sigma_rad, frozenset())
    tried: set[frozenset[tuple[int, int]]] = set()
    improved = True
    while improved:
        improved = False
        for j in sorted(best.contested):
            banned = best.banned | best.winners[j]
            if banned in tried:
                continue
            tried.add(banned)
            other = _walk(node_count, into, world_from_base, bend_sigma_rad, banned)
            if len(other.start.links) > len(best.start.links):
                best, improved = other, True
                break
    return best.start


@dataclass
class _Walk:
    """One walk of the vote: the start, each node's winning links, the nodes where a
    link was outvoted, and the links banned from this walk."""

    start: ConsensusStart
    winners: dict[int, frozenset[tuple[int, int]]]
    contested: set[int]
    banned: frozenset[tuple[int, int]]


def _walk(
    node_count: int, into: dict[int, list[Link]], world_from_base: np.ndarray, bend_sigma_rad: float | None,
    banned: frozenset[tuple[int, int]],
) -> _Walk:
    """Vote node by node from the base, without the ``banned`` links."""
    placed: dict[int, np.ndarray] = {0: world_from_base}
    kept: list[Link] = []
    rejected: dict[tuple[int, int], str] = {key: "rejected: its node's vote is outvoted down the chain"
                                           for key in banned}
    winners: dict[int, frozenset[tuple[int, int]]] = {}
    contested: set[int] = set()
    for j in range(1, node_count):
        live = [ln for ln in into.get(j, []) if ln.from_id in placed and (ln.from_id, ln.to_id) not in banned]
        chosen = _vote(j, live, placed)
        if not chosen:
            continue
        chosen = _orient(j, chosen, into, placed, banned)
        nearest = min(chosen, key=lambda c: (c[0].ambiguous, j - c[0].from_id))
        placed[j] = nearest[3] if bend_sigma_rad is None else bend_fused_start(
            placed[nearest[0].from_id], nearest[3], nearest[2], bend_sigma_rad * (j - nearest[0].from_id) ** 2)
        chosen_links = {(c[0].from_id, c[0].to_id): c for c in chosen}
        winners[j] = frozenset(chosen_links)
        for link in live:
            key = (link.from_id, link.to_id)
            if key in chosen_links:
                _, pose, cov, _ = chosen_links[key]
                kept.append(Link(link.from_id, link.to_id, pose, cov, link.alternatives, link.ambiguous))
            else:
                rejected[key] = f"rejected: disagrees with the other {len(chosen)} view(s) of node {j}"
                contested.add(j)
    return _Walk(ConsensusStart(placed, kept, rejected), winners, contested, banned)


def _vote(j: int, live: list[Link], placed: dict[int, np.ndarray]) -> list[tuple]:
    """The largest set of (link, alternative pose, covariance, predicted world pose)
    whose predicted positions of node j agree, one alternative per link."""
    candidates = []
    for link in live:
        alts = link.alternatives or ((link.node_i_from_node_j, link.covariance),)
        for pose, cov in alts:
            candidates.append((link, pose, cov, placed[link.from_id] @ pose))
    best_support: list[int] = []
    best_key = None
    for link_a, _, _, pred_a in candidates:
        support = []
        used_links = set()
        for b, (link_b, _, _, pred_b) in enumerate(candidates):
            gate = GATE_BASE_M + GATE_PER_M * (
                np.linalg.norm(link_a.node_i_from_node_j[:3, 3]) + np.linalg.norm(link_b.node_i_from_node_j[:3, 3])
            )
            key_b = (link_b.from_id, link_b.to_id)
            if key_b in used_links:
                continue
            if np.linalg.norm(pred_a[:3, 3] - pred_b[:3, 3]) < gate:
                support.append(b)
                used_links.add(key_b)
        # More agreeing links wins; then one whose triplet was unambiguous; then the
        # nearer camera (better position).
        key = (len(support), not link_a.ambiguous, -(j - link_a.from_id))
        if best_key is None or key > best_key:
            best_key, best_support = key, support
    return [candidates[b] for b in best_support]


def _orient(
    j: int, chosen: list[tuple], into: dict[int, list[Link]], placed: dict[int, np.ndarray],
    banned: frozenset[tuple[int, int]],
) -> list[tuple]:
    """The agreeing links of node j (`_vote`), each with its root of the tilt that most
    links support: the agreeing links with a root of that tilt, and the links out of node
    j whose predictions of a node ahead agree with another placed camera's (the mirror
    root turns those by tens of degrees: metres at range). Ties keep the prior's roots
    (alternatives[0] of the nearest camera's link). Unchanged when no link has a second
    root."""
    if all(len(c[0].alternatives) < 2 for c in chosen):
        return chosen
    roots = [[(pose, cov, placed[c[0].from_id] @ pose) for pose, cov in (c[0].alternatives or ((c[1], c[2]),))]
             for c in chosen]
    ahead = _views_ahead(j, into, placed, banned)
    nearest = min(range(len(chosen)), key=lambda n: (chosen[n][0].ambiguous, j - chosen[n][0].from_id))
    hypotheses = []  # (key, picks)
    for n, link_roots in enumerate(roots):
        for rank, (_, cov_h, world_h) in enumerate(link_roots):
            picks = [_same_tilt(world_h, cov_h, mine) for mine in roots]
            support = sum(p is not None for p in picks) + _ahead_support(world_h, ahead)
            hypotheses.append(((support, rank == 0 and n == nearest, rank == 0), picks))
    picks = max(hypotheses, key=lambda h: h[0])[1]  # first of equals: the prior's order
    # (Covering a tied mirror root in the link's covariance, Σ + ½δδᵀ, was tried: the
    # per-LED refinement's marginals ignore it, and with it the streaming smoother put
    # dynamic seed 30's robot 78 m off, its mounts self-calibrated to 1.8°.)
    return [c if p is None else (c[0], *roots[m][p]) for m, (c, p) in enumerate(zip(chosen, picks))]


def _same_tilt(world_h: np.ndarray, cov_h: np.ndarray, link_roots: list[tuple]) -> int | None:
    """Index of the root of ``link_roots`` (pose, covariance, world pose) whose axis is
    nearest hypothesis ``world_h``'s, if within the tilt gate (`TILT_CHI2_2DOF`)."""
    var_h = max(cov_h[1, 1], cov_h[2, 2])
    best, best_angle = None, np.inf
    for k, (_, cov, world) in enumerate(link_roots):
        angle = float(np.arccos(np.clip(world_h[:3, 0] @ world[:3, 0], -1.0, 1.0)))
        var = var_h + max(cov[1, 1], cov[2, 2]) + 2.0 * LINK_MIN_SIGMA_ROT_RAD**2
        if angle**2 < TILT_CHI2_2DOF * var and angle < best_angle:
            best, best_angle = k, angle
    return best


def _views_ahead(
    j: int, into: dict[int, list[Link]], placed: dict[int, np.ndarray], banned: frozenset[tuple[int, int]],
) -> list[tuple[Link, list[tuple[np.ndarray, float]]]]:
    """Each link out of node j with the poses (world) that the placed cameras other
    than j predict for its node, and their ranges (m)."""
    out = []
    for m in range(j + 1, max(into, default=0) + 1):
        mine = [ln for ln in into.get(m, []) if ln.from_id == j and (j, m) not in banned]
        others = [(placed[ln.from_id] @ ln.node_i_from_node_j, float(np.linalg.norm(ln.node_i_from_node_j[:3, 3])))
                  for ln in into.get(m, []) if ln.from_id in placed and ln.from_id != j
                  and (ln.from_id, ln.to_id) not in banned]
        if mine and others:
            out.append((mine[0], others))
    return out


def _ahead_support(world_from_j: np.ndarray, ahead: list[tuple[Link, list[tuple[np.ndarray, float]]]]) -> int:
    """How many nodes ahead node j's camera, at ``world_from_j``, sees where another
    camera does (the position gate of `_vote`)."""
    count = 0
    for link, others in ahead:
        predicted = world_from_j @ link.node_i_from_node_j
        reach = float(np.linalg.norm(link.node_i_from_node_j[:3, 3]))
        count += any(np.linalg.norm(predicted[:3, 3] - other[:3, 3]) < GATE_BASE_M + GATE_PER_M * (reach + other_reach)
                     for other, other_reach in others)
    return count


def bend_fused_start(
    world_from_i: np.ndarray, world_from_j: np.ndarray, covariance: np.ndarray, bend_sigma_rad: float
) -> np.ndarray:
    """Node j's pose predicted by a link, its axis moved towards node i's axis reflected
    about their chord by the weight σ_link²/(σ_link² + σ_bend²) per tilt axis (node j's
    y and z; ``covariance`` is the link's, tangent order ω, v in node j's frame)."""
    x_i = world_from_i[:3, 0]
    chord = world_from_j[:3, 3] - world_from_i[:3, 3]
    length = float(np.linalg.norm(chord))
    if length < 1e-9:
        return world_from_j
    chord /= length
    predicted = 2.0 * float(chord @ x_i) * chord - x_i
    rotation = world_from_j[:3, :3]
    x_j = rotation[:, 0]
    axis = np.cross(x_j, predicted)
    angle = float(np.arctan2(np.linalg.norm(axis), float(x_j @ predicted)))
    if angle < 1e-12:
        return world_from_j
    # The minimal turn taking x_j onto the prediction, in node j's frame (no roll).
    turn = rotation.T @ (axis / np.linalg.norm(axis) * angle)
    link_var = np.diag(covariance)[1:3]
    gain = link_var / (link_var + bend_sigma_rad**2)
    turn[1:3] *= gain
    turn[0] = 0.0
    fused = world_from_j.copy()
    fused[:3, :3] = rotation @ rotation_from_rotvec(turn)
    return fused
