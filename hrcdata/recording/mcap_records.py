"""MCAP records: field readers and the records the reader uses (MCAP specification,
"Records" and "Serialization"). Parsers read the fields they know and ignore any that
follow, as the specification asks of readers (records may grow new fields)."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Iterator

MAGIC = b"\x89MCAP0\r\n"
FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
MIN_BYTES = len(MAGIC) + FOOTER_BYTES + len(MAGIC)
U16, U32, U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
RECORD_HEAD = struct.Struct("<BQ")
MESSAGE_HEAD = struct.Struct("<HIQQ")
CHUNK_HEAD = struct.Struct("<QQQI")
CHUNK_INDEX_HEAD = struct.Struct("<QQQQ")
STATISTICS_HEAD = struct.Struct("<QHIIIIQQ")

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA = 8, 9, 10, 11, 12
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 13, 14, 15
SUMMARY_OPS = {OP_SCHEMA, OP_CHANNEL, OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA_INDEX}
# Records the specification defines and that never belong in the data section.
NOT_IN_DATA = {OP_HEADER, OP_FOOTER, OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA_INDEX, OP_SUMMARY_OFFSET}


class Malformed(Exception):
    """A record that does not parse; becomes a BadInputError with the file's name."""


# ----------------------------------------------------------------------------- field readers
class Cursor:
    """Reads MCAP fields from a buffer between `pos` and `end`, or raises Malformed."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf, pos: int, end: int):
        self.buf, self.pos, self.end = buf, pos, end

    def take(self, size: int) -> int:
        start = self.pos
        if size < 0 or start + size > self.end:
            raise Malformed(f"a field at byte {start} runs past the end of its record")
        self.pos = start + size
        return start

    def u16(self) -> int:
        return U16.unpack_from(self.buf, self.take(2))[0]

    def u32(self) -> int:
        return U32.unpack_from(self.buf, self.take(4))[0]

    def u64(self) -> int:
        return U64.unpack_from(self.buf, self.take(8))[0]

    def raw(self, size: int) -> bytes:
        start = self.take(size)
        return bytes(self.buf[start : start + size])

    def string(self) -> str:
        data = self.raw(self.u32())
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError as err:
            raise Malformed(f"a string at byte {self.pos - len(data)} is not UTF-8 ({err.reason})") from None

    def sized_block(self) -> "Cursor":
        """A cursor over a u32-length-prefixed block (arrays and maps)."""
        size = self.u32()
        start = self.take(size)
        return Cursor(self.buf, start, start + size)


def iter_records(buf, start: int, end: int, where: str = "") -> Iterator[tuple[int, Cursor]]:
    """(opcode, cursor over the record's fields) of the records in buf[start:end]."""
    pos = start
    while pos < end:
        if pos + 9 > end:
            raise Malformed(f"a record at byte {pos}{where} is cut off")
        opcode, length = RECORD_HEAD.unpack_from(buf, pos)
        record_end = pos + 9 + length
        if opcode == 0 or record_end > end:
            problem = "has opcode 0" if opcode == 0 else "runs past its section"
            raise Malformed(f"the record at byte {pos}{where} {problem}")
        yield opcode, Cursor(buf, pos + 9, record_end)
        pos = record_end


def items_of(block: Cursor, item) -> list:
    out = []
    while block.pos < block.end:
        out.append(item(block))
    return out


def string_map(c: Cursor) -> dict[str, str]:
    return dict(items_of(c.sized_block(), lambda b: (b.string(), b.string())))


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True)
class SchemaRecord:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRecord:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict = field(hash=False, compare=True)


def parse_schema(c: Cursor) -> SchemaRecord:
    sid, name, encoding = c.u16(), c.string(), c.string()
    return SchemaRecord(sid, name, encoding, c.raw(c.u32()))


def parse_channel(c: Cursor) -> ChannelRecord:
    return ChannelRecord(c.u16(), c.u16(), c.string(), c.string(), string_map(c))


@dataclass(eq=False)  # each chunk is itself: two byte-identical chunks are still two
class Chunk:
    """A chunk record as found in the data section (and its index, when there is one)."""

    offset: int
    length: int  # of the whole record, opcode and length prefix included
    start_time: int
    end_time: int
    uncompressed_size: int
    crc: int
    compression: str
    data_offset: int
    compressed_size: int
    channel_ids: frozenset | None = None  # from its message indexes; None = unknown
    message_counts: dict | None = None  # channel -> messages, from its message indexes
    # The Message Index records after it: channel -> (record offset, entries start, end).
    index_records: dict | None = None
    index_length: int = 0  # bytes of those records
    verified: bool = False  # decoded once and found to match its indexes

    @property
    def end(self) -> int:
        return self.offset + self.length


def parse_chunk(buf, offset: int, end: int) -> Chunk:
    c = Cursor(buf, offset + 9, end)
    start_time, end_time, usize, crc = CHUNK_HEAD.unpack_from(buf, c.take(CHUNK_HEAD.size))
    compression = c.string()
    size = c.u64()
    data_offset = c.take(size)
    return Chunk(offset, end - offset, start_time, end_time, usize, crc, compression, data_offset, size)


@dataclass(frozen=True)
class ChunkIndex:
    start_time: int
    end_time: int
    offset: int
    length: int
    message_index_offsets: dict
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


def parse_chunk_index(c: Cursor) -> ChunkIndex:
    start, end, offset, length = CHUNK_INDEX_HEAD.unpack_from(c.buf, c.take(CHUNK_INDEX_HEAD.size))
    offsets = dict(items_of(c.sized_block(), lambda b: (b.u16(), b.u64())))
    mi_length, compression = c.u64(), c.string()
    return ChunkIndex(start, end, offset, length, offsets, mi_length, compression, c.u64(), c.u64())


@dataclass(frozen=True)
class Statistics:
    message_count: int
    chunk_count: int
    start_time: int
    end_time: int
    channel_message_counts: dict


def parse_statistics(c: Cursor) -> Statistics:
    count, _, _, _, _, chunks, start, end = STATISTICS_HEAD.unpack_from(c.buf, c.take(STATISTICS_HEAD.size))
    counts = dict(items_of(c.sized_block(), lambda b: (b.u16(), b.u64())))
    return Statistics(count, chunks, start, end, counts)


def decompress(compression: str, data, size: int) -> bytes:
    """The records of a chunk; raises on an unknown codec or a wrong size."""
    if compression == "":
        out = bytes(data)
    elif compression == "lz4":
        import lz4.frame

        out = lz4.frame.decompress(data)
    elif compression == "zstd":
        import zstandard

        out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    else:
        raise Malformed(f"chunk compression {compression!r} is not supported (lz4, zstd or none)")
    if len(out) != size:
        raise Malformed(f"the chunk decompresses to {len(out)} bytes, its header says {size}")
    return out


