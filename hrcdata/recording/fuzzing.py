"""Seeded corruptions of an MCAP recording, and the verdict on how the reader met each.

Used by tests/test_recording_fuzz.py and tools/fuzz_recording.py. `variants(data,
seed, count)` yields corrupted copies of one file's bytes: one-byte flips in each
region of the file (magic, header, data-section records, chunk headers, chunk
payloads, message indexes, summary schemas, channels, chunk indexes, statistics,
summary offsets, footer), truncations, zeroed and excised ranges, a chunk inserted a
second time, and a valid chunk written over another. `structural_variants` rewrites
the file whole (`McapLayout`) so that one declaration lies consistently (message
indexes emptied, dropped or pointing elsewhere, a chunk replaced and re-indexed, chunk
and statistics fields flipped) or so that it stays valid (a chunk written twice, no
message indexes). `payload_variants` leaves the container intact (written again by the
`mcap` library, every CRC right) and corrupts one image payload: a JPEG or a PNG
flipped, zeroed, cut short or cut into, a compressedDepth config header flipped, cut
short or cut into. `judge` runs `hrcdata record info` on a variant and sorts the outcome:

- "clean error": exit code != 0 and exactly one `hrcdata: error:` line on stderr;
- "identical": exit 0 and everything the reader yields equals the original's;
- "valid, read": a valid variant read as the `mcap` library reads it ("valid, refused",
  a defect, where it was refused);
- "other pixels": a JPEG changed where no checksum covers it (its entropy-coded data,
  its tables), decoded to other pixels of the same frames: JPEG cannot tell;
- "different data": exit 0 but something read differs from the original (a defect);
- "messy error": a non-zero exit with more or other stderr (a defect);
- "traceback": an exception escaped (a defect); "hang": no verdict in time (a defect).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import signal
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from hrcdata.recording.mcap_layout import ChunkGroup, McapLayout
from hrcdata.recording.mcap_records import (
    FOOTER_BYTES, MAGIC, OP_CHUNK, OP_DATA_END, OP_MESSAGE_INDEX, iter_records,
)

_REPEATED = "repeats the chunk at byte"  # record info's note on a chunk written twice
GOOD_OUTCOMES = ("clean error", "identical", "valid, read", "other pixels")
BAD_OUTCOMES = ("different data", "messy error", "traceback", "hang", "valid, refused")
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
    # "corrupt": refused, or read identically to the original; "valid": a valid file,
    # read as the `mcap` library reads it (`reference_counts`), never refused; "either":
    # nothing in the file can tell it from a valid one: refused, or read as a valid one;
    # "pixels": a JPEG payload changed: refused, identical, or read as other pixels.
    expect: str = "corrupt"
    note: str = ""  # what record info must say (in its notes) when it reads the variant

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
    # Without a summary or a data-section CRC, a chunk written twice is a valid file.
    layout = McapLayout.parse(data) if chunks else None
    copies = "either" if layout is not None and not layout.summary and not layout.data_crc else "corrupt"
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
            yield Variant(kind, "chunk", start, data[:end] + data[start:end] + data[end:], copies, _REPEATED)
        else:  # a valid copy of one chunk written over another (same file length)
            if len(chunks) < 2:
                continue
            a, b = rng.choice(len(chunks), size=2, replace=False)
            (src_start, src_end), (dst_start, _) = chunks[int(a)], chunks[int(b)]
            piece = data[src_start:src_end][: len(data) - dst_start]
            yield Variant(kind, "chunk", dst_start, data[:dst_start] + piece + data[dst_start + len(piece):], copies, _REPEATED)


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


@contextlib.contextmanager
def _fd2_into(lines: list[str]):
    """The lines written to fd 2 (by C code, past sys.stderr) while the block runs."""
    import os
    import tempfile

    with tempfile.TemporaryFile() as capture:
        saved = os.dup(2)
        os.dup2(capture.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            lines += capture.read().decode(errors="replace").splitlines()


def _comparable_info(text: str) -> dict:
    info = json.loads(text)
    for key in ("path", "files", "size_bytes"):
        info.pop(key, None)
    return info


def _same_as_reference(info_text: str, reference: dict) -> bool:
    info = json.loads(info_text)
    return ({t["topic"]: t["count"] for t in info["topics"] if t["count"]} == reference["topics"]
            and (info["start_ns"], info["end_ns"]) == (reference["start_ns"], reference["end_ns"]))


def judge(path: str | Path, original_digest: str, original_info: str, cli, time_limit_s: float = 30.0, *,
          expect: str = "corrupt", note: str = "") -> tuple[str, str]:
    """(outcome, detail) of `hrcdata record info --json` and a full read on `path`;
    `cli` is the command-line entry point (`hrcdata.cli.main`), passed in so that this
    module stays below the CLI in the package graph. `expect`: see `Variant.expect`; a
    file read as a valid one is "valid, read", a valid one refused "valid, refused";
    `note`: what its notes must say when it is read as a valid one."""
    valid = expect in ("valid", "either")
    from hrcdata.errors import HrcdataError

    out, err, native = io.StringIO(), io.StringIO(), []
    try:
        with _time_limit(time_limit_s), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            with _fd2_into(native):  # what C code (a decoder) prints beside the error line
                code = cli(["record", "info", "--json", str(path)])
            same = None
            if code == 0 and valid:
                try:
                    digest(path)
                except HrcdataError as error:
                    return "different data", f"record info passed but reading raised: {error}"
                if not _same_as_reference(out.getvalue(), reference_counts(path)):
                    return "different data", "a valid file read otherwise than the mcap library reads it"
                if note and not any(note in n for n in json.loads(out.getvalue())["notes"]):
                    return "different data", f"read without the note {note!r}"
                return "valid, read", ""
            if code == 0:
                try:
                    same = digest(path) == original_digest and _comparable_info(out.getvalue()) == _comparable_info(original_info)
                except HrcdataError as error:
                    return "different data", f"record info passed but reading raised: {error}"
    except _Timeout:
        return "hang", f"no verdict in {time_limit_s:g} s"
    except Exception as error:  # the defect this tool looks for
        return "traceback", f"{type(error).__name__}: {error}"
    lines = [line for line in [*err.getvalue().splitlines(), *native] if line.strip()]
    if code != 0 and expect == "valid":
        return "valid, refused", " | ".join(lines)[:500]
    if code != 0:
        if len(lines) == 1 and lines[0].startswith("hrcdata: error: "):
            return "clean error", lines[0][len("hrcdata: error: "):]
        return "messy error", " | ".join(lines)[:500]
    if not same and expect == "pixels" and _comparable_info(out.getvalue()) == _comparable_info(original_info):
        return "other pixels", "the JPEG decodes to other pixels (no checksum covers them)"
    if not same:
        return "different data", "exit 0 but the data read differs from the original"
    return "identical", ""


# ----------------------------------------------------------------------------- structural mutations
# (the file model they edit is `hrcdata.recording.mcap_layout.McapLayout`)
# Byte flips rarely make a file that lies consistently: a changed index still disagrees
# with the CRCs, the offsets or the other copies. These variants are rewritten whole
# (`McapLayout.build`: every offset, index and CRC recomputed), so each holds exactly
# one inconsistency that only a cross-check of what the file declares against what its
# chunks decode to can find, or none at all (a valid file the reader must accept).

STRUCTURAL_KINDS = (
    "empty message index", "drop message index", "drop chunk's message indexes", "message index entry flip",
    "overwrite chunk, reindexed", "identical chunk (valid)", "chunk index time flip", "chunk time flip", "statistics flip",
)


def _flip_bit(value: int, rng, bits: int = 64) -> int:
    return value ^ (1 << int(rng.integers(bits)))


def structural_variants(data: bytes, seed: int, count: int) -> Iterator[Variant]:
    """`count` rewritten copies of `data` (see `McapLayout`), each kind in turn, with
    what a reader must make of each (`Variant.expect`)."""
    rng = np.random.default_rng(seed)
    layout = McapLayout.parse(data)
    kinds = [k for k in STRUCTURAL_KINDS if layout.statistics() is not None or k not in ("chunk index time flip", "statistics flip")]
    if not layout.chunks():
        return
    for i in range(count):
        kind = kinds[i % len(kinds)]
        work = McapLayout.parse(data)
        groups = work.chunks()
        at = int(rng.integers(len(groups)))
        group = groups[at]
        build: dict = {}
        expect = "corrupt"
        channels = sorted(group.indexes)
        channel = channels[int(rng.integers(len(channels)))] if channels else None
        if kind == "empty message index" and channel is not None:
            group.indexes[channel] = b""
        elif kind == "drop message index" and channel is not None:
            del group.indexes[channel]
        elif kind == "drop chunk's message indexes":
            group.indexes.clear()  # valid: message indexes are optional (an empty chunk index map)
        elif kind == "message index entry flip" and channel is not None and group.indexes[channel]:
            entries = bytearray(group.indexes[channel])
            which = int(rng.integers(len(entries) // 8)) * 8  # a log time or an offset
            struct.pack_into("<Q", entries, which, _flip_bit(struct.unpack_from("<Q", entries, which)[0], rng))
            group.indexes[channel] = bytes(entries)
        elif kind == "overwrite chunk, reindexed" and len(groups) > 1:
            source = groups[(at + 1 + int(rng.integers(len(groups) - 1))) % len(groups)]
            work.data[work.data.index(group)] = ChunkGroup(source.chunk, dict(source.indexes))
            if work.statistics() is None or source.counts() == group.counts():
                # Every declaration (recomputed CRCs, indexes, statistics whose counts still
                # hold) matches the content: a valid file with a chunk written twice.
                expect = "either"
        elif kind == "identical chunk (valid)":
            work.data.insert(work.data.index(group) + 1, ChunkGroup(group.chunk, dict(group.indexes)))
            if work.statistics() is not None:
                build["statistics"] = work.recounted_statistics()
            expect = "valid"
        elif kind == "chunk index time flip":
            field = "start_time" if rng.integers(2) else "end_time"

            def edit(index, fields, at=at, field=field):
                if index == at:
                    fields = {**fields, field: _flip_bit(fields[field], rng)}
                return fields

            build["chunk_index_edit"] = edit
        elif kind == "chunk time flip":  # the chunk's header and its index agree on the flipped time
            chunk = bytearray(group.chunk)
            where = 9 + 8 * int(rng.integers(2))
            struct.pack_into("<Q", chunk, where, _flip_bit(struct.unpack_from("<Q", chunk, where)[0], rng))
            group.chunk = bytes(chunk)
        elif kind == "statistics flip":
            stats = bytearray(work.statistics())
            # message_count, chunk_count, start, end, or one channel's count
            fields = [0, 22, 26, 34] + [46 + 2 + 10 * k for k in range((len(stats) - 46) // 10)]
            where = fields[int(rng.integers(len(fields)))]
            width = 4 if where == 22 else 8
            value = int.from_bytes(stats[where : where + width], "little")
            stats[where : where + width] = _flip_bit(value, rng, 8 * width).to_bytes(width, "little")
            build["statistics"] = bytes(stats)
        else:
            continue
        note = _REPEATED if kind in ("overwrite chunk, reindexed", "identical chunk (valid)") else ""
        yield Variant(kind, "structure", at, work.build(**build), expect, note)


def reference_counts(path: str | Path) -> dict:
    """Messages per topic and the first and last log time, as the `mcap` library reads
    `path`: the independent reference for a valid variant."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    times: list[int] = []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            times.append(message.log_time)
    return {"topics": counts, "start_ns": min(times, default=None), "end_ns": max(times, default=None)}


def campaign(data: bytes, directory: Path, variants_of: Iterator[Variant], cli, time_limit_s: float = 30.0) -> list[tuple[Variant, str, str]]:
    """(variant, outcome, detail) of each variant of the file `data`, judged in
    `directory` against the original's own reading (the variants without their bytes)."""
    original = directory / "original.mcap"
    original.write_bytes(data)
    from hrcdata.recording.info import summarise

    reference, info = digest(original), summarise(original).to_json()
    results = []
    for i, v in enumerate(variants_of):
        path = directory / f"variant_{i}.mcap"
        path.write_bytes(v.data)
        try:
            outcome, detail = judge(path, reference, info, cli, time_limit_s, expect=v.expect, note=v.note)
        finally:
            path.unlink()
        results.append((dataclasses.replace(v, data=b""), outcome, detail))  # the bytes are not kept
    return results

