"""Reading throughput of hrcdata's reader, as a ratio to the `mcap` library's own reader.

    .venv/bin/python tools/bench_reader.py RECORDING.mcap [--repeats 3] [--baseline DIR]

On one file, in one run, interleaved and repeated (the median of each is kept; these
machines are shared and noisy):
- mcap_iter: `mcap.reader.make_reader(f).iter_messages()` over every message (chunks
  decompressed, no CRC checks, nothing decoded): the reference;
- mcap_iter_crc: the same with `validate_crcs=True` (chunk CRCs checked);
- mcap_decoded: `iter_decoded_messages()` with mcap_ros2's decoder: every message
  decoded to Python objects;
- hrcdata_messages: `Recording.source.messages(every topic)`: every message, with all
  of hrcdata's integrity checks (chunk CRCs, index cross-checks, counts), not decoded;
- hrcdata_frames: `Recording.frames()`: every camera frame decoded to numpy colour and
  depth in metres, synchronised;
- hrcdata_info: `record info`'s pass (`summarise`): everything decoded and checked;
- with `--baseline DIR` (DIR holds another version's `hrcdata` package, e.g. from
  `git archive main hrcdata | tar -x -C DIR`): baseline_messages and baseline_frames,
  the same two passes by that version, each in a subprocess that times only its pass.
Prints one JSON line: MB/s of each (file bytes / seconds) and each one's ratio to
mcap_iter.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hrcdata.recording import Recording
from hrcdata.recording.info import summarise


def mcap_iter(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(len(m.data) for _, _, m in make_reader(f).iter_messages())


def mcap_iter_crc(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(len(m.data) for _, _, m in make_reader(f, validate_crcs=True).iter_messages())


def mcap_decoded(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())


def hrcdata_messages(path: Path) -> int:
    with Recording(path) as rec:
        return sum(1 for _ in rec.source.messages(list(rec.topic_types())))


def hrcdata_frames(path: Path) -> int:
    with Recording(path) as rec:
        return sum(1 for _ in rec.frames())


def hrcdata_info(path: Path) -> int:
    return summarise(path).synchronised_frames


_TIMED_PASS = """
import sys, time
from hrcdata.recording import Recording
start = time.perf_counter()
with Recording(sys.argv[2]) as rec:
    items = rec.source.messages(list(rec.topic_types())) if sys.argv[1] == "messages" else rec.frames()
    sum(1 for _ in items)
print(time.perf_counter() - start)
"""


def baseline(directory: Path, which: str):
    def read(path: Path) -> float:
        env = {**os.environ, "PYTHONPATH": str(directory)}
        out = subprocess.run([sys.executable, "-c", _TIMED_PASS, which, str(path)], env=env, check=True,
                             capture_output=True, text=True, cwd=directory)
        return float(out.stdout.split()[-1])

    return read


READERS = {"mcap_iter": mcap_iter, "mcap_iter_crc": mcap_iter_crc, "mcap_decoded": mcap_decoded, "hrcdata_messages": hrcdata_messages,
           "hrcdata_frames": hrcdata_frames, "hrcdata_info": hrcdata_info}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", type=Path, help="a folder holding another version's hrcdata package")
    args = parser.parse_args()
    readers = dict(READERS)
    if args.baseline:
        readers.update(baseline_messages=baseline(args.baseline, "messages"), baseline_frames=baseline(args.baseline, "frames"))
    size_mb = args.recording.stat().st_size / 1e6
    seconds: dict[str, list[float]] = {name: [] for name in readers}
    for _ in range(args.repeats):
        for name, read in readers.items():  # interleaved: a busy spell hits all alike
            start = time.perf_counter()
            timed = read(args.recording)
            seconds[name].append(timed if name.startswith("baseline") else time.perf_counter() - start)
    median = {name: statistics.median(values) for name, values in seconds.items()}
    mb_s = {name: round(size_mb / s, 1) for name, s in median.items()}
    print(json.dumps({
        "file": str(args.recording), "size_mb": round(size_mb, 1), "repeats": args.repeats, "mb_per_s": mb_s,
        "ratio_to_mcap_iter": {name: round(median["mcap_iter"] / s, 3) for name, s in median.items()},
        "seconds": {name: [round(v, 3) for v in values] for name, values in seconds.items()},
    }))


if __name__ == "__main__":
    main()
