"""Detections on the bus (issue 11, item 6): message sizes and the CAN load of a chain
whose nodes detect their LEDs themselves and send only the blobs.

    python3 benchmarks/bus_load.py [--lengths 30,120] [--rate 10] [--turbidity 0.3]

Renders the s-curve chain, detects every camera's LEDs, encodes each camera's blobs as
one bus message (`camchain.vision.encode_detections`), and prints per chain: blobs and
bytes per message, the worst-case bits on a classical CAN 2.0B bus (29-bit ids, bit
stuffing) per camera and for the chain at --rate Hz, the share of a 1 Mbit/s bus; and as
the baseline in the same run, what sending the 8-bit frames themselves would take.
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from camchain import ChainSpec
from camchain.vision import bus_load, decode_detections, detect_leds, encode_detections
from render import WaterModel, make_shape, simulate_chain


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--lengths", default="30", help="tether lengths, m, comma-separated (default 30)")
    parser.add_argument("--rate", type=float, default=10.0, help="frames per second per camera (default 10)")
    parser.add_argument("--turbidity", type=float, default=0.3)
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    for length in (float(x) for x in args.lengths.split(",")):
        chain = ChainSpec(length_m=length)
        sim = simulate_chain(chain, make_shape("s-curve", length), WaterModel(args.turbidity),
                             np.random.default_rng(1), progress=False)
        sizes, blobs = [], []
        for k, frame in enumerate(sim.frames):
            det = detect_leds(frame.image_rgb, frame.node_id)
            message = encode_detections(det, capture_time_s=k / args.rate, exposure_s=0.004, sequence=k)
            assert decode_detections(message)[0].node_id == frame.node_id
            sizes.append(len(message))
            blobs.append(len(det.blobs))
        load = bus_load(sizes, args.rate)
        image_bits = sim.frames[0].image_rgb.size * 8
        print(f"{length:g} m, {len(sizes)} cameras at {args.rate:g} Hz:")
        print(f"  blobs per message: median {np.median(blobs):.0f}, max {max(blobs)}; bytes: median "
              f"{load['message_bytes_median']:.0f}, max {load['message_bytes_max']:.0f}")
        print(f"  CAN 2.0B worst case: {load['camera_kbps_median']:.1f} kbit/s per camera (max "
              f"{load['camera_kbps_max']:.1f}); chain {load['chain_kbps']:.0f} kbit/s = "
              f"{100 * load['utilisation']:.0f} % of 1 Mbit/s")
        print(f"  baseline, the raw 8-bit frames: {image_bits * args.rate / 1e6:.1f} Mbit/s per camera, "
              f"{image_bits * args.rate * len(sizes) / 1e9:.2f} Gbit/s for the chain")


if __name__ == "__main__":
    main()
