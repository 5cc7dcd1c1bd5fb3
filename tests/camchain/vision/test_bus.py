"""The detections message: round trip, what the localiser gets from it, bad messages,
and the CAN arithmetic."""

from __future__ import annotations

import numpy as np
import pytest

from dataclasses import replace

from camchain import ChainSpec, Localiser, LocaliserConfig
from camchain.errors import ConfigError, DetectionError
from camchain.graph.solve import relative_chi2
from camchain.vision import bus_load, decode_detections, detect_leds, encode_detections, observe_detections
from camchain.vision.bus import BLOB_BYTES, HEADER_BYTES, can_frame_bits, message_bits_on_can
from render import WaterModel, make_shape, simulate_chain


@pytest.fixture(scope="module")
def frames():
    chain = ChainSpec(length_m=5.0)
    sim = simulate_chain(chain, make_shape("s-curve", 5.0), WaterModel(0.3), np.random.default_rng(1), progress=False)
    return chain, sim.frames


def test_a_message_carries_what_identification_and_p3p_read(frames):
    chain, shots = frames
    cfg = LocaliserConfig()
    for frame in shots[:3]:
        det = detect_leds(frame.image_rgb, frame.node_id, cfg.detector)
        message = encode_detections(det, capture_time_s=12.3456, exposure_s=0.004, sequence=7)
        assert len(message) == HEADER_BYTES + BLOB_BYTES * len(det.blobs)
        back, time_s, exposure_s = decode_detections(message)
        assert back.node_id == frame.node_id and time_s == pytest.approx(12.3456, abs=1e-6)
        assert exposure_s == pytest.approx(0.004)
        for a, b in zip(det.blobs, back.blobs):
            assert np.abs(a.uv_px - b.uv_px).max() <= 1 / 64 + 1e-12  # 1/32-px steps
            assert b.sigma_px == pytest.approx(a.sigma_px, rel=0.012)  # 2.2 % log steps
            assert b.colour is a.colour and b.saturated == a.saturated
        kwargs = dict(triplets=cfg.triplets, reach_slack=cfg.reach_slack, max_curvature_per_m=cfg.max_curvature_per_m)
        direct = observe_detections(det, frame.camera, chain, frame.node_id, **kwargs)
        via_bus = observe_detections(back, frame.camera, chain, frame.node_id, **kwargs)
        assert direct.solutions.keys() == via_bus.solutions.keys() and direct.solutions
        for j, solution in direct.solutions.items():  # the same links, well inside their own σ
            # (χ² of the 6-dof change under the link's covariance: measured ≤ 1.6, where a
            # face-on view's near double root amplifies the 1/64-px steps; χ²(6) has mean 6)
            assert relative_chi2(solution.node_i_from_node_j, solution.covariance,
                                 via_bus.solutions[j].node_i_from_node_j) < 3.0


def test_a_bad_message_is_refused_with_a_reason(frames):
    chain, shots = frames
    det = detect_leds(shots[0].image_rgb, 0)
    message = encode_detections(det, 1.0, 0.004)
    with pytest.raises(DetectionError, match="shorter than its"):
        decode_detections(message[:5])
    with pytest.raises(DetectionError, match="blobs"):
        decode_detections(message[:-1])
    with pytest.raises(DetectionError, match="version 9"):
        decode_detections(bytes([9]) + message[1:])


def test_the_can_arithmetic():
    assert can_frame_bits(8) == 64 + 64 + 29  # 157 bits: 8 data bytes, 29-bit id, worst-case stuffing
    assert can_frame_bits(0) == 64 + 13
    assert message_bits_on_can(20) == 2 * 157 + can_frame_bits(4)
    load = bus_load([20, 20], rate_hz=10.0)
    assert load["chain_kbps"] == pytest.approx(2 * message_bits_on_can(20) * 10 / 1e3)
    assert load["utilisation"] == pytest.approx(load["chain_kbps"] * 1e3 / 1e6)


def test_the_streaming_localiser_takes_bus_messages_as_it_takes_frames(frames):
    chain, shots = frames
    cfg = LocaliserConfig()
    from_frames, from_bus = Localiser(chain, cfg), Localiser(chain, cfg)
    for frame in shots:
        from_frames.add_frame(replace(frame, timestamp_s=2.0))
        det = detect_leds(frame.image_rgb, frame.node_id, cfg.detector)
        from_bus.add_message(encode_detections(det, capture_time_s=2.0, exposure_s=0.004))
    a, b = from_frames.update(), from_bus.update()
    assert a.time_s == b.time_s == pytest.approx(2.0)
    robot = chain.node_count - 1
    assert set(b.world_from_node) == set(a.world_from_node) and robot in b.world_from_node
    sigma = np.sqrt(np.diag(a.position_cov_world(robot)))
    # the same blobs to 1/32 px (a quantisation of up to 0.17 σ_px): the same robot, well inside its σ
    assert np.all(np.abs(b.world_from_node[robot][:3, 3] - a.world_from_node[robot][:3, 3]) < 0.5 * sigma)
    with pytest.raises(ConfigError, match="older than the last epoch"):
        from_bus.add_message(encode_detections(det, capture_time_s=1.0, exposure_s=0.004))
