"""Seeded corruptions of the images of an intact MCAP recording (`payload_variants`),
and the check that `--recover` drops just the corrupt frame (`recovered_as_expected`).

The container's own corruptions are `fuzzing`'s; here the file is written again by the
`mcap` library (`rewrite`: every CRC right) with one CompressedImage payload changed: a
JPEG colour file, a compressedDepth PNG or its 12-byte config header, flipped, zeroed,
cut into or cut short. `fuzzing.judge` sorts the outcomes; tests/test_recording_fuzz.py
and tools/fuzz_recording.py run them.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Iterator

import numpy as np

from hrcdata.recording.fuzzing import Variant

PAYLOAD_KINDS = ("flip", "zero", "excise", "truncate")
_COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"


def rewrite(data: bytes, edit=None) -> bytes:
    """`data` written again by the `mcap` library's writer, message for message (its
    schemas, channels, metadata, chunk compression; every CRC recomputed), each message's
    bytes through `edit(index, topic, schema_name, data) -> data` where given."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    reader = make_reader(io.BytesIO(data))
    summary, header = reader.get_summary(), reader.get_header()
    compressions = {c.compression for c in summary.chunk_indexes} if summary else set()
    compression = CompressionType[(compressions.pop() if len(compressions) == 1 else "").upper() or "NONE"]
    out = io.BytesIO()
    writer = Writer(out, compression=compression, chunk_size=256 * 1024)
    writer.start(header.profile, header.library)
    schemas, channels = {}, {}
    for index, (schema, channel, message) in enumerate(reader.iter_messages(log_time_order=False)):
        if schema is not None and schema.id not in schemas:
            schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
        if channel.id not in channels:
            channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                           schemas.get(schema.id, 0) if schema else 0, dict(channel.metadata))
        payload = message.data if edit is None else edit(index, channel.topic, schema.name if schema else "", message.data)
        writer.add_message(channels[channel.id], message.log_time, payload, message.publish_time, message.sequence)
    for record in make_reader(io.BytesIO(data)).iter_metadata():
        writer.add_metadata(record.name, dict(record.metadata))
    writer.finish()
    return out.getvalue()


def _image_messages(data: bytes) -> list[tuple[int, str]]:
    """(index in file order, topic) of every CompressedImage message."""
    from mcap.reader import make_reader

    return [(i, channel.topic) for i, (schema, channel, _) in enumerate(make_reader(io.BytesIO(data)).iter_messages(log_time_order=False))
            if schema is not None and schema.name == _COMPRESSED_IMAGE]


def _corrupt_payload(payload: bytes, region: str, kind: str, rng) -> bytes:
    """`payload` (a CompressedImage's data) with one corruption in `region`: "jpeg" or
    "png" (the file after any config header), "compressedDepth header" (its 12 bytes)."""
    start, end = (0, 12) if region == "compressedDepth header" else (12 if region == "png" else 0, len(payload))
    at = int(rng.integers(start, end))
    if kind == "flip":
        out = bytearray(payload)
        out[at] ^= int(rng.integers(1, 256))
        return bytes(out)
    length = min(int(rng.integers(1, 65 if region != "compressedDepth header" else 12)), end - at)
    if kind == "zero":
        return payload[:at] + bytes(length) + payload[at + length:]
    if kind == "excise":
        return payload[:at] + payload[at + length:]
    return payload[:at]  # truncate


def payload_variants(data: bytes, seed: int, count: int) -> Iterator[Variant]:
    """`count` copies of the file `data` (as `rewrite` writes it: compare with
    `rewrite(data)`) with one compressed colour (JPEG) or compressedDepth (header, PNG)
    payload corrupted, each region and kind in turn. A JPEG changed anywhere but at its
    end may decode to other pixels (JPEG has no checksum: `Variant.expect` "pixels");
    a PNG has CRCs and zlib's Adler-32, and 16UC1 depth does not read its header's
    quantisation: every other variant is refused or reads identically."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(seed)
    images = _image_messages(data)
    colour = [m for m in images if m[1].endswith("/compressed")]
    depth = [m for m in images if m[1].endswith("/compressedDepth")]
    plan = [(region, kind) for region in ("jpeg", "png", "compressedDepth header") for kind in PAYLOAD_KINDS]
    for i in range(count):
        region, kind = plan[i % len(plan)]
        pool = colour if region == "jpeg" else depth
        if not pool:
            continue
        index, topic = pool[int(rng.integers(len(pool)))]

        def edit(at, _topic, _schema, raw, index=index, region=region, kind=kind):
            if at != index:
                return raw
            msg = store.deserialize_cdr(raw, _COMPRESSED_IMAGE)
            msg.data = np.frombuffer(_corrupt_payload(bytes(msg.data), region, kind, rng), np.uint8)
            return store.serialize_cdr(msg, _COMPRESSED_IMAGE)

        expect = "pixels" if region == "jpeg" and kind != "truncate" else "corrupt"
        yield Variant(f"payload {kind}", region, index, rewrite(data, edit), expect)


def recovered_as_expected(path: str | Path, original_frames: int, cli) -> str:
    """Why `record info --recover` on a variant refused without it misread it ("" when it
    read every frame but the corrupt one and listed that one, in one line naming the
    topic and stamp): the check that a payload variant's recovery drops just its frame."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli(["record", "info", "--recover", "--json", str(path)])
    if code != 0:
        return f"--recover refused it: {err.getvalue().strip()[:300]}"
    info = json.loads(out.getvalue())
    dropped = [d for d in info["dropped"] if "dropped the frame at" in d]
    if len(dropped) != 1 or "\n" in dropped[0] or " ns: " not in dropped[0]:
        return f"--recover listed {info['dropped']}"
    if info["synchronised_frames"] != original_frames - 1:
        return f"--recover read {info['synchronised_frames']} of {original_frames} frames, not all but one"
    return ""


def payload_campaign(source: str | Path, count: int, seed: int, directory: Path, cli, time_limit_s: float = 60.0) -> dict:
    """`count` payload variants of the recording `source`, each judged (`fuzzing.judge`,
    against `rewrite` of the original) and, where refused, read with `--recover`
    (`recovered_as_expected`) in `directory`: outcomes per region, kind and verdict, the
    first defects. `cli` is `hrcdata.cli.main` (this module stays below the CLI)."""
    from collections import Counter

    from hrcdata.recording.fuzzing import BAD_OUTCOMES, digest, judge
    from hrcdata.recording.info import summarise

    data = Path(source).read_bytes()
    original = Path(directory) / "original.mcap"
    original.write_bytes(rewrite(data))
    reference, info = digest(original), summarise(original)
    outcomes: Counter = Counter()
    bad, unrecovered = [], []
    path = Path(directory) / "variant.mcap"
    for v in payload_variants(data, seed, count):
        path.write_bytes(v.data)
        outcome, detail = judge(path, reference, info.to_json(), cli, time_limit_s, expect=v.expect)
        outcomes[f"{v.region} {v.kind.split()[-1]}: {outcome}"] += 1
        if outcome in BAD_OUTCOMES:
            bad.append((v.name, outcome, detail))
        if outcome == "clean error" and (why := recovered_as_expected(path, info.synchronised_frames, cli)):
            unrecovered.append((v.name, why))
    path.unlink(missing_ok=True)
    return {"file": str(source), "variants": sum(outcomes.values()), "outcomes": dict(sorted(outcomes.items())),
            "defects": len(bad), "first_defects": bad[:5], "recover_failures": len(unrecovered), "first_recover_failures": unrecovered[:5]}
