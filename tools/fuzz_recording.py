"""Fuzz the reader with corrupted copies of a real recording; print the table by outcome.

    .venv/bin/python tools/fuzz_recording.py [RECORDING.mcap] [--variants 1000] [--structural 270] [--seed 0]

Without a RECORDING, records one short episode of the sorting cell (64x48, 1 s,
several chunks) with the simulator. Each input is fuzzed as written (chunk and summary
CRCs, as hrcdata writes them), without its summary section, and without any CRC (as
writers that leave them out produce): `hrcdata.recording.fuzzing` makes the variants
and judges each through `record info --json` plus a full read; `--structural` more per
input are rewritten whole so that one declaration lies consistently, or so that the
file stays valid (`structural_variants`). Prints one JSON line:
per input, the count of each outcome (in all and by kind of corruption), the regions of the defects (outcomes other than
"clean error" and "identical") and a few examples.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import json
import tempfile
import time
from pathlib import Path

from hrcdata.cli import main as cli
from hrcdata.recording.fuzzing import BAD_OUTCOMES, campaign, structural_variants, variants, without_crcs, without_summary


def simulated_recording(directory: Path) -> Path:
    """One short episode of the sorting cell, recorded through the CLI as a user would."""
    import contextlib
    import sys


    with contextlib.redirect_stdout(sys.stderr):  # stdout is for the one JSON line
        code = cli(["record", "sorting", "--out", str(directory), "--seconds", "1", "--width", "64", "--height", "48", "--jobs", "1", "--quiet"])
    if code != 0:
        raise SystemExit(f"recording the fuzz input failed (exit {code})")
    (path,) = sorted(directory.glob("*.mcap"))
    return path


def rechunked(path: Path, directory: Path) -> Path:
    """The recording rewritten with mcap's writer in 16 KiB chunks (CRCs on, as hrcdata
    writes them), so chunk-level variants have several chunks to work with."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    out = directory / "rechunked.mcap"
    with open(path, "rb") as f, open(out, "wb") as g:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(g, chunk_size=16 * 1024, compression=CompressionType.LZ4, enable_crcs=True)
        writer.start("ros2", "hrcdata fuzz")
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in sorted(summary.schemas.items())}
        channel_ids = {
            cid: writer.register_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), c.metadata)
            for cid, c in sorted(summary.channels.items())
        }
        for _, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time, message.sequence)
        writer.finish()
    return out


def fuzz(data: bytes, directory: Path, count: int, structural: int, seed: int) -> dict:
    both = itertools.chain(variants(data, seed, count), structural_variants(data, seed, structural))
    results = campaign(data, directory, both, cli)
    outcomes: collections.Counter = collections.Counter()
    by_kind: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    defects: collections.Counter = collections.Counter()
    examples: list[str] = []
    for v, outcome, detail in results:
        outcomes[outcome] += 1
        by_kind[v.kind][outcome] += 1
        if outcome in BAD_OUTCOMES:
            defects[f"{outcome}: {v.kind} {v.region}"] += 1
            if len(examples) < 5:
                examples.append(f"{v.name}: {outcome}: {detail}")
    return {"bytes": len(data), "variants": len(results), "outcomes": dict(outcomes),
            "by_kind": {k: dict(c) for k, c in sorted(by_kind.items())}, "defects": dict(defects), "examples": examples}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", nargs="?", type=Path)
    parser.add_argument("--variants", type=int, default=1000)
    parser.add_argument("--structural", type=int, default=270)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hrcdata-fuzz-") as tmp:
        directory = Path(tmp)
        source = args.recording or simulated_recording(directory / "recorded")
        data = rechunked(source, directory).read_bytes()
        inputs = {"as written": data, "without summary": without_summary(data), "without CRCs": without_crcs(data)}
        results = {name: fuzz(d, directory, args.variants, args.structural, args.seed + i) for i, (name, d) in enumerate(inputs.items())}
    print(json.dumps({"recording": str(args.recording or "simulated sorting episode, 64x48, 1 s"), "seed": args.seed,
                      "seconds": round(time.perf_counter() - started, 1), "inputs": results}))


if __name__ == "__main__":
    main()
