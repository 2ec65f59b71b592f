"""Seeded corruptions of an MCAP recording, and the verdict on how the reader met each.

Used by tests/test_recording_fuzz.py and tools/fuzz_recording.py. `variants(data,
seed, count)` yields corrupted copies of one file's bytes: one-byte flips in each
region of the file (magic, header, data-section records, chunk headers, chunk
payloads, message indexes, summary schemas, channels, chunk indexes, statistics,
summary offsets, footer), truncations, zeroed and excised ranges, a chunk inserted a
second time, and a valid chunk written over another. `judge` runs `hrcdata record
info` on a variant and sorts the outcome:

- "clean error": exit code != 0 and exactly one `hrcdata: error:` line on stderr;
- "identical": exit 0 and everything the reader yields equals the original's;
- "different data": exit 0 but something read differs from the original (a defect);
- "messy error": a non-zero exit with more or other stderr (a defect);
- "traceback": an exception escaped (a defect); "hang": no verdict in time (a defect).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import signal
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from hrcdata.recording.mcap_records import (
    FOOTER_BYTES, MAGIC, OP_CHUNK, OP_DATA_END, OP_MESSAGE_INDEX, iter_records,
)

GOOD_OUTCOMES = ("clean error", "identical")
BAD_OUTCOMES = ("different data", "messy error", "traceback", "hang")
_REGION_NAMES = {
    1: "header", 3: "data schema", 4: "data channel", 5: "data message", 7: "message index", 9: "attachment",
    12: "metadata", 15: "data end",
}
_SUMMARY_NAMES = {3: "summary schema", 4: "summary channel", 8: "chunk index", 10: "attachment index", 11: "statistics", 13: "metadata index"}


@dataclass(frozen=True)
class Variant:
    kind: str  # flip, truncate, zero, excise, duplicate chunk, overwrite chunk
    region: str
    offset: int
    data: bytes

    @property
    def name(self) -> str:
        return f"{self.kind} {self.region} @{self.offset}"


def regions(data: bytes) -> dict[str, list[tuple[int, int]]]:
    """Byte ranges [start, end) of each region of a well-formed MCAP file."""
    out: dict[str, list[tuple[int, int]]] = {"magic": [(0, len(MAGIC)), (len(data) - len(MAGIC), len(data))]}
    footer = len(data) - len(MAGIC) - FOOTER_BYTES
    out["footer"] = [(footer, footer + FOOTER_BYTES)]
    summary_start, summary_offset_start, _ = struct.unpack_from("<QQI", data, footer + 9)
    data_end = summary_start or footer
    for opcode, c in iter_records(data, len(MAGIC), data_end):
        start = c.pos - 9
        if opcode == OP_CHUNK:
            # opcode, length, 3 x u64 + u32, compression string, u64 size: then the payload
            name_length = struct.unpack_from("<I", data, start + 9 + 28)[0]
            payload = start + 9 + 28 + 4 + name_length + 8
            out.setdefault("chunk header", []).append((start, payload))
            out.setdefault("chunk payload", []).append((payload, c.end))
        else:
            out.setdefault(_REGION_NAMES.get(opcode, "private record"), []).append((start, c.end))
    if summary_start:
        end = summary_offset_start or footer
        for opcode, c in iter_records(data, summary_start, end):
            out.setdefault(_SUMMARY_NAMES.get(opcode, "summary record"), []).append((c.pos - 9, c.end))
        if summary_offset_start:
            out["summary offsets"] = [(summary_offset_start, footer)]
    return out


def chunk_spans(data: bytes) -> list[tuple[int, int]]:
    """[start, end) of each chunk record with the message indexes that follow it."""
    footer = len(data) - len(MAGIC) - FOOTER_BYTES
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0]
    spans: list[list[int]] = []
    for opcode, c in iter_records(data, len(MAGIC), summary_start or footer):
        if opcode == OP_CHUNK:
            spans.append([c.pos - 9, c.end])
        elif opcode == OP_MESSAGE_INDEX and spans and spans[-1][1] == c.pos - 9:
            spans[-1][1] = c.end
        elif opcode == OP_DATA_END:
            break
    return [(a, b) for a, b in spans]


def without_crcs(data: bytes) -> bytes:
    """The file with every CRC set to 0 ("not available"), as writers without CRCs
    (the `rosbags` MCAP writer, libmcap with noChunkCRC) leave them."""
    out = bytearray(data)
    footer = len(out) - len(MAGIC) - FOOTER_BYTES
    struct.pack_into("<I", out, footer + 9 + 16, 0)
    summary_start = struct.unpack_from("<Q", out, footer + 9)[0]
    for opcode, c in iter_records(bytes(out), len(MAGIC), summary_start or footer):
        if opcode == OP_CHUNK:
            struct.pack_into("<I", out, c.pos + 24, 0)  # after start, end and uncompressed size
        elif opcode == OP_DATA_END:
            struct.pack_into("<I", out, c.pos, 0)
    return bytes(out)


def without_summary(data: bytes) -> bytes:
    """The file with its summary and summary offset sections cut out (valid MCAP: the
    summary is optional), the footer pointing at none."""
    footer = len(data) - len(MAGIC) - FOOTER_BYTES
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0] or footer
    tail = struct.pack("<BQQQI", 2, 20, 0, 0, 0) + MAGIC
    return data[:summary_start] + tail


def variants(data: bytes, seed: int, count: int) -> Iterator[Variant]:
    """`count` corrupted copies of `data`, the same for the same seed; each kind and
    region takes its turn (round robin), so every region is hit."""
    rng = np.random.default_rng(seed)
    spans = {name: ranges for name, ranges in regions(data).items()}
    chunks = chunk_spans(data)
    kinds = ["flip"] * len(spans) + ["zero", "excise", "truncate"] + (["duplicate chunk", "overwrite chunk"] if chunks else [])
    flip_regions = sorted(spans)
    for i in range(count):
        kind = kinds[i % len(kinds)]
        if kind == "flip":
            region = flip_regions[(i // len(kinds) + i) % len(flip_regions)]
            yield _flip(data, region, spans[region], rng)
        elif kind in ("zero", "excise"):
            region = flip_regions[int(rng.integers(len(flip_regions)))]
            start, end = spans[region][int(rng.integers(len(spans[region])))]
            at = int(rng.integers(start, end))
            length = min(int(rng.integers(1, 257)), len(data) - at)
            filler = bytes(length) if kind == "zero" else b""  # zeroed in place, or cut out
            yield Variant(kind, region, at, data[:at] + filler + data[at + length:])
        elif kind == "truncate":
            at = int(rng.integers(1, len(data)))
            yield Variant(kind, "file", at, data[:at])
        elif kind == "duplicate chunk":
            start, end = chunks[int(rng.integers(len(chunks)))]
            yield Variant(kind, "chunk", start, data[:end] + data[start:end] + data[end:])
        else:  # a valid copy of one chunk written over another (same file length)
            if len(chunks) < 2:
                continue
            a, b = rng.choice(len(chunks), size=2, replace=False)
            (src_start, src_end), (dst_start, _) = chunks[int(a)], chunks[int(b)]
            piece = data[src_start:src_end][: len(data) - dst_start]
            yield Variant(kind, "chunk", dst_start, data[:dst_start] + piece + data[dst_start + len(piece):])


def _flip(data: bytes, region: str, ranges: list[tuple[int, int]], rng) -> Variant:
    start, end = ranges[int(rng.integers(len(ranges)))]
    at = int(rng.integers(start, end))
    flipped = bytearray(data)
    flipped[at] ^= int(rng.integers(1, 256))
    return Variant("flip", region, at, bytes(flipped))


# ----------------------------------------------------------------------------- verdicts
def digest(path: str | Path) -> str:
    """sha256 of everything the reader yields for `path`: frames (stamps, pixels, depth,
    intrinsics, frame ids), /tf, /tf_static, /joint_states and ground truth."""
    from hrcdata.recording.reader import Recording

    h = hashlib.sha256()
    with Recording(path) as rec:
        for synced in rec.frames():
            h.update(str(synced.stamp_ns).encode())
            for name in sorted(synced.frames):
                f = synced.frames[name]
                h.update(f"{name} {f.stamp_ns} {f.frame_id} {f.intrinsics}".encode())
                h.update(f.color.tobytes())
                h.update(f.depth_m.tobytes())
        for static in (False, True):
            for message in rec.transforms(static=static):
                h.update(str(message.stamp_ns).encode())
                for tf in message.transforms:
                    h.update(f"{tf.parent} {tf.child}".encode() + np.asarray(tf.matrix).tobytes())
        for joints in rec.joint_states():
            h.update(repr(joints).encode())
        for truth in rec.groundtruth():
            h.update(f"{truth.stamp_ns} {truth.key} {json.dumps(truth.data, sort_keys=True)}".encode())
    return h.hexdigest()


class _Timeout(Exception):
    pass


@contextlib.contextmanager
def _time_limit(seconds: float):
    def expired(*_):
        raise _Timeout()

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _comparable_info(text: str) -> dict:
    info = json.loads(text)
    for key in ("path", "files", "size_bytes"):
        info.pop(key, None)
    return info


def judge(path: str | Path, original_digest: str, original_info: str, cli, time_limit_s: float = 30.0) -> tuple[str, str]:
    """(outcome, detail) of `hrcdata record info --json` and a full read on `path`;
    `cli` is the command-line entry point (`hrcdata.cli.main`), passed in so that this
    module stays below the CLI in the package graph."""
    from hrcdata.errors import HrcdataError

    out, err = io.StringIO(), io.StringIO()
    try:
        with _time_limit(time_limit_s), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli(["record", "info", "--json", str(path)])
            same = None
            if code == 0:
                try:
                    same = digest(path) == original_digest and _comparable_info(out.getvalue()) == _comparable_info(original_info)
                except HrcdataError as error:
                    return "different data", f"record info passed but reading raised: {error}"
    except _Timeout:
        return "hang", f"no verdict in {time_limit_s:g} s"
    except Exception as error:  # the defect this tool looks for
        return "traceback", f"{type(error).__name__}: {error}"
    lines = [line for line in err.getvalue().splitlines() if line.strip()]
    if code != 0:
        if len(lines) == 1 and lines[0].startswith("hrcdata: error: "):
            return "clean error", lines[0][len("hrcdata: error: "):]
        return "messy error", " | ".join(lines)[:500]
    if not same:
        return "different data", "exit 0 but the data read differs from the original"
    return "identical", ""
