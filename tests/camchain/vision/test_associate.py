"""LEDs matched where the chain predicts them: unambiguous matches only."""

from __future__ import annotations

import numpy as np

from camchain.spec import LedColour
from camchain.vision.associate import associate_predicted
from camchain.vision.detect import FrameDetections, LedBlob

G, R, B = LedColour.GREEN, LedColour.RED, LedColour.BLUE


def _dets(*blobs: tuple[float, float, LedColour]) -> FrameDetections:
    return FrameDetections(node_id=1, blobs=tuple(
        LedBlob(np.array([u, v]), 0.1, c, np.zeros(3), 50.0, 10, False) for u, v, c in blobs
    ), noise_dn=2.0, threshold_dn=14.0)


PRED = np.array([[100.0, 100.0], [110.0, 95.0], [120.0, 100.0]])


def test_two_leds_near_their_prediction_match():
    dets = _dets((101.0, 100.5, G), (119.5, 99.0, B), (300.0, 300.0, G))
    assert associate_predicted(dets, PRED, (G, R, B), gate_px=5.0, used_blobs=set()) == {0: 0, 2: 1}


def test_one_led_is_not_enough_and_used_blobs_are_skipped():
    dets = _dets((101.0, 100.5, G), (119.5, 99.0, B))
    assert associate_predicted(dets, PRED, (G, R, B), gate_px=5.0, used_blobs={1}) == {}


def test_wrong_colour_or_outside_the_gate_does_not_match():
    dets = _dets((101.0, 100.5, R), (119.5, 99.0, B), (110.0, 110.0, R))
    assert associate_predicted(dets, PRED, (G, R, B), gate_px=5.0, used_blobs=set()) == {}


def test_a_second_blob_of_that_colour_nearby_makes_it_ambiguous():
    # a reflection: a second green blob as near the prediction as the first
    dets = _dets((101.0, 100.0, G), (100.5, 101.0, G), (119.5, 99.0, B), (110.5, 95.0, R))
    assert associate_predicted(dets, PRED, (G, R, B), gate_px=6.0, used_blobs=set()) == {1: 3, 2: 2}


def test_two_leds_of_one_colour_take_one_blob_each():
    pred = np.array([[100.0, 100.0], [112.0, 95.0], [124.0, 100.0]])
    dets = _dets((100.5, 100.0, G), (112.0, 95.5, G))
    assert associate_predicted(dets, pred, (G, G, B), gate_px=6.0, used_blobs=set()) == {0: 0, 1: 1}


def test_same_colour_leds_do_not_swap_when_the_prediction_is_off():
    # the prediction is off by half the LED spacing: either assignment would do, so none
    pred = np.array([[100.0, 100.0], [108.0, 100.0], [116.0, 100.0]])
    dets = _dets((104.0, 100.0, G), (112.0, 100.0, G), (120.0, 100.0, B))
    assert associate_predicted(dets, pred, (G, G, B), gate_px=20.0, used_blobs=set()) == {}
