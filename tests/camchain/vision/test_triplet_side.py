"""The triplet pre-gate's range guess (camchain.vision.triplets): the image's side it
divides is the median of the three, so the spec's must be too (`TripletConfig.median_side`)."""

import numpy as np

from camchain.spec import ChainSpec
from camchain.vision.triplets import TripletConfig, _led_side_m


def test_the_median_side_guesses_a_face_on_range_and_the_mean_guesses_it_too_far():
    chain = ChainSpec(length_m=4.0)  # ring70-up30: an isosceles triangle, sides 121/70/70 mm
    leds_yz = chain.nodes[2].led_positions_in_node[:, 1:]
    range_m, fx = 2.0, 700.0
    image_sides = [fx * np.linalg.norm(leds_yz[a] - leds_yz[b]) / range_m for a, b in ((0, 1), (1, 2), (2, 0))]
    median_px = float(np.median(image_sides))  # what triplet_candidates measures
    assert abs(fx * _led_side_m(chain, 2, median=True) / median_px - range_m) < 1e-9
    assert fx * _led_side_m(chain, 2) / median_px > 1.2 * range_m  # the mean: 24 % too far
    assert not TripletConfig().median_side and TripletConfig(median_side=True).median_side
