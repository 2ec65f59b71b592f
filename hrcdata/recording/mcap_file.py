"""One MCAP file, parsed and cross-checked before a single message is trusted.

Opening maps the file and checks, against the MCAP specification:
- magic, Header, Footer; the summary CRC (footer `summary_crc`) when it is not 0;
- every record of the summary section and of the summary offset section;
- the data section walked record by record up to its Data End record, and the
  data-section CRC when it is not 0;
- every Chunk Index against the chunk it points to (offset, length, start and end
  time, compression, sizes) and against the Message Index records after that chunk
  (their offsets, channels and length), and the Statistics (messages in all and per
  channel, time range, chunks) against the chunk and message indexes;
- channels and schemas: the summary's, or, where the summary does not repeat them
  (allowed by the specification), the data section's own records.
Reading a chunk checks its CRC, its size, that every message lies in its time range
and that the range is its messages' (first and last log time), on a known channel,
and that its messages are exactly the (log time, offset) entries of its Message Index
records. A chunk is skipped for not holding a wanted channel only where its channels
are known for sure: decoded before, or listed by message indexes that a data-section
CRC or the summary's CRC-checked chunk index vouches for. Two byte-identical chunks are
valid MCAP and read as the file holds them, with a note (`notes`). A full pass over a
channel checks the message count against the Statistics.

Anything else raises `BadInputError` with one line. With `recover=True` nothing
raises for corruption: what is provably intact is read (chunks whose CRC holds and
whose index agrees) and each thing dropped is described in `dropped`.
"""

from __future__ import annotations

import heapq
import mmap
import os
import struct
import zlib
from pathlib import Path
from typing import Collection, Iterator

from hrcdata.errors import BadInputError
from hrcdata.recording.integrity import RECOVER_HINT, corrupt, one_line
from hrcdata.recording.mcap_checks import McapChecks
from hrcdata.recording.mcap_records import (
    FOOTER_BYTES, MAGIC, MESSAGE_HEAD, MIN_BYTES, NOT_IN_DATA, OP_CHANNEL, OP_CHUNK, OP_CHUNK_INDEX, OP_DATA_END,
    OP_FOOTER, OP_HEADER, OP_MESSAGE, OP_MESSAGE_INDEX, OP_METADATA, OP_SCHEMA, OP_STATISTICS, OP_SUMMARY_OFFSET,
    RECORD_HEAD, SUMMARY_OPS, U16, Chunk, ChunkIndex, Cursor, Malformed, SchemaRecord, ChannelRecord, Statistics, decompress,
    iter_records, parse_channel, parse_chunk, parse_chunk_index, parse_schema, parse_statistics, string_map,
)


class McapFile(McapChecks):
    """An MCAP file, checked on opening (see the module docstring); read with `messages`."""

    def __init__(self, path: str | os.PathLike, *, recover: bool = False, name: str | None = None):
        self.path = Path(path)
        self.name = name or str(self.path)  # how errors name it (a split file, a decompressed copy)
        self.recover = recover
        self.dropped: list[str] = []
        self.schemas: dict[int, SchemaRecord] = {}
        self.channels: dict[int, ChannelRecord] = {}
        self.statistics: Statistics | None = None
        self.chunk_indexes: list[ChunkIndex] = []
        self.chunks: list[Chunk] = []
        self.loose: list[tuple[int, int, int, int]] = []  # top-level messages: (log time, offset, end, channel)
        self.metadata: dict[str, dict[str, str]] = {}  # Metadata records of the data section, by name
        self.has_summary = False
        self.notes: list[str] = []  # facts about a valid file worth saying (a chunk written twice)
        self._vouched: set[int] = set()  # chunks whose message indexes the summary's CRC-checked copy confirms
        self._data_vouched = False  # a data-section CRC held: every message index is as written
        self._summary_crc_held = False
        self.data_end: int | None = None
        self.data_crc = 0
        try:
            self._file = open(self.path, "rb")
        except OSError as err:
            raise BadInputError(f"{self.name}: cannot open ({err.strerror}); check the path") from None
        try:
            self.size = os.fstat(self._file.fileno()).st_size
            if self.size < MIN_BYTES:
                self._buf = b""
                self._truncated(f"{self.size} bytes, less than magic + footer + magic")
            self._buf = mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ)
            self._open()
        except BaseException:
            self.close()
            raise

    # -- errors
    def _fail(self, what: str, err: BaseException | None = None) -> BadInputError:
        return corrupt(self.name, what, err)

    def _drop(self, what: str) -> None:
        """Recover mode: note what is skipped; otherwise the caller raised already."""
        self.dropped.append(f"{self.name}: {what}")

    def _truncated(self, why: str):
        raise BadInputError(f"{self.name}: MCAP file is truncated ({why}; the recorder stopped before finishing it); {RECOVER_HINT}")

    # -- opening
    def _open(self) -> None:
        buf = self._buf
        if buf[: len(MAGIC)] != MAGIC:
            raise BadInputError(f"{self.name}: not an MCAP file (bad magic bytes)")
        try:
            opcode, length = RECORD_HEAD.unpack_from(buf, len(MAGIC))
            if opcode != OP_HEADER or len(MAGIC) + 9 + length > self.size:
                raise Malformed("the first record is not a Header")
            data_start = len(MAGIC) + 9 + length
        except (Malformed, struct.error) as err:
            raise self._fail("cannot read the header", err) from None
        footer_at = self.size - len(MAGIC) - FOOTER_BYTES
        tail_ok = buf[self.size - len(MAGIC) :] == MAGIC
        if not (tail_ok and RECORD_HEAD.unpack_from(buf, footer_at) == (OP_FOOTER, 20)):
            if not self.recover:
                self._truncated("no end magic" if not tail_ok else "no footer record")
            self._drop("the file is truncated (no footer): read the complete records before the cut")
            self._walk(data_start, self.size, end_known=False)
            self._check_copies()
            self._channels_from_data()
            return
        summary_start, summary_offset_start, summary_crc = struct.unpack_from("<QQI", buf, footer_at + 9)
        data_limit = summary_start or summary_offset_start or footer_at
        problem = None
        if not data_start < data_limit <= footer_at or (
            summary_offset_start and not summary_start <= summary_offset_start <= footer_at
        ):
            problem = f"the footer points outside the file (summary at byte {summary_start})"
        elif summary_crc and zlib.crc32(memoryview(buf)[data_limit if summary_start else footer_at : footer_at + 25]) != summary_crc:
            problem = "summary CRC mismatch"
        else:
            try:
                if summary_start:
                    self._read_summary(summary_start, summary_offset_start or footer_at)
                    if summary_offset_start:
                        self._check_summary_offsets(summary_start, summary_offset_start, footer_at)
            except (Malformed, struct.error) as err:
                problem = f"the summary does not parse ({one_line(err)})"
        if problem is not None:
            if not self.recover:
                raise self._fail(f"cannot read the summary: {problem}")
            self._drop(f"{problem}: ignored the summary and read the data section on its own")
            self.schemas, self.channels, self.chunk_indexes, self.statistics = {}, {}, [], None
            self.has_summary = False
            self._walk(data_start, footer_at, end_known=False)
        else:
            self._summary_crc_held = bool(summary_crc)
            if not self._walk(data_start, data_limit, end_known=True):
                self._chunks_from_indexes()
        self._check_indexes()
        self._check_statistics()
        self._check_copies()
        self._channels_from_data()

    def _chunks_from_indexes(self) -> None:
        """Recover mode, the data section broken: find chunks through the summary's index."""
        known = {c.offset for c in self.chunks}
        for index in self.chunk_indexes:
            if index.offset in known or index.offset + index.length > self.size:
                continue
            try:
                opcode, length = RECORD_HEAD.unpack_from(self._buf, index.offset)
                if opcode == OP_CHUNK and 9 + length == index.length:
                    self.chunks.append(parse_chunk(self._buf, index.offset, index.offset + index.length))
            except (Malformed, struct.error, UnicodeDecodeError):
                pass  # _check_indexes drops what is still missing
        self.chunks.sort(key=lambda c: c.offset)

    def _read_summary(self, start: int, end: int) -> None:
        self.has_summary = True
        for opcode, c in self._records(start, end):
            if opcode == OP_SCHEMA:
                s = parse_schema(c)
                self.schemas[s.id] = s
            elif opcode == OP_CHANNEL:
                ch = parse_channel(c)
                self.channels[ch.id] = ch
            elif opcode == OP_CHUNK_INDEX:
                self.chunk_indexes.append(parse_chunk_index(c))
            elif opcode == OP_STATISTICS:
                if self.statistics is not None:
                    raise Malformed("two Statistics records")
                self.statistics = parse_statistics(c)
            elif opcode not in SUMMARY_OPS and opcode < 0x80:
                raise Malformed(f"record opcode {opcode:#04x} does not belong in the summary section")

    def _check_summary_offsets(self, summary_start: int, start: int, end: int) -> None:
        for opcode, c in self._records(start, end):
            if opcode != OP_SUMMARY_OFFSET:
                raise Malformed(f"record opcode {opcode:#04x} in the summary offset section")
            group = self._buf[c.take(1)]
            group_start, group_length = c.u64(), c.u64()
            if not summary_start <= group_start <= group_start + group_length <= start:
                raise Malformed(f"summary offset of group {group:#04x} points outside the summary")
            if group_length and self._buf[group_start] != group:
                raise Malformed(f"summary offset of group {group:#04x} does not point at such a record")

    def _records(self, start: int, end: int) -> Iterator[tuple[int, Cursor]]:
        return iter_records(self._buf, start, end)

    def _walk(self, start: int, end: int, *, end_known: bool) -> bool:
        """Collect the data section's chunks, loose messages, schemas and channels.

        `end_known`: the Data End record must be the last record before `end`. Without
        it (recover mode, a truncated file or an unusable summary) the walk stops at the
        Data End or at the first record that does not parse. Returns False when the
        walk stopped early (recover mode only; otherwise that raises)."""
        pos, buf = start, self._buf
        last_chunk: Chunk | None = None
        index_channels: dict[int, tuple[int, int, int, int]] = {}  # channel -> (record start, entries start, end, record end)
        saw_end = False
        try:
            for opcode, c in self._records(start, end):
                record_at, pos = c.pos - 9, c.end
                if opcode == OP_CHUNK:
                    self._close_chunk_indexes(last_chunk, index_channels)
                    last_chunk, index_channels = parse_chunk(buf, record_at, c.end), {}
                    self.chunks.append(last_chunk)
                    continue
                if opcode == OP_MESSAGE_INDEX:
                    if last_chunk is None:
                        raise Malformed(f"a Message Index at byte {record_at} follows no chunk")
                    channel = c.u16()
                    entries = c.sized_block()
                    if channel in index_channels or (entries.end - entries.pos) % 16:
                        raise Malformed(f"the Message Index at byte {record_at} is a second one for channel {channel}"
                                        if channel in index_channels else f"the Message Index at byte {record_at} has a partial entry")
                    index_channels[channel] = (record_at, entries.pos, entries.end, c.end)
                    continue
                self._close_chunk_indexes(last_chunk, index_channels)
                last_chunk, index_channels = None, {}
                if opcode == OP_DATA_END:
                    self.data_end, self.data_crc, saw_end = record_at, c.u32(), True
                    if end_known and c.end != end:
                        raise Malformed(f"records follow the Data End record at byte {record_at}")
                    break
                if opcode == OP_MESSAGE:
                    channel, _, log_time, _ = MESSAGE_HEAD.unpack_from(buf, c.take(MESSAGE_HEAD.size))
                    self.loose.append((log_time, c.pos, c.end, channel))
                elif opcode == OP_SCHEMA:
                    self._register(parse_schema(c), self.schemas, "schema")
                elif opcode == OP_CHANNEL:
                    self._register(parse_channel(c), self.channels, "channel")
                elif opcode == OP_METADATA:
                    name = c.string()
                    self.metadata[name] = string_map(c)
                elif opcode in NOT_IN_DATA:
                    raise Malformed(f"record opcode {opcode:#04x} at byte {record_at} does not belong in the data section")
            self._close_chunk_indexes(last_chunk, index_channels)
            if not saw_end:
                raise Malformed("the data section has no Data End record")
        except (Malformed, struct.error) as err:
            if not self.recover:
                raise self._fail("cannot read the data section", err) from None
            self._close_chunk_indexes(last_chunk, index_channels)
            self._drop(f"the data section stops parsing near byte {pos} ({one_line(err)}): what follows is dropped")
            return False
        if self.data_crc and zlib.crc32(memoryview(buf)[: self.data_end]) != self.data_crc:
            if not self.recover:
                raise self._fail("data section CRC mismatch")
            self._drop("data section CRC mismatch: kept only chunks whose own CRC holds")
            self._distrust_unprotected()
        else:
            self._data_vouched = bool(self.data_crc)
        return True

    def _distrust_unprotected(self) -> None:
        """Recover mode after a data-section CRC mismatch: only chunk CRCs prove anything."""
        if self.loose:
            self._drop(f"{len(self.loose)} messages outside chunks (no CRC of their own)")
            self.loose = []
        unprotected = [c for c in self.chunks if not c.crc]
        if unprotected:
            self._drop(f"{len(unprotected)} chunks without a CRC of their own")
            self.chunks = [c for c in self.chunks if c.crc]

    @staticmethod
    def _close_chunk_indexes(chunk: Chunk | None, channels: dict[int, tuple[int, int, int, int]]) -> None:
        if chunk is not None and channels:
            chunk.channel_ids = frozenset(channels)
            chunk.message_counts = {ch: (end - start) // 16 for ch, (_, start, end, _) in channels.items()}
            chunk.index_records = dict(channels)
            chunk.index_length = max(r[3] for r in channels.values()) - chunk.end  # they follow the chunk back to back

    def _register(self, record, table: dict, kind: str) -> None:
        known = table.get(record.id)
        if known is not None and known != record:
            raise Malformed(f"two different {kind} records share id {record.id}")
        if record.id != 0 or kind == "channel":
            table[record.id] = record

    def _payload(self, chunk: Chunk) -> bytes:
        return self._buf[chunk.data_offset : chunk.data_offset + chunk.compressed_size]

    def _mismatch(self, chunk: Chunk | None, what: str) -> None:
        if not self.recover:
            raise self._fail(what)
        if chunk is not None and chunk in self.chunks:
            self.chunks.remove(chunk)
            self._drop(f"{what}: dropped that chunk (log time {chunk.start_time}..{chunk.end_time} ns)")
        else:
            self._drop(what)

    def _channels_from_data(self) -> None:
        """Where the summary does not list every channel in use (the specification allows
        it) or a chunk's contents are not indexed, read the schema and channel records
        of the data section's chunks (and note which channels each chunk holds)."""
        referenced = {m[3] for m in self.loose}
        for chunk in self.chunks:
            referenced |= set(chunk.channel_ids or ())
        if self.statistics:
            referenced |= set(self.statistics.channel_message_counts)

        def complete() -> bool:
            return referenced <= set(self.channels) and all(
                c.schema_id in self.schemas for c in self.channels.values() if c.schema_id
            )

        for chunk in list(self.chunks):
            if chunk.channel_ids is not None and complete():
                continue
            self._chunk_messages(chunk, (), known_channels=False)
        for channel in self.channels.values():
            if channel.schema_id and channel.schema_id not in self.schemas:
                self._fail_or_drop(f"channel {channel.topic} refers to schema {channel.schema_id}, which the file does not hold")

    # -- reading
    def _chunk_records(self, chunk: Chunk) -> bytes | None:
        """The decompressed records of a chunk, checked (None: dropped in recover mode)."""
        try:
            data = memoryview(self._buf)[chunk.data_offset : chunk.data_offset + chunk.compressed_size]
            try:
                records = decompress(chunk.compression, data, chunk.uncompressed_size)
            finally:
                data.release()
            if chunk.crc and zlib.crc32(records) != chunk.crc:
                raise Malformed("CRC mismatch")
            return records
        except Exception as err:  # decompressors raise their own types (lz4 RuntimeError, ZstdError)
            what = f"cannot read the chunk at byte {chunk.offset}"
            if not self.recover:
                if isinstance(err, Malformed) and str(err) == "CRC mismatch":
                    raise self._fail(f"{what}: CRC mismatch") from None
                raise self._fail(what, err) from None
            self._drop(f"{what} ({one_line(err)}): dropped its messages (log time {chunk.start_time}..{chunk.end_time} ns)")
            self.chunks.remove(chunk)
            return None

    @staticmethod
    def _records_of(records: bytes) -> Iterator[tuple[int, Cursor]]:
        return iter_records(records, 0, len(records), " of the chunk")

    def _chunk_messages(self, chunk: Chunk, wanted: Collection[int], *, known_channels: bool = True) -> list[tuple[int, int, memoryview]]:
        """(log time, channel, data) of the wanted messages of a chunk, in log-time order.

        Checks the chunk against what declares it: every message inside its time range
        and its start and end the first and last log time (as the specification defines
        them); its messages exactly the entries (log time, offset) of its Message Index
        records, channel by channel. `known_channels=False` (opening): channels may
        still be unknown; their records are registered as they come."""
        records = self._chunk_records(chunk)
        if records is None:
            return []
        view = memoryview(records)
        out: list = []
        entries: dict[int, list[tuple[int, int]]] = {}
        try:
            for opcode, c in self._records_of(records):
                if opcode == OP_MESSAGE:
                    channel, _, log_time, _ = MESSAGE_HEAD.unpack_from(records, c.take(MESSAGE_HEAD.size))
                    if known_channels and channel not in self.channels:
                        raise Malformed(f"a message on unknown channel {channel}")
                    if not chunk.start_time <= log_time <= chunk.end_time:
                        raise Malformed(f"a message at log time {log_time} ns outside the chunk's {chunk.start_time}..{chunk.end_time}")
                    entries.setdefault(channel, []).append((log_time, c.pos - 9 - MESSAGE_HEAD.size))
                    if channel in wanted:
                        out.append((log_time, channel, view[c.pos : c.end]))
                elif opcode == OP_SCHEMA:
                    self._register(parse_schema(c), self.schemas, "schema")
                elif opcode == OP_CHANNEL:
                    self._register(parse_channel(c), self.channels, "channel")
            if not chunk.verified:
                self._check_chunk_contents(chunk, entries)
        except (Malformed, struct.error, UnicodeDecodeError) as err:
            if not self.recover:
                raise self._fail(f"cannot read the chunk at byte {chunk.offset}", err) from None
            self._drop(f"the chunk at byte {chunk.offset} ({one_line(err)}): dropped its messages")
            if chunk in self.chunks:
                self.chunks.remove(chunk)
            return []
        out.sort(key=lambda m: m[0])  # stable: equal log times keep their order in the file
        return out

    def _check_chunk_contents(self, chunk: Chunk, entries: dict[int, list[tuple[int, int]]]) -> None:
        if entries:
            times = [t for e in entries.values() for t, _ in e]
            first, last = min(times), max(times)
            if (first, last) != (chunk.start_time, chunk.end_time):
                raise Malformed(f"its messages span {first}..{last} ns, its header says {chunk.start_time}..{chunk.end_time}")
        elif chunk.start_time or chunk.end_time:
            raise Malformed(f"it holds no message, its header says {chunk.start_time}..{chunk.end_time} ns")
        if chunk.index_records is not None:
            for channel in sorted(set(entries) | set(chunk.index_records)):
                got = sorted(entries.get(channel, ()))
                want = self._index_entries(chunk, channel)
                if got != want:
                    raise Malformed(
                        f"its message index for channel {channel} lists {len(want)} messages, it holds {len(got)}" if len(got) != len(want)
                        else f"its message index for channel {channel} lists other log times or offsets than its messages have"
                    )
        chunk.channel_ids = frozenset(entries)
        chunk.message_counts = {channel: len(e) for channel, e in entries.items()}
        chunk.verified = True

    def _index_entries(self, chunk: Chunk, channel: int) -> list[tuple[int, int]]:
        """The (log time, offset) entries of the chunk's Message Index for `channel`, sorted."""
        record = chunk.index_records.get(channel)
        if record is None:
            return []
        _, start, end, _ = record
        return sorted(struct.iter_unpack("<QQ", self._buf[start:end]))

    def messages(self, channel_ids: Collection[int]) -> Iterator[tuple[int, int, memoryview]]:
        """(channel id, log time, message data) of the given channels in log-time order.

        Only chunks that may hold one of the channels are read. Exhausting the iterator
        checks each channel's count against the Statistics."""
        wanted = set(channel_ids)
        if not wanted:
            return
        # A chunk is skipped for its channels only where they are known for sure: decoded
        # before, or listed by message indexes that a CRC or the summary's copy vouches for.
        blocks: list[tuple[int, int, object]] = [
            (c.start_time, c.offset, c) for c in self.chunks
            if c.channel_ids is None or wanted & c.channel_ids or not (c.verified or self._data_vouched or c.offset in self._vouched)
        ]
        blocks += [(t, start, (t, start, end, ch)) for t, start, end, ch in self.loose if ch in wanted]
        blocks.sort(key=lambda b: (b[0], b[1]))
        heap: list = []
        counts = dict.fromkeys(wanted, 0)
        sequence, next_block = 0, 0
        while next_block < len(blocks) or heap:
            if heap and (next_block == len(blocks) or heap[0][0] < blocks[next_block][0]):
                log_time, _, channel, data = heapq.heappop(heap)
                counts[channel] += 1
                yield channel, log_time, data
                continue
            block = blocks[next_block][2]
            next_block += 1
            if isinstance(block, Chunk):
                if self.recover and block not in self.chunks:  # dropped while recovering
                    continue
                items = self._chunk_messages(block, wanted)
            else:
                t, start, end, channel = block
                if channel not in self.channels:
                    self._fail_or_drop(f"a message at byte {start} is on unknown channel {channel}")
                    continue
                items = [(t, channel, self._buf[start:end])]  # a copy: no view pins the map
            for log_time, channel, data in items:
                heapq.heappush(heap, (log_time, sequence, channel, data))
                sequence += 1
        self._check_counts(counts)

    def _fail_or_drop(self, what: str) -> None:
        if not self.recover:
            raise self._fail(what)
        self._drop(what)

    def _check_counts(self, counts: dict[int, int]) -> None:
        declared = self.statistics.channel_message_counts if self.statistics else {}
        if self.dropped:
            return  # recovering: the counts cannot hold
        for channel, count in counts.items():
            if channel in declared and declared[channel] != count:
                topic = self.channels[channel].topic
                raise self._fail(f"{topic} holds {count} messages but the file's statistics say {declared[channel]}")

    def declared_count(self, channel_id: int) -> int | None:
        if self.statistics and self.statistics.channel_message_counts:
            return self.statistics.channel_message_counts.get(channel_id, 0)
        return None

    def time_range(self) -> tuple[int, int] | None:
        """(first, last) log time the file declares, or from its chunks and messages."""
        if self.statistics and self.statistics.message_count:
            return self.statistics.start_time, self.statistics.end_time
        times = [(c.start_time, c.end_time) for c in self.chunks] + [(m[0], m[0]) for m in self.loose]
        if not times:
            return None
        return min(t[0] for t in times), max(t[1] for t in times)

    def compressions(self) -> set[str]:
        return {c.compression for c in self.chunks}

    def close(self) -> None:
        buf = getattr(self, "_buf", None)
        if isinstance(buf, mmap.mmap):
            try:
                buf.close()
            except BufferError:  # a message view is still alive; the map goes with it
                pass
        self._file.close()
