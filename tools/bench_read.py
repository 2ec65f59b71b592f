"""Read throughput of a compressed recording: `Recording.frames()` against the `mcap`
library's own reader with OpenCV decoding the same images (issue 28).

    nice .venv/bin/python tools/bench_read.py COMPRESSED.mcap [RAW.mcap] [--repeats 3] [--frames N]

On one file, in one run, interleaved and repeated (the median of each is kept; these
machines are shared and noisy):
- hrcdata_frames: `Recording.frames()`: every camera's JPEG colour decoded to RGB uint8,
  its compressedDepth PNG to float32 metres (NaN = no depth), paired by stamp, with every
  integrity check of the reader (chunk CRCs, index cross-checks, schemas, each decoder's
  warnings on fd 2 caught);
- reference: `mcap.reader.make_reader(f, decoder_factories=[mcap_ros2 DecoderFactory()])
  .iter_decoded_messages(topics=the colour and depth topics)`, each colour
  `cv2.imdecode(..., IMREAD_COLOR)` then `cv2.cvtColor(BGR2RGB)`, each depth
  `cv2.imdecode(data[12:], IMREAD_UNCHANGED)` to metres with NaN where 0: the same arrays,
  no pairing, no checks beyond what the `mcap` library does by default;
- mcap_decoded: the same iteration without decoding any image (what the container and
  CDR cost, so the image decoding's share shows).
With RAW.mcap (the same seed recorded `--image-transport raw`), `Recording.frames()` on
it too, in the same rotation. `--frames N` stops each pass after N camera frames (a
long recording's first N). Rates are camera frames per second (a colour and its depth).
Prints one JSON line, with the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hrcdata.recording import Recording


def hrcdata_frames(path: Path, limit: int | None) -> int:
    n = 0
    with Recording(path) as rec:
        for synced in rec.frames():
            n += len(synced.frames)
            if limit is not None and n >= limit:
                break
    return n


def _image_topics(path: Path) -> list[str]:
    with open(path, "rb") as f:
        channels = make_reader(f).get_summary().channels.values()
    return sorted(c.topic for c in channels if c.topic.endswith(("/compressed", "/compressedDepth")))


def _messages(path: Path, limit: int | None, decode: bool) -> int:
    colour = depth = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=_image_topics(path)):
            data = np.frombuffer(msg.data, np.uint8) if not isinstance(msg.data, np.ndarray) else msg.data
            if channel.topic.endswith("/compressedDepth"):
                if decode:
                    metres = cv2.imdecode(data[12:], cv2.IMREAD_UNCHANGED).astype(np.float32) / np.float32(1000.0)
                    metres[metres == 0] = np.nan
                depth += 1
            else:
                if decode:
                    cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
                colour += 1
            if limit is not None and min(colour, depth) >= limit:
                break
    return min(colour, depth)


def reference(path: Path, limit: int | None) -> int:
    return _messages(path, limit, decode=True)


def mcap_decoded(path: Path, limit: int | None) -> int:
    return _messages(path, limit, decode=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("compressed", type=Path)
    parser.add_argument("raw", type=Path, nargs="?")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--frames", type=int, default=None, help="camera frames per pass [default: the whole file]")
    args = parser.parse_args()
    passes = {"hrcdata_frames": (hrcdata_frames, args.compressed), "reference": (reference, args.compressed),
              "mcap_decoded": (mcap_decoded, args.compressed)}
    if args.raw is not None:
        passes["hrcdata_frames_raw"] = (hrcdata_frames, args.raw)
    load_before = os.getloadavg()
    seconds: dict[str, list[float]] = {name: [] for name in passes}
    frames: dict[str, int] = {}
    for repeat in range(args.repeats):
        order = list(passes)[repeat % len(passes):] + list(passes)[:repeat % len(passes)]  # rotated: no fixed first
        for name in order:
            read, path = passes[name]
            start = time.perf_counter()
            frames[name] = read(path, args.frames)
            seconds[name].append(time.perf_counter() - start)
    median = {name: statistics.median(values) for name, values in seconds.items()}
    rate = {name: round(frames[name] / s, 1) for name, s in median.items()}
    print(json.dumps({
        "compressed": str(args.compressed), "raw": None if args.raw is None else str(args.raw),
        "repeats": args.repeats, "camera_frames": frames, "camera_frames_per_s": rate,
        "ratio_to_reference": {name: round(rate[name] / rate["reference"], 3) for name in rate},
        "seconds": {name: [round(v, 3) for v in values] for name, values in seconds.items()},
        "load_before": [round(x, 2) for x in load_before], "load_after": [round(x, 2) for x in os.getloadavg()],
    }))


if __name__ == "__main__":
    main()
