"""A minimal MCAP writer with the conformance suite's feature switches.

No tests here. The MCAP project's conformance suite writes every combination of:
ch (messages in a chunk), mx (message indexes), st (statistics), rsh / rch (schemas /
channels repeated in the summary), chx (chunk indexes), sum (summary offsets), pad
(extra bytes at the end of records, which readers must skip). This writer follows the
specification (website/docs/spec/index.md of foxglove/mcap) directly, so files the
`mcap` writer never produces (a summary without channels, chunks without indexes)
can be read back.
"""

from __future__ import annotations

import itertools
import struct
import zlib
from dataclasses import dataclass

MAGIC = b"\x89MCAP0\r\n"
FEATURES = ("ch", "mx", "st", "rsh", "rch", "chx", "sum", "pad")
PAD = b"\xee" * 5


def valid_feature_sets() -> list[frozenset]:
    """Every combination the conformance generator keeps."""
    out = []
    for n in range(len(FEATURES) + 1):
        for combo in itertools.combinations(FEATURES, n):
            f = frozenset(combo)
            if ({"chx", "mx"} & f) and "ch" not in f:
                continue
            if "sum" in f and not ({"chx", "rsh", "rch", "st"} & f):
                continue
            out.append(f)
    return out


def _string(s: str) -> bytes:
    data = s.encode()
    return struct.pack("<I", len(data)) + data


def _map(items: dict, key_format: str, value_format) -> bytes:
    body = b"".join((_string(k) if key_format == "s" else struct.pack("<" + key_format, k)) + value_format(v) for k, v in items.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, body: bytes, pad: bool, extensible: bool = True) -> bytes:
    if pad and extensible:
        body += PAD
    return struct.pack("<BQ", opcode, len(body)) + body


@dataclass(frozen=True)
class Message:
    channel_id: int
    log_time: int
    data: bytes
    sequence: int = 0


def build(features: frozenset, schemas: list[tuple[int, str, str, bytes]], channels: list[tuple[int, int, str, str]],
          messages: list[Message]) -> bytes:
    """The bytes of an MCAP file holding `schemas` (id, name, encoding, data),
    `channels` (id, schema id, topic, message encoding) and `messages`."""
    pad = "pad" in features
    schema_records = [_record(3, struct.pack("<H", i) + _string(n) + _string(e) + struct.pack("<I", len(d)) + d, pad) for i, n, e, d in schemas]
    channel_records = [_record(4, struct.pack("<HH", i, s) + _string(t) + _string(e) + _map({}, "s", _string), pad) for i, s, t, e in channels]
    out = bytearray(MAGIC + _record(1, _string("ros2") + _string("hrcdata tests"), pad))
    chunk_indexes = []
    if "ch" in features:
        records = bytearray(b"".join(schema_records + channel_records))
        offsets: dict[int, list[tuple[int, int]]] = {}
        for m in messages:
            offsets.setdefault(m.channel_id, []).append((m.log_time, len(records)))
            records += _record(5, struct.pack("<HIQQ", m.channel_id, m.sequence, m.log_time, m.log_time) + m.data, pad, extensible=False)
        start, end = min(m.log_time for m in messages), max(m.log_time for m in messages)
        body = struct.pack("<QQQI", start, end, len(records), zlib.crc32(records)) + _string("") + struct.pack("<Q", len(records)) + bytes(records)
        chunk_at = len(out)
        out += _record(6, body, pad)
        chunk_length = len(out) - chunk_at
        index_offsets = {}
        if "mx" in features:
            for channel, entries in offsets.items():
                index_offsets[channel] = len(out)
                array = b"".join(struct.pack("<QQ", t, o) for t, o in entries)
                out += _record(7, struct.pack("<H", channel) + struct.pack("<I", len(array)) + array, pad)
        index_length = len(out) - chunk_at - chunk_length
        chunk_indexes.append(_record(8, struct.pack("<QQQQ", start, end, chunk_at, chunk_length) + _map(index_offsets, "H", lambda v: struct.pack("<Q", v))
                                     + struct.pack("<Q", index_length) + _string("") + struct.pack("<QQ", len(records), len(records)), pad))
    else:
        out += b"".join(schema_records + channel_records)
        for m in messages:
            out += _record(5, struct.pack("<HIQQ", m.channel_id, m.sequence, m.log_time, m.log_time) + m.data, pad, extensible=False)
    out += _record(15, struct.pack("<I", zlib.crc32(out)), pad, extensible=False)
    summary_start = len(out)
    groups = []

    def group(opcode: int, records: list[bytes]) -> None:
        if records:
            groups.append((opcode, len(out), sum(map(len, records))))
            out.extend(b"".join(records))

    group(3, schema_records if "rsh" in features else [])
    group(4, channel_records if "rch" in features else [])
    if "st" in features:
        counts: dict[int, int] = {}
        for m in messages:
            counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
        times = [m.log_time for m in messages]
        body = struct.pack("<QHIIIIQQ", len(messages), len(schemas), len(channels), 0, 0, len(chunk_indexes), min(times), max(times))
        group(11, [_record(11, body + _map(counts, "H", lambda v: struct.pack("<Q", v)), pad)])
    group(8, chunk_indexes if "chx" in features else [])
    has_summary = len(out) != summary_start
    summary_offset_start = 0
    if "sum" in features:
        summary_offset_start = len(out)
        for opcode, start, length in groups:
            out += _record(14, struct.pack("<BQQ", opcode, start, length), pad)
    footer_head = struct.pack("<BQQQ", 2, 20, summary_start if has_summary else 0, summary_offset_start)
    crc = zlib.crc32(footer_head, zlib.crc32(bytes(out[summary_start:])))
    return bytes(out) + footer_head + struct.pack("<I", crc) + MAGIC
