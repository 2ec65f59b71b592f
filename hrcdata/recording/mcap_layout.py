"""A well-formed MCAP file taken apart and written back (`McapLayout`), for the fuzzer.

`McapLayout.parse(data)` splits a file into its header, its data section (chunk groups:
a chunk record and the Message Index records after it; other records as raw bytes) and
its summary records; `build` writes it back with every offset, chunk index, summary
offset and CRC recomputed (CRCs only where the original had them). `hrcdata.recording.
fuzzing` edits a layout so that one declaration of a file lies consistently, or so that
the file stays valid.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

from hrcdata.recording.mcap_records import (
    FOOTER_BYTES, MAGIC, OP_CHUNK, OP_CHUNK_INDEX, OP_DATA_END, OP_MESSAGE_INDEX, OP_STATISTICS, OP_SUMMARY_OFFSET,
    iter_records,
)

_CHUNK_INDEX_TIMES = struct.Struct("<QQ")


def record_bytes(opcode: int, content: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(content)) + content


@dataclass
class ChunkGroup:
    """A chunk record and the Message Index records after it: channel -> entries."""

    chunk: bytes  # the whole record
    indexes: dict[int, bytes]  # channel -> the entries block (log time, offset pairs)

    @property
    def times(self) -> tuple[int, int]:
        return _CHUNK_INDEX_TIMES.unpack_from(self.chunk, 9)

    def counts(self) -> dict[int, int]:
        return {channel: len(entries) // 16 for channel, entries in self.indexes.items()}


@dataclass
class McapLayout:
    """A well-formed MCAP file taken apart: its data section as chunk groups and other
    records, its summary records; `build` writes it back with every offset, chunk
    index, summary offset and CRC recomputed (CRCs only where the original had them)."""

    header: bytes
    data: list  # ChunkGroup or raw record bytes (schemas, channels, loose messages...)
    summary: list[tuple[int, bytes]]  # (opcode, content) as the original has them
    data_crc: bool
    summary_crc: bool
    offset_groups: list[int]  # the opcodes of the original's summary offsets, in order

    @classmethod
    def parse(cls, data: bytes) -> "McapLayout":
        footer = len(data) - len(MAGIC) - FOOTER_BYTES
        summary_start, summary_offset_start, summary_crc = struct.unpack_from("<QQI", data, footer + 9)
        header_end = len(MAGIC) + 9 + struct.unpack_from("<Q", data, len(MAGIC) + 1)[0]
        items: list = []
        data_crc = False
        for opcode, c in iter_records(data, header_end, summary_start or summary_offset_start or footer):
            raw = bytes(data[c.pos - 9 : c.end])
            if opcode == OP_CHUNK:
                items.append(ChunkGroup(raw, {}))
            elif opcode == OP_MESSAGE_INDEX and items and isinstance(items[-1], ChunkGroup):
                channel = struct.unpack_from("<H", data, c.pos)[0]
                size = struct.unpack_from("<I", data, c.pos + 2)[0]
                items[-1].indexes[channel] = bytes(data[c.pos + 6 : c.pos + 6 + size])
            elif opcode == OP_DATA_END:
                data_crc = struct.unpack_from("<I", data, c.pos)[0] != 0
                break
            else:
                items.append(raw)
        summary, groups = [], []
        if summary_start:
            for opcode, c in iter_records(data, summary_start, summary_offset_start or footer):
                summary.append((opcode, bytes(data[c.pos : c.end])))
        if summary_offset_start:
            groups = [data[c.pos] for _, c in iter_records(data, summary_offset_start, footer)]
        return cls(bytes(data[len(MAGIC) : header_end]), items, summary, data_crc, summary_crc != 0, groups)

    def chunks(self) -> list[ChunkGroup]:
        return [item for item in self.data if isinstance(item, ChunkGroup)]

    def statistics(self) -> bytes | None:
        return next((c for op, c in self.summary if op == OP_STATISTICS), None)

    def recounted_statistics(self) -> bytes:
        """The Statistics record's content as the data section now is (what an honest
        writer of this file would have written)."""
        old = self.statistics()
        head = list(struct.unpack_from("<QHIIIIQQ", old, 0))
        counts: dict[int, int] = {}
        times = []
        for group in self.chunks():
            for channel, n in group.counts().items():
                counts[channel] = counts.get(channel, 0) + n
            times.append(group.times)
        head[0], head[5] = sum(counts.values()), len(times)
        head[6], head[7] = min(t[0] for t in times), max(t[1] for t in times)
        entries = b"".join(struct.pack("<HQ", channel, n) for channel, n in sorted(counts.items()))
        return struct.pack("<QHIIIIQQ", *head) + struct.pack("<I", len(entries)) + entries

    def build(self, *, statistics: bytes | None = None, chunk_index_edit=None) -> bytes:
        """The file's bytes. `statistics`: the Statistics content to write (default: the
        original's); `chunk_index_edit(i, fields) -> fields`: change the i-th chunk
        index's fields (a dict) before it is written."""
        out = bytearray(MAGIC + self.header)
        indexes = []
        for item in self.data:
            if not isinstance(item, ChunkGroup):
                out += item
                continue
            start = len(out)
            out += item.chunk
            offsets, mi_start = {}, len(out)
            for channel, entries in item.indexes.items():
                offsets[channel] = len(out)
                out += record_bytes(OP_MESSAGE_INDEX, struct.pack("<HI", channel, len(entries)) + entries)
            c = 9 + 28  # the chunk's compression string follows start, end, size and CRC
            name_length = struct.unpack_from("<I", item.chunk, c)[0]
            compression = item.chunk[c + 4 : c + 4 + name_length]
            compressed_size = struct.unpack_from("<Q", item.chunk, c + 4 + name_length)[0]
            usize = struct.unpack_from("<Q", item.chunk, 9 + 16)[0]
            fields = {"start_time": item.times[0], "end_time": item.times[1], "offset": start, "length": len(item.chunk),
                      "message_index_offsets": offsets, "message_index_length": len(out) - mi_start,
                      "compression": compression, "compressed_size": compressed_size, "uncompressed_size": usize}
            if chunk_index_edit is not None:
                fields = chunk_index_edit(len(indexes), fields)
            indexes.append(fields)
        out += record_bytes(OP_DATA_END, struct.pack("<I", zlib.crc32(out) if self.data_crc else 0))
        summary_start = len(out) if self.summary else 0
        groups: dict[int, list[int]] = {}  # opcode -> [start, end]
        wrote_indexes = False

        def put(opcode: int, content: bytes) -> None:
            start = len(out)
            out.extend(record_bytes(opcode, content))
            group = groups.setdefault(opcode, [start, start])
            group[1] = len(out)

        for opcode, content in self.summary:
            if opcode == OP_CHUNK_INDEX:
                if not wrote_indexes:
                    for f in indexes:
                        entries = b"".join(struct.pack("<HQ", ch, at) for ch, at in f["message_index_offsets"].items())
                        put(OP_CHUNK_INDEX, struct.pack("<QQQQ", f["start_time"], f["end_time"], f["offset"], f["length"])
                            + struct.pack("<I", len(entries)) + entries + struct.pack("<QI", f["message_index_length"], len(f["compression"]))
                            + f["compression"] + struct.pack("<QQ", f["compressed_size"], f["uncompressed_size"]))
                    wrote_indexes = True
            elif opcode == OP_STATISTICS and statistics is not None:
                put(opcode, statistics)
            else:
                put(opcode, content)
        offsets_start = len(out) if self.offset_groups else 0
        previous_end = summary_start
        for opcode in self.offset_groups:  # an empty group points where it would begin
            start, end = groups.get(opcode, (previous_end, previous_end))
            previous_end = end
            out += record_bytes(OP_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, start, end - start))
        footer = struct.pack("<BQQQ", 2, 20, summary_start, offsets_start)
        crc = zlib.crc32(bytes(out[summary_start:]) + footer) if self.summary and self.summary_crc else 0
        return bytes(out) + footer + struct.pack("<I", crc) + MAGIC
