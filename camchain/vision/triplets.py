"""Group detected LED blobs into triplets: which node, and which blob is which LED.

A triplet candidate is three coloured blobs whose triangle has the right shape (the
LEDs form an isosceles triangle, sides 53/32/32 mm, whose longest-to-shortest side ratio
tilt stretches to at most ``max_side_ratio``),
no other blob inside it, a size that puts it at a range the tether allows
(range ≤ k·spacing·(1 + slack) for the k-th node ahead: a chord is never longer than
its arc), and colours, read in image cyclic order, that spell the code of one of the
next four nodes (see `camchain.spec`). The cyclic order fixes the correspondence.

What depends on the node design is derived from the spec's LED positions: the image
order (fixed for a face-on triangle, either for one seen from both sides of its
plane), the triangle's size (its shadow along the node axis), and whether nothing can
show inside the triangle (only when the node's body covers it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camchain import constants
from camchain.camera import CameraModel
from camchain.errors import ConfigError, DetectionError
from camchain.vision.detect import FrameDetections, LedBlob
from camchain.vision.pnp import MAX_FACING_ANGLE_RAD
from camchain.spec import ChainSpec, LedColour, led_axis_distance_m


INSIDE_BLOB_RELATIVE_PEAK = 0.33


@dataclass(frozen=True)
class TripletConfig:
    max_side_ratio: float = 2.6
    range_slack: float = 0.15
    range_margin_m: float = 0.25
    neighbours: int = 8
    brightness_weight: float = 0.15
    # The range pre-gate's spec side: the median of the three, as the image's (True), or
    # the mean (False, the default: it guesses every range 22–24 % too far and so refuses
    # oblique views 2–4 spans ahead, whose mirror P3P root the bend prior picks; with the
    # mirror test of camchain.graph.mirror the median was better on dynamic seeds 1–10,
    # see the README, "Mirror roots in the refinement").
    median_side: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.neighbours, bool) or not isinstance(self.neighbours, (int, np.integer)) \
                or self.neighbours < 2:
            raise ConfigError(f"TripletConfig.neighbours must be a whole number >= 2, got {self.neighbours!r}")
        for name in ("max_side_ratio", "range_slack", "range_margin_m", "brightness_weight"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.number)) or not np.isfinite(value) or value < 0:
                raise ConfigError(f"TripletConfig.{name} must be a finite number >= 0, got {value!r}")
        if self.max_side_ratio < 1.0:
            raise ConfigError(f"TripletConfig.max_side_ratio must be >= 1, got {self.max_side_ratio}")


@dataclass(frozen=True)
class Triplet:
    """Three blobs identified as the LEDs of ``node_id``, in the node's LED order.

    blob_index : (3,) indices into FrameDetections.blobs
    uv_px : (3, 2) centroids, pixels
    sigma_px : (3,) centroid noise, pixels
    range_guess_m : range implied by the triangle's size (pinhole, no tilt)
    score : lower is better (shape quality)
    competitors : how many other candidates claimed the same node
    """

    node_id: int
    blob_index: tuple[int, int, int]
    uv_px: np.ndarray
    sigma_px: np.ndarray
    range_guess_m: float
    score: float
    competitors: int = 0


def image_order_sign(chain: ChainSpec, node_id: int) -> float:
    """Sign of the image-plane cross product of the LEDs in code order, seen from behind.

    Computed, not assumed: the nominal view of a node's back face from one spacing
    behind, along its axis, through the node camera's mounting rotation.
    """
    spec = chain.nodes[node_id]
    cam_rotation = chain.nodes[0].node_from_cam[:3, :3]
    leds = spec.led_positions_in_node
    points_in_cam = (leds - [-chain.spacing_m, 0.0, 0.0]) @ cam_rotation  # R^T·(p − c)
    uv = points_in_cam[:, :2] / points_in_cam[:, 2:3]
    return float(np.sign(_cross(uv[1] - uv[0], uv[2] - uv[0])))


def image_order_signs(chain: ChainSpec, node_id: int) -> tuple[float, ...]:
    """Every sign the image cross product of the LEDs (in code order) can take in a
    plausible view: ``(image_order_sign,)`` when it cannot flip, else both.

    A planar triangle's image orientation flips only when the camera crosses the
    triangle's plane. The camera sees the LEDs from within ``MAX_FACING_ANGLE_RAD`` of
    the node's −x (they face the base), so the order is fixed iff the triangle's normal
    is within 90° − that angle of the node axis: true for a face-on ring, false when
    one LED is set forward along the axis (then P3P and the chain decide).
    """
    leds = chain.nodes[node_id].led_positions_in_node
    normal = np.cross(leds[1] - leds[0], leds[2] - leds[0])
    cos_axis = abs(normal[0]) / np.linalg.norm(normal)
    nominal = image_order_sign(chain, node_id)
    if np.arccos(np.clip(cos_axis, -1.0, 1.0)) <= np.pi / 2 - MAX_FACING_ANGLE_RAD:
        return (nominal,)
    return (nominal, -nominal)


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _led_side_m(chain: ChainSpec, node_id: int, median: bool = False) -> float:
    """Mean (or ``median``) side of the LED triangle as seen along the node's axis (its
    (y, z) shadow).

    What sets the triangle's size in the image of a camera behind the node: an LED set
    forward along the axis adds to its 3D sides, not to its image (for a face-on
    layout the two are the same). The image side it is compared with is the median: the
    mean puts the range guess 22–24 % too far (`TripletConfig.median_side`)."""
    leds_yz = chain.nodes[node_id].led_positions_in_node[:, 1:]
    sides = [np.linalg.norm(leds_yz[a] - leds_yz[b]) for a, b in ((0, 1), (1, 2), (2, 0))]
    return float(np.median(sides) if median else np.mean(sides))


def triplet_candidates(
    detections: FrameDetections,
    camera: CameraModel,
    chain: ChainSpec,
    camera_node_id: int,
    config: TripletConfig | None = None,
    refused: dict[int, tuple[float, float]] | None = None,
) -> list[Triplet]:
    """Every blob triple that could be a triplet of one of the next four nodes.

    A camera id not in the chain raises `ConfigError`; blobs that no detector makes
    (non-finite centroid, σ or peak) raise `DetectionError`. ``refused``, if given, is
    filled with node -> (nearest range guess, reach), m, for the nodes whose code a
    triangle spelled but that the size pre-gate refused as too small to be within reach,
    so a link's report can say so.
    """
    cfg = config or TripletConfig()
    if isinstance(camera_node_id, bool) or not isinstance(camera_node_id, (int, np.integer)) \
            or not 0 <= camera_node_id < chain.node_count:
        raise ConfigError(f"camera node {camera_node_id!r} is not in this chain (0..{chain.node_count - 1})")
    _check_blobs(detections, camera)
    ahead = [
        camera_node_id + k
        for k in range(1, constants.VIEWS_AHEAD + 1)
        if camera_node_id + k < chain.node_count
    ]
    blobs = [b for b in detections.blobs]
    coloured = [i for i, b in enumerate(blobs) if b.colour is not None]
    if len(coloured) < 3 or not ahead:
        return []
    # Undistort the centroids so the shape tests see a pinhole image.
    uv_all = np.array([blobs[i].uv_px for i in coloured])
    rays = camera.unproject(uv_all)
    xy = rays[:, :2] * camera.fx  # pinhole pixels, scale of fx
    peaks_all = np.array([blobs[i].peak_dn for i in coloured])
    wanted, sign_cache, side_cache, covered = _cached_node_tables(chain, ahead, cfg.median_side)
    # A node's LEDs are among each other's nearest blobs when its body fills the
    # triangle; LEDs on standoffs frame the water where the other nodes ahead show (up
    # to three LEDs each), so look that much farther.
    neighbours = cfg.neighbours + (0 if all(covered.values()) else 3 * (constants.VIEWS_AHEAD - 1))
    order = np.argsort(((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1), axis=1)[:, 1 : neighbours + 1]
    tris = _triangles(order)
    pts = xy[tris]  # (T, 3, 2)
    sides = np.linalg.norm(pts - np.roll(pts, -1, axis=1), axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        shaped = (sides.min(axis=1) > 1e-6) & (sides.max(axis=1) / sides.min(axis=1) <= cfg.max_side_ratio)
    tris, pts, sides = tris[shaped], pts[shaped], sides[shaped]
    inside = _blobs_inside(pts, xy, tris, peaks_all)
    edge1, edge2 = pts[:, 1] - pts[:, 0], pts[:, 2] - pts[:, 0]
    crosses = edge1[:, 0] * edge2[:, 1] - edge1[:, 1] * edge2[:, 0]
    median_side = np.sort(sides, axis=1)[:, 1]  # the median of three
    own_flux = np.array([max(blobs[i].flux_rgb[blobs[i].colour.channel], 1e-3) for i in coloured])
    letters = [blobs[i].colour.letter for i in coloured]
    with np.errstate(divide="ignore", invalid="ignore"):
        side_ratio = sides.max(axis=1) / sides.min(axis=1)
    # Which node codes each triangle spells, then every match's order, range and score
    # as arrays.
    t_of, node_of, shift_of, flip_of = code_matches(crosses, inside, letters, tris, wanted, sign_cache, covered)
    if not len(t_of):
        return []
    range_guess = camera.fx * np.array([side_cache[n] for n in node_of.tolist()]) / median_side[t_of]
    reach = (node_of - camera_node_id) * chain.spacing_m * (1 + cfg.range_slack) + cfg.range_margin_m
    near = ~(range_guess > reach)
    _note_refused(refused, node_of[~near], range_guess[~near], reach[~near])
    t_of, node_of, shift_of, flip_of, range_guess = t_of[near], node_of[near], shift_of[near], flip_of[near], \
        range_guess[near]
    # Each match's blobs in the node's LED order: corners in image order (the last two
    # swapped when read flipped) read the code rotated by shift, so LED j is corner
    # (j − shift) mod 3.
    ordered = np.where(flip_of[:, None], tris[t_of][:, [0, 2, 1]], tris[t_of])
    leds_in_image = np.take_along_axis(ordered, (np.arange(3)[None, :] - shift_of[:, None]) % 3, axis=1)
    # The three LEDs share a range, so their brightness is alike (flux, not peak: the
    # nearest LEDs clip, their flux still grows); a faint speck beside two bright LEDs
    # is more likely a fringe than the third.
    flux = own_flux[leds_in_image]
    shape_score = (side_ratio[t_of] - 1.0) + cfg.brightness_weight * np.abs(
        np.log(flux / flux.max(axis=1, keepdims=True))).sum(axis=1)
    index = np.asarray(coloured)[leds_in_image]
    uv, sigma = uv_all[leds_in_image], np.array([blobs[i].sigma_px for i in coloured])[leds_in_image]
    return [
        Triplet(node_id=n, blob_index=idx, uv_px=u, sigma_px=g, range_guess_m=r, score=q)  # type: ignore[arg-type]
        for n, idx, u, g, r, q in zip(node_of.tolist(), map(tuple, index.tolist()), uv, sigma, range_guess.tolist(),
                                      shape_score.tolist())
    ]


def _note_refused(refused: dict[int, tuple[float, float]] | None, nodes: np.ndarray, guesses: np.ndarray,
                  reach: np.ndarray) -> None:
    """Into ``refused``: each node's nearest range guess the size pre-gate refused, and its reach."""
    if refused is None:
        return
    for n, guess, limit in zip(nodes.tolist(), guesses.tolist(), reach.tolist()):
        if n not in refused or guess < refused[n][0]:
            refused[n] = (guess, limit)


def code_matches(crosses, inside, letters, tris, wanted, sign_cache, covered):  # type: ignore[no-untyped-def]
    """(triangle, node, shift, read flipped), as four (E,) arrays, for every node code a
    triangle spells (`_match_codes`), in triangle order (each triangle's matches in
    `_match_codes`' order), but not a node whose body covers its triangle when a blob
    lies inside it. ``letters``: each blob's colour letter; ``tris``: (T, 3) blob
    indices, ``crosses``/``inside``: (T,) per triangle.

    A triangle's code is its cross product's sign and its corners' colours: a frame has
    few distinct ones, so each is matched once in Python and its matches are spread over
    its triangles as arrays.
    """
    alphabet = sorted(set(letters))
    size = len(alphabet)
    colour = np.array([alphabet.index(x) for x in letters], dtype=np.int64)[tris] if len(tris) else np.zeros((0, 3), int)
    sign = (crosses > 0).astype(np.int64) - (crosses < 0)  # np.sign, NaN as 0
    key = ((sign + 1) * size + colour[:, 0]) * size * size + colour[:, 1] * size + colour[:, 2]
    codes, code_of = np.unique(key, return_inverse=True)
    table: list[tuple[int, int, float]] = []
    start, count = [], []
    for code in codes.tolist():
        s, a, b, c = code // size**3 - 1, alphabet[code // size**2 % size], alphabet[code // size % size], \
            alphabet[code % size]
        found = _match_codes(float(s), a + b + c, a + c + b, wanted, sign_cache)
        start.append(len(table))
        count.append(len(found))
        table += found
    per = np.array(count, dtype=np.int64)[code_of]
    t_of = np.repeat(np.arange(len(tris)), per)
    row = np.repeat(np.array(start, dtype=np.int64)[code_of], per) + (np.arange(len(t_of)) - np.repeat(np.cumsum(per) - per, per))
    columns = np.array([m[:2] for m in table], dtype=np.int64).reshape(-1, 2)
    node_of, shift_of = columns[row, 0], columns[row, 1]
    match_sign = np.array([m[2] for m in table], dtype=float)[row]
    covers = np.array([bool(covered[n]) for n in node_of.tolist()], dtype=bool)
    keep = ~(inside[t_of] & covers)
    return t_of[keep], node_of[keep], shift_of[keep], (sign[t_of] != match_sign)[keep]


def _triangles(order: np.ndarray) -> np.ndarray:
    """(T, 3) blob triples (ascending), each once, in the order a loop over blob a and
    over the pairs of its nearest neighbours ``order[a]`` first meets them."""
    n, width = order.shape
    first, second = np.triu_indices(width, k=1)  # itertools.combinations order
    a = np.repeat(np.arange(n), len(first))
    tris = np.sort(np.stack([a, order[:, first].ravel(), order[:, second].ravel()], axis=1), axis=1)
    _, where = np.unique((tris[:, 0] * n + tris[:, 1]) * n + tris[:, 2], return_index=True)
    return tris[np.sort(where)]


_TABLES: dict[tuple[int, tuple[int, ...]], tuple[ChainSpec, tuple]] = {}


def _cached_node_tables(chain: ChainSpec, ahead: list[int], median_side: bool = False):  # type: ignore[no-untyped-def]
    """`_node_tables`, computed once per chain object and nodes ahead (a `ChainSpec` is
    frozen; the entry holds the chain, so its id is not reused while cached)."""
    key = (id(chain), tuple(ahead), median_side)
    hit = _TABLES.get(key)
    if hit is None or hit[0] is not chain:
        if len(_TABLES) > 4096:
            _TABLES.clear()
        hit = _TABLES[key] = (chain, _node_tables(chain, ahead, median_side))
    return hit[1]


def _node_tables(chain: ChainSpec, ahead: list[int], median_side: bool = False):  # type: ignore[no-untyped-def]
    """Per node ahead, from its spec: the code rotations wanted (letters -> [(node,
    shift)]), its image order signs, its triangle's side along its axis, and whether its
    body covers the triangle."""
    wanted: dict[str, list[tuple[int, int]]] = {}
    for node_id in ahead:
        letters = chain.nodes[node_id].code_letters
        for shift in range(3):
            wanted.setdefault(letters[shift:] + letters[:shift], []).append((node_id, shift))
    signs = {n: image_order_signs(chain, n) for n in ahead}
    sides = {n: _led_side_m(chain, n, median_side) for n in ahead}
    covered = {n: _triangle_on_body(chain, n) for n in ahead}
    return wanted, signs, sides, covered


def _check_blobs(detections: FrameDetections, camera: CameraModel) -> None:
    """`DetectionError` unless every blob is one a detector could have made from this
    camera's image."""
    if not isinstance(detections, FrameDetections):
        raise DetectionError(f"expected FrameDetections, got {type(detections).__name__}")
    blobs = detections.blobs
    if all(type(b) is LedBlob and isinstance(b.uv_px, np.ndarray) and b.uv_px.shape == (2,)
           and b.uv_px.dtype.kind in "fiu" and _positive_number(b.sigma_px) and _positive_number(b.peak_dn)
           and (b.colour is None or isinstance(b.colour, LedColour)) for b in blobs) \
            and (not blobs or camera.in_image(np.array([b.uv_px for b in blobs], dtype=float)).all()):
        return  # every blob passes the tests below (one image test for all)
    for k, blob in enumerate(blobs):
        if not isinstance(blob, LedBlob):
            raise DetectionError(f"blob {k} is a {type(blob).__name__}, not an LedBlob")
        uv = np.asarray(blob.uv_px)
        if uv.shape != (2,) or uv.dtype.kind not in "fiu" or not camera.in_image(uv.reshape(1, 2))[0]:
            raise DetectionError(f"blob {k}: centroid must be two pixel coordinates inside the "
                                 f"{camera.width}×{camera.height} image, got {blob.uv_px!r}")
        if not (_positive_number(blob.sigma_px) and _positive_number(blob.peak_dn)):
            raise DetectionError(f"blob {k}: σ and peak must be finite and > 0, got {blob.sigma_px!r}, {blob.peak_dn!r}")
        if blob.colour is not None and not isinstance(blob.colour, LedColour):
            raise DetectionError(f"blob {k}: colour must be an LedColour or None, got {blob.colour!r}")


def _positive_number(value: object) -> bool:
    return isinstance(value, (int, float, np.number)) and bool(np.isfinite(value)) and value > 0  # type: ignore[operator]


def _triangle_on_body(chain: ChainSpec, node_id: int) -> bool:
    """True when the node's LED triangle, seen along its axis, lies on its own body's
    disc (a triangle lies in a disc iff its corners do): then nothing else can show
    inside it (`_blob_inside`). LEDs on standoffs outside the body frame the water
    behind, where the nodes farther ahead do show."""
    spec = chain.nodes[node_id]
    return bool(np.all(led_axis_distance_m(spec.led_positions_in_node) <= spec.body_radius_m))


def _blobs_inside(pts: np.ndarray, xy: np.ndarray, tris: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """(T,) True where another blob, not much fainter than the triangle's, lies inside it.

    Inside a node's LED triangle there is only its own body: a comparable blob there
    means the three are not one node's LEDs. A faint speck (a halo fringe, under a
    third of the faintest corner) does not count.
    """
    others = peaks[None, :] >= INSIDE_BLOB_RELATIVE_PEAK * peaks[tris].min(axis=1)[:, None]  # (T, n)
    others[np.arange(len(tris))[:, None], tris] = False
    signs = []
    for k in range(3):
        a, b = pts[:, k, None, :], pts[:, (k + 1) % 3, None, :]
        signs.append((b[..., 0] - a[..., 0]) * (xy[None, :, 1] - a[..., 1])
                     - (b[..., 1] - a[..., 1]) * (xy[None, :, 0] - a[..., 0]))
    s = np.stack(signs, axis=2)
    return np.any(others & (np.all(s > 0, axis=2) | np.all(s < 0, axis=2)), axis=1)


def _match_codes(cross_sign: float, letters: str, flipped: str, wanted, sign_cache):  # type: ignore[no-untyped-def]
    """(node_id, shift, sign) whose code the triangle's colours spell in image order,
    for each image order sign the node's layout allows (`image_order_signs`).
    ``letters``/``flipped``: the colours read in the triangle's order and with its
    last two corners swapped."""
    matches = []
    for node_id, signs in sign_cache.items():
        for sign in signs:
            for wanted_node, shift in wanted.get(letters if cross_sign == sign else flipped, []):
                if wanted_node == node_id:
                    matches.append((node_id, shift, sign))
    return matches


def select_triplets(candidates: list[Triplet]) -> tuple[list[Triplet], dict[int, str]]:
    """Greedy: best score first, one triplet per node, no blob used twice."""
    per_node: dict[int, list[Triplet]] = {}
    for cand in candidates:
        per_node.setdefault(cand.node_id, []).append(cand)
    chosen: list[Triplet] = []
    used: set[int] = set()
    done: set[int] = set()
    notes: dict[int, str] = {}
    for cand in sorted(candidates, key=lambda t: t.score):
        if cand.node_id in done or used.intersection(cand.blob_index):
            continue
        # A competitor is another blob set for the same node with a shape nearly as good.
        competitors = sum(
            1 for other in per_node[cand.node_id]
            if set(other.blob_index) != set(cand.blob_index)
            and other.score < max(2.0 * cand.score, cand.score + 0.1)
        )
        chosen.append(
            Triplet(cand.node_id, cand.blob_index, cand.uv_px, cand.sigma_px, cand.range_guess_m,
                    cand.score, competitors)
        )
        used.update(cand.blob_index)
        done.add(cand.node_id)
        if competitors:
            notes[cand.node_id] = "ambiguous"
    return chosen, notes
