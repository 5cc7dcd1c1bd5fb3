"""camchain.aiding: sensor names, the stated σ, readings validated when built, and the
factor hook builds one factor per reading on the nodes it is given only."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from camchain.aiding import AidingKind, AidingReadings, SensorModel, parse_aiding
from camchain.errors import ConfigError
from camchain.graph.aiding import aiding_factors
from camchain.spec import ChainSpec


def test_parse_aiding_names_all_and_none():
    assert parse_aiding("depth, accel") == (AidingKind.ACCEL, AidingKind.DEPTH)
    assert parse_aiding("ALL") == tuple(AidingKind)
    assert parse_aiding(None) == parse_aiding("") == parse_aiding("none") == ()
    assert parse_aiding(["chord", AidingKind.HEADING]) == (AidingKind.HEADING, AidingKind.CHORD)
    with pytest.raises(ConfigError, match="unknown aiding sensor 'gps'; choose one of: accel, depth, heading, chord"):
        parse_aiding("accel,gps")


def test_stated_sigma_is_noise_and_bias_in_quadrature():
    model = SensorModel()
    assert math.isclose(model.accel_sigma_rad, math.hypot(model.accel_noise_rad, model.accel_bias_rad))
    assert math.isclose(model.depth_sigma_m(0.0), math.hypot(model.depth_noise_m, model.depth_bias_m))
    assert model.depth_sigma_m(4.0) > model.depth_sigma_m(0.0)  # the density's scale error
    assert set(model.to_json(tuple(AidingKind))) == {"accel", "depth", "heading", "chord"}
    with pytest.raises(ConfigError):
        SensorModel(accel_noise_rad=-1.0)


def test_readings_are_checked_when_built():
    with pytest.raises(ConfigError, match="node 3"):
        AidingReadings(up_in_node={3: np.zeros(3)})
    with pytest.raises(ConfigError, match="node 2"):
        AidingReadings(depth_below_base_m={2: float("nan")})


def test_factors_only_on_the_nodes_in_the_graph():
    chain = ChainSpec(length_m=5.0, spacing_m=1.0)  # nodes 0..5, robot 5
    readings = AidingReadings(
        up_in_node={k: np.array([0.0, 0.0, 1.0]) for k in range(1, 6)},
        depth_below_base_m={k: 0.1 * k for k in range(1, 6)},
        robot_heading_rad=0.2,
    )
    every = aiding_factors(readings, chain, ["all"])
    ids = [0, 1, 2, 4]  # node 3 is not in the graph, nor the robot
    factors = list(every(ids))
    keys = {key for f in factors for key in f.keys()}
    assert keys <= {X(k) for k in ids}
    # 3 accel + 3 depth (not the base), no heading (robot absent), chords 0-1, 1-2, 2-4.
    assert len(factors) == 3 + 3 + 3
    assert len(list(every(range(6)))) == 5 + 5 + 1 + 5
    assert len(list(aiding_factors(readings, chain, ["depth"])(range(6)))) == 5
    with pytest.raises(ConfigError, match="no robot heading"):
        aiding_factors(AidingReadings(), chain, ["heading"])
