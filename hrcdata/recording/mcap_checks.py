"""The cross-checks of an MCAP file's declarations against its chunks (`McapFile`'s
half that trusts nothing it was told): every Chunk Index against its chunk and the
Message Index records after it, the Statistics against the indexes, and chunks that
repeat one another. A mixin of `hrcdata.recording.mcap_file.McapFile`, which holds the
state these read (`_chunks`, `_indexes`, `_statistics`, ...) and reports through its
`_mismatch` / `_fail_or_drop`; see that module's docstring for the whole contract.
"""

from __future__ import annotations

from hrcdata.recording.mcap_records import Chunk, ChunkIndex


class McapChecks:
    def _check_indexes(self) -> None:
        """Each chunk index must describe the chunk it points to, one index per chunk, and
        the Message Index records after that chunk (where, which channels, how long)."""
        if not self.chunk_indexes:
            if self.has_summary and self.statistics and self.statistics.chunk_count not in (0, len(self.chunks)):
                self._mismatch(None, f"the statistics count {self.statistics.chunk_count} chunks, the file holds {len(self.chunks)}")
            return
        by_offset = {c.offset: c for c in self.chunks}
        indexed = set()
        for index in self.chunk_indexes:
            chunk = by_offset.get(index.offset)
            problem = None
            if chunk is None:
                problem = "points at no chunk"
            elif index.offset in indexed:
                problem = "indexes the chunk a second time"
            else:
                for what, want, got in (
                    ("length", index.length, chunk.length), ("message_start_time", index.start_time, chunk.start_time),
                    ("message_end_time", index.end_time, chunk.end_time), ("compression", index.compression, chunk.compression),
                    ("compressed_size", index.compressed_size, chunk.compressed_size),
                    ("uncompressed_size", index.uncompressed_size, chunk.uncompressed_size),
                ):
                    if want != got:
                        problem = f"says {what} {want!r}, the chunk there says {got!r}"
                        break
                if problem is None and index.message_index_offsets:
                    problem = self._index_problem(index, chunk)
            if problem is not None:
                self._mismatch(chunk, f"the chunk index for byte {index.offset} {problem}")
            elif self._summary_crc_held and index.message_index_offsets and chunk.index_records is not None:
                self._vouched.add(chunk.offset)
            indexed.add(index.offset)
        for chunk in list(self.chunks):
            if chunk.offset not in indexed:
                self._mismatch(chunk, f"the chunk at byte {chunk.offset} has no chunk index")
        stats = self.statistics
        if stats is not None and stats.chunk_count != len(self.chunk_indexes):
            self._mismatch(None, f"the statistics count {stats.chunk_count} chunks, the summary indexes {len(self.chunk_indexes)}")

    def _index_problem(self, index: ChunkIndex, chunk: Chunk) -> str | None:
        """How a chunk index's message index offsets disagree with the records found."""
        if chunk.index_records is None:
            if self.recover:  # found through the index: its message indexes were not walked
                chunk.channel_ids = None
                return None
            return "lists message indexes, but none follows the chunk"
        found = {channel: r[0] for channel, r in chunk.index_records.items()}
        if index.message_index_offsets != found:
            missing = sorted(set(index.message_index_offsets) ^ set(found))
            detail = f"channel {missing[0]}" if missing else "their offsets"
            return f"lists other message indexes than follow the chunk ({detail})"
        if index.message_index_length != chunk.index_length:
            return f"says message_index_length {index.message_index_length}, the records there take {chunk.index_length}"
        return None

    def _check_statistics(self) -> None:
        """The Statistics against the chunk indexes and message indexes: message counts
        (in all and per channel, where every chunk's messages are indexed), the time
        range and the chunk count. The summary CRC only proves the summary was written
        so, not that the writer counted what it wrote."""
        stats = self.statistics
        if stats is None:
            return
        per_channel = stats.channel_message_counts
        problem = None
        if per_channel and sum(per_channel.values()) != stats.message_count:
            problem = f"count {stats.message_count} messages but {sum(per_channel.values())} over their channels"
        elif per_channel and all(c.message_counts is not None for c in self.chunks):
            indexed: dict[int, int] = {}
            for chunk in self.chunks:
                for channel, n in chunk.message_counts.items():
                    indexed[channel] = indexed.get(channel, 0) + n
            for _, _, _, channel in self.loose:
                indexed[channel] = indexed.get(channel, 0) + 1
            for channel in sorted(set(indexed) | set(per_channel)):
                if indexed.get(channel, 0) != per_channel.get(channel, 0):
                    topic = self.channels[channel].topic if channel in self.channels else f"channel {channel}"
                    problem = (f"count {per_channel.get(channel, 0)} messages on {topic}, "
                               f"the message indexes {indexed.get(channel, 0)}")
                    break
        if problem is None and stats.message_count:
            span = self._declared_span()
            if span is not None and span != (stats.start_time, stats.end_time):
                problem = f"say the messages span {stats.start_time}..{stats.end_time} ns, the chunks {span[0]}..{span[1]} ns"
        if problem is not None:
            self._mismatch(None, f"the statistics {problem}")

    def _declared_span(self) -> tuple[int, int] | None:
        """(first, last) log time by the chunk headers (checked against their messages on
        reading) and the messages outside chunks; chunks known to be empty left out."""
        times = [(c.start_time, c.end_time) for c in self.chunks
                 if (sum(c.message_counts.values()) if c.message_counts is not None else c.start_time or c.end_time)]
        times += [(m[0], m[0]) for m in self.loose]
        if not times:
            return None
        return min(t[0] for t in times), max(t[1] for t in times)

    def _check_copies(self) -> None:
        """Two chunks with the same times, sizes, CRC and bytes: valid MCAP (a writer may
        write the same block of messages twice), read as the file holds them, but said,
        for where nothing vouches for the file it may be one chunk copied by a tool."""
        seen: dict[tuple, Chunk] = {}
        for chunk in self.chunks:
            key = (chunk.start_time, chunk.end_time, chunk.uncompressed_size, chunk.crc, chunk.compression, chunk.compressed_size)
            first = seen.setdefault(key, chunk)
            if first is not chunk and self._payload(first) == self._payload(chunk):
                self.notes.append(
                    f"{self.name}: the chunk at byte {chunk.offset} repeats the chunk at byte {first.offset} byte for byte; "
                    "its messages are read twice, as the file holds them"
                )
