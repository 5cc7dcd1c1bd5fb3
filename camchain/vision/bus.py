"""Detections on the bus: one camera's LED blobs as a compact binary message, and the
load such messages put on the tether's CAN bus.

The thesis worries about moving images along a 30 m tether (I2C extenders, CAN). With
LED detection on each node only the blobs travel. A message (little-endian):

    header, 15 bytes: version u8, node id u16, sequence u8, capture time u32 (µs, wraps
        every 71.6 min), exposure u16 (µs), blob count u8, read noise f16 (DN),
        threshold f16 (DN)
    per blob, 11 bytes: u, v u16 (1/32 px: ≤ 0.016 px off, 2048 px wide at most),
        σ u8 (log-coded: 2^(code/32 − 6) px, 0.016–3.9 px in 2.2 % steps), flags u8
        (colour 0 none / 1 red / 2 green / 3 blue, bit 2 saturated), area u8 (px, capped
        at 255), peak f16 (DN), flux f16 (DN·px, in the blob's own colour channel)

which is what triplet identification and P3P read of a blob (`camchain.vision.triplets`);
the other channels' flux is not sent (decoded as 0). A camera sees 10–30 blobs, so a
message is 120–350 bytes against 0.9 MB for a 640×480 frame.

Bus load: a classical CAN 2.0B frame with a 29-bit identifier carries 8 data bytes in
at most 8n + 64 + ⌊(54 + 8n − 1)/4⌋ bits with worst-case bit stuffing (Davis, Burns,
Bril & Lukkien, "Controller Area Network (CAN) schedulability analysis: refuted,
revisited and revised", Real-Time Systems 35, 2007, eq. 2 with the 29-bit header).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

import numpy as np

from camchain.errors import DetectionError
from camchain.spec import LedColour
from camchain.vision.detect import FrameDetections, LedBlob

BUS_VERSION = 1
_HEADER = struct.Struct("<BHBIHBee")
_BLOB = struct.Struct("<HHBBBee")
HEADER_BYTES, BLOB_BYTES = _HEADER.size, _BLOB.size
UV_STEPS_PER_PX = 32
MAX_BLOBS = 255
_COLOURS = (None, LedColour.RED, LedColour.GREEN, LedColour.BLUE)
_SATURATED = 4
CAN_DATA_BYTES = 8
CAN_BITRATE = 1_000_000


def _sigma_code(sigma_px: float) -> int:
    return int(np.clip(round((math.log2(max(sigma_px, 1e-9)) + 6.0) * 32.0), 0, 255))


def _sigma_px(code: int) -> float:
    return float(2.0 ** (code / 32.0 - 6.0))


def encode_detections(
    detections: FrameDetections, capture_time_s: float, exposure_s: float, sequence: int = 0,
) -> bytes:
    """The message for ``detections`` (`DetectionError` when they cannot be sent: more
    than `MAX_BLOBS` blobs, a blob off the 2048-px range, a node id over 65535)."""
    if not 0 <= detections.node_id <= 0xFFFF:
        raise DetectionError(f"node id {detections.node_id} does not fit the message (0..65535)")
    if len(detections.blobs) > MAX_BLOBS:
        raise DetectionError(f"{len(detections.blobs)} blobs: a message holds at most {MAX_BLOBS}")
    time_us = int(round(capture_time_s * 1e6)) % (1 << 32)
    exposure_us = int(np.clip(round(exposure_s * 1e6), 0, 0xFFFF))
    parts = [_HEADER.pack(BUS_VERSION, detections.node_id, sequence % 256, time_us, exposure_us,
                          len(detections.blobs), detections.noise_dn, detections.threshold_dn)]
    for blob in detections.blobs:
        u, v = (int(round(float(x) * UV_STEPS_PER_PX)) for x in blob.uv_px)
        if not (0 <= u <= 0xFFFF and 0 <= v <= 0xFFFF):
            raise DetectionError(f"blob at {blob.uv_px} is outside the message's 0..2048 px range")
        colour = _COLOURS.index(blob.colour) if blob.colour in _COLOURS else 0
        flags = colour | (_SATURATED if blob.saturated else 0)
        flux = float(blob.flux_rgb[blob.colour.channel]) if blob.colour is not None else float(np.max(blob.flux_rgb))
        parts.append(_BLOB.pack(u, v, _sigma_code(blob.sigma_px), flags, min(int(blob.area_px), 255),
                                min(float(blob.peak_dn), 65504.0), min(flux, 65504.0)))
    return b"".join(parts)


def decode_detections(message: bytes) -> tuple[FrameDetections, float, float]:
    """(detections, capture time s, exposure s) from a message; `DetectionError` for a
    message that is truncated, too long, or of another version."""
    if len(message) < HEADER_BYTES:
        raise DetectionError(f"bus message of {len(message)} bytes is shorter than its {HEADER_BYTES}-byte header")
    version, node_id, _, time_us, exposure_us, count, noise, threshold = _HEADER.unpack_from(message)
    if version != BUS_VERSION:
        raise DetectionError(f"bus message version {version}, this reader knows {BUS_VERSION}")
    if len(message) != HEADER_BYTES + count * BLOB_BYTES:
        raise DetectionError(f"bus message says {count} blobs ({HEADER_BYTES + count * BLOB_BYTES} bytes) "
                             f"but has {len(message)} bytes")
    blobs = []
    for k in range(count):
        u, v, sigma, flags, area, peak, flux = _BLOB.unpack_from(message, HEADER_BYTES + k * BLOB_BYTES)
        colour = _COLOURS[flags & 3]
        flux_rgb = np.zeros(3)
        flux_rgb[colour.channel if colour is not None else 0] = flux
        blobs.append(LedBlob(np.array([u, v], dtype=float) / UV_STEPS_PER_PX, _sigma_px(sigma), colour, flux_rgb,
                             float(peak), int(area), bool(flags & _SATURATED)))
    return FrameDetections(node_id, tuple(blobs), float(noise), float(threshold)), time_us * 1e-6, exposure_us * 1e-6


def can_frame_bits(data_bytes: int) -> int:
    """Worst-case bits on the wire of one CAN 2.0B extended frame with ``data_bytes``
    (0–8) data bytes, stuffing included (module docstring)."""
    return 8 * data_bytes + 64 + (54 + 8 * data_bytes - 1) // 4


def message_bits_on_can(message_bytes: int) -> int:
    """Worst-case bits a message of ``message_bytes`` takes on a classical CAN bus, split
    into 8-byte frames."""
    full, rest = divmod(message_bytes, CAN_DATA_BYTES)
    return full * can_frame_bits(CAN_DATA_BYTES) + (can_frame_bits(rest) if rest else 0)


def bus_load(message_bytes: Sequence[int], rate_hz: float, bitrate: float = CAN_BITRATE) -> dict[str, float]:
    """The load of one message per camera (``message_bytes``, one entry per camera) sent
    at ``rate_hz`` on a bus of ``bitrate`` bit/s: per camera and for the chain."""
    bits = np.array([message_bits_on_can(int(n)) for n in message_bytes], dtype=float)
    chain_bps = float(bits.sum() * rate_hz)
    return {
        "cameras": float(len(bits)),
        "message_bytes_median": float(np.median(message_bytes)) if len(bits) else 0.0,
        "message_bytes_max": float(np.max(message_bytes)) if len(bits) else 0.0,
        "camera_kbps_median": float(np.median(bits) * rate_hz / 1e3) if len(bits) else 0.0,
        "camera_kbps_max": float(np.max(bits) * rate_hz / 1e3) if len(bits) else 0.0,
        "chain_kbps": chain_bps / 1e3,
        "utilisation": chain_bps / bitrate,
    }
