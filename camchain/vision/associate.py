"""LEDs found by prediction: where the chain's estimate says a node's LEDs should be in
a camera's image, pick the blobs of the right colour that lie there.

A node whose triplet was not identified (one LED dead or hidden, a stray blob spoiling
the triangle) still shows two LEDs; matched to their predicted pixels they are two
bearings, and the joint refinement (camchain.graph.bundle) uses them like any other
LED observation. Only unambiguous matches are kept: one blob of the right colour
within the gate, the next candidate at least `AMBIGUITY_RATIO` times farther, and the
gate less than a third of the way to a neighbouring LED's prediction.
"""

from __future__ import annotations

import numpy as np

from camchain.spec import LedColour
from camchain.vision.detect import FrameDetections

AMBIGUITY_RATIO = 2.0
MIN_LEDS = 2
NEIGHBOUR_GATE_FRACTION = 0.3


def associate_predicted(
    detections: FrameDetections,
    predicted_uv_px: np.ndarray,
    colours: tuple[LedColour, LedColour, LedColour],
    gate_px: float,
    used_blobs: set[int],
) -> dict[int, int]:
    """LED index -> blob index for the LEDs of one node matched by prediction.

    Parameters
    ----------
    detections : the camera's blobs
    predicted_uv_px : (3, 2) predicted pixels of the node's LEDs (NaN: not in the image)
    colours : the node's LED colours, in code order
    gate_px : how far from its prediction a blob may be, pixels
    used_blobs : blobs already explained (by chosen triplets): never matched again

    Returns the matches, or {} unless at least `MIN_LEDS` distinct blobs match.
    """
    blobs = detections.blobs
    if not blobs or not np.isfinite(gate_px):
        return {}
    # The gate never reaches a third of the way to a neighbouring LED's prediction, so
    # two LEDs of one colour cannot swap blobs when the prediction is a little off.
    shown = predicted_uv_px[np.all(np.isfinite(predicted_uv_px), axis=1)]
    if len(shown) >= 2:
        gaps = [np.linalg.norm(a - b) for n, a in enumerate(shown) for b in shown[n + 1:]]
        gate_px = min(gate_px, NEIGHBOUR_GATE_FRACTION * min(gaps))
    uv = np.array([b.uv_px for b in blobs], dtype=float)
    free = np.array([i not in used_blobs for i in range(len(blobs))])
    dist = np.full((3, len(blobs)), np.inf)
    for k in range(3):
        if np.all(np.isfinite(predicted_uv_px[k])):
            same = free & np.array([b.colour is colours[k] for b in blobs])
            dist[k, same] = np.linalg.norm(uv[same] - predicted_uv_px[k], axis=1)
    # Greedy by distance: the nearest (LED, blob) pair first, each used once.
    matches: dict[int, int] = {}
    for flat in np.argsort(dist, axis=None):
        k, b = divmod(int(flat), len(blobs))
        if dist[k, b] > gate_px:
            break
        if k not in matches and b not in matches.values():
            matches[k] = b
    # Unambiguous only: no other free blob of that colour, not claimed by this node,
    # nearly as close to the prediction.
    for k, b in list(matches.items()):
        others = [d for j, d in enumerate(dist[k]) if j != b and j not in matches.values()]
        if others and min(others) < AMBIGUITY_RATIO * max(dist[k, b], 1.0):
            del matches[k]
    return matches if len(matches) >= MIN_LEDS else {}
