"""Containers a real rig produces, read as one stream of decoded messages.

`open_source(path)` accepts:
- an MCAP file (`.mcap`, any writer), or one zstd-compressed as a whole (`.mcap.zstd`,
  rosbag2 `--compression-mode file`);
- a rosbag2 directory (`ros2 bag record`): `metadata.yaml` with its split files read
  in order as one recording, MCAP or sqlite3 storage, each compression mode (per file,
  per message: `--compression-mode message` zstd-compresses every message); a
  directory of `NAME_0.mcap, NAME_1.mcap, ...` without `metadata.yaml` (a recorder
  that crashed) is read in index order;
- a ROS 1 bag (`.bag`, ROS Noetic, the librealsense SDK and RealSense Viewer), through
  the `rosbags` library.

Every source gives the topics with their types and declared counts, and `messages`:
(topic, log time, decoded message or None) in log-time order, decoded with the file's
own schema once that schema is checked (`integrity.make_decoder`; protobuf channels, as
Foxglove's SDK writes them, by `foxglove.protobuf_decoder`). Anything unusable
raises `BadInputError` with one line that names the file.
"""

from __future__ import annotations

import heapq
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path, PurePath
from typing import Any, Callable, Collection, Iterator

from hrcdata.errors import BadInputError
from hrcdata.recording.foxglove import protobuf_decoder
from hrcdata.recording.integrity import RECOVER_HINT, cached_decoder, corrupt, one_line
from hrcdata.recording.mcap_file import MAGIC as MCAP_MAGIC
from hrcdata.recording.mcap_file import McapFile

ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
METADATA_FILE = "metadata.yaml"
# A message compressed by rosbag2 must not decompress into more than this (a corrupt
# frame header could ask for terabytes).
_MAX_MESSAGE_BYTES = 1 << 31
_FORMATS = "hrcdata reads MCAP files, rosbag2 directories (ros2 bag record) and ROS 1 .bag files"


@dataclass(frozen=True)
class TopicInfo:
    """A topic as the container declares it; `count` is None where it declares none."""

    name: str
    type: str  # ROS 2 style (sensor_msgs/msg/Image), also for ROS 1 bags
    serialization: str  # cdr, ros1, or the channel's own encoding
    count: int | None


class Source:
    """Base of the containers: what `Recording` and `record info` read through."""

    kind = ""  # "mcap", "rosbag2", "ros1"

    def __init__(self, path: Path):
        self.path = path
        self.files: tuple[Path, ...] = ()
        self.storage = ""
        self.compression = "none"
        self.topics: dict[str, TopicInfo] = {}
        self.time_range: tuple[int, int] | None = None
        self.notes: list[str] = []  # facts worth saying (no metadata.yaml, ...)
        self.metadata: dict[str, dict[str, str]] = {}  # MCAP Metadata records by name (none in other containers)

    @property
    def dropped(self) -> list[str]:
        return []

    @property
    def size_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.files)

    def messages(self, topics: Collection[str], decode: Collection[str] = ()) -> Iterator[tuple[str, int, Any]]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def _fail(self, what: str) -> BadInputError:
        return BadInputError(f"{self.path}: {what}")


# ----------------------------------------------------------------------------- MCAP
class McapSource(Source):
    """One MCAP file or the split files of a rosbag2 directory, read as one recording."""

    def __init__(self, path: Path, files: list[Path], *, recover: bool, kind: str = "mcap", metadata: dict | None = None):
        super().__init__(path)
        self.kind = kind
        self.storage = "mcap"
        self.files = tuple(files)
        self._metadata = metadata or {}
        mode = str(self._metadata.get("compression_mode") or "").lower()
        self._message_compression = mode == "message"
        self._mcaps: list[McapFile] = []
        self._temporaries: list[Path] = []
        try:
            for file in files:
                self._mcaps.append(self._open_file(file, recover))
                self.notes += self._mcaps[-1].notes
                for name, record in self._mcaps[-1].metadata.items():
                    self.metadata.setdefault(name, record)  # a split bag's first file says it
            self._index_topics()
        except BaseException:
            self.close()
            raise
        codecs = sorted({c or "none" for m in self._mcaps for c in m.compressions()})
        parts = [f"{'/'.join(codecs)} chunks"] if codecs and codecs != ["none"] else []
        if any(str(f).endswith(".zstd") for f in files):
            parts.append("zstd per file")
        if self._message_compression:
            parts.append("zstd per message")
        self.compression = ", ".join(parts) or "none"

    def _open_file(self, file: Path, recover: bool) -> McapFile:
        try:
            with open(file, "rb") as f:
                head = f.read(len(MCAP_MAGIC))
        except OSError as err:
            raise BadInputError(f"{file}: cannot open ({err.strerror}); check the path") from None
        if head[:4] != ZSTD_MAGIC:
            return McapFile(file, recover=recover)
        # rosbag2 `--compression-mode file`: the whole file is one zstd stream.
        import zstandard

        fd, tmp = tempfile.mkstemp(prefix="hrcdata-", suffix=".mcap")
        try:
            with open(file, "rb") as src, os.fdopen(fd, "wb") as dst:
                zstandard.ZstdDecompressor().copy_stream(src, dst)
            return McapFile(tmp, recover=recover, name=str(file))
        except zstandard.ZstdError as err:
            raise corrupt(str(file), "cannot decompress the zstd-compressed file", err) from None
        except OSError as err:
            raise BadInputError(f"{file}: cannot decompress into {tempfile.gettempdir()} ({err.strerror}); free space there or set TMPDIR") from None
        finally:
            os.unlink(tmp)  # the open map keeps the data until the file is closed

    def _index_topics(self) -> None:
        """topic -> [(file index, channel id)], one type per topic across all files."""
        self._channels: dict[str, list[tuple[int, int]]] = {}
        types: dict[str, tuple[str, str]] = {}
        counts: dict[str, int | None] = {}
        for index, mcap in enumerate(self._mcaps):
            for cid, channel in sorted(mcap.channels.items()):
                schema = mcap.schemas.get(channel.schema_id)
                kind = (schema.name if schema else "", channel.message_encoding)
                if types.setdefault(channel.topic, kind) != kind:
                    raise self._fail(f"{channel.topic} is {types[channel.topic][0]} in one place and {kind[0]} in another; the bag mixes recordings")
                self._channels.setdefault(channel.topic, []).append((index, cid))
                declared = mcap.declared_count(cid)
                previous = counts.get(channel.topic, 0)
                counts[channel.topic] = None if declared is None or previous is None else previous + declared
        declared_by_metadata = self._metadata_counts(types)
        for topic, (type_name, encoding) in types.items():
            count = counts.get(topic)
            if topic in declared_by_metadata:
                if count is not None and count != declared_by_metadata[topic]:
                    raise corrupt(str(self.path), f"{METADATA_FILE} says {declared_by_metadata[topic]} messages on {topic}, the files hold {count}")
                count = declared_by_metadata[topic]
            self.topics[topic] = TopicInfo(topic, type_name, encoding, count)
        total = self._metadata.get("message_count")
        held = [info.count for info in self.topics.values()]
        if isinstance(total, int) and declared_by_metadata and None not in held and total != sum(held):
            raise corrupt(str(self.path), f"{METADATA_FILE} says {total} messages in all, the files hold {sum(held)}")
        starts = [r[0] for r in (m.time_range() for m in self._mcaps) if r is not None]
        if starts != sorted(starts):
            self.notes.append(
                f"the split files are {'listed in ' + METADATA_FILE if self._metadata else 'numbered'} out of time order; read by log time"
            )
        ranges = [r for r in (m.time_range() for m in self._mcaps) if r is not None]
        self.time_range = (min(r[0] for r in ranges), max(r[1] for r in ranges)) if ranges else None

    def _metadata_counts(self, types: dict[str, tuple[str, str]]) -> dict[str, int]:
        out = {}
        for entry in self._metadata.get("topics_with_message_count") or ():
            meta = entry.get("topic_metadata", {}) if isinstance(entry, dict) else {}
            name, type_name, count = meta.get("name"), meta.get("type"), entry.get("message_count") if isinstance(entry, dict) else None
            if not isinstance(name, str) or not isinstance(count, int):
                raise self._fail(f"{METADATA_FILE} has a malformed topics_with_message_count entry; run `ros2 bag reindex` on a copy")
            if name not in types:
                if count:
                    raise corrupt(str(self.path), f"{METADATA_FILE} lists {count} messages on {name}, which no file holds (a split file is missing)")
                self.notes.append(f"{METADATA_FILE} lists {name} ({type_name}) with no messages; no file holds it")
                continue
            if isinstance(type_name, str) and type_name != types[name][0]:
                raise self._fail(f"{METADATA_FILE} says {name} is {type_name}, the files say {types[name][0]}")
            out[name] = out.get(name, 0) + count
        return out

    @property
    def dropped(self) -> list[str]:
        return [note for m in self._mcaps for note in m.dropped]

    def _file_groups(self) -> list[list[int]]:
        """Indices of the files, grouped where their time ranges overlap (merged by log
        time); groups follow each other in time (read one after the other)."""
        groups: list[list[int]] = []
        group_end = None
        for index, mcap in enumerate(self._mcaps):
            span = mcap.time_range()
            if groups and span is not None and group_end is not None and span[0] <= group_end:
                groups[-1].append(index)
                group_end = max(group_end, span[1])
            else:
                groups.append([index])
                group_end = span[1] if span else group_end
        return groups

    def _file_messages(self, index: int, wanted: dict[int, str], decode: Collection[str]) -> Iterator[tuple[int, int, str, Any]]:
        mcap = self._mcaps[index]
        decoders: dict[int, Callable] = {}
        for cid, log_time, data in mcap.messages(wanted):
            topic = wanted[cid]
            if bytes(data[:4]) == ZSTD_MAGIC:
                data = self._decompress_message(mcap, topic, log_time, data)
            elif self._message_compression:
                raise corrupt(mcap.name, f"{topic} at log time {log_time} ns is not zstd-compressed though {METADATA_FILE} says every message is")
            if topic not in decode:
                yield log_time, index, topic, None
                continue
            if cid not in decoders:
                decoders[cid] = self._decoder(mcap, cid)
            try:
                message = decoders[cid](data)
            except Exception as err:  # rosbags' SerdeError and whatever a corrupt buffer raises
                raise corrupt(mcap.name, f"cannot decode {topic} at log time {log_time} ns", err) from None
            yield log_time, index, topic, message

    @staticmethod
    def _decompress_message(mcap: McapFile, topic: str, log_time: int, data) -> bytes:
        import zstandard

        try:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=_MAX_MESSAGE_BYTES)
        except zstandard.ZstdError as err:
            raise corrupt(mcap.name, f"cannot decompress {topic} at log time {log_time} ns", err) from None

    def _decoder(self, mcap: McapFile, cid: int) -> Callable:
        channel = mcap.channels[cid]
        schema = mcap.schemas.get(channel.schema_id)
        where = f"{mcap.name}: {channel.topic}"
        if channel.message_encoding == "protobuf" and schema is not None and schema.encoding == "protobuf":
            return protobuf_decoder(schema.name, schema.data, where)  # Foxglove's SDK writes these
        if channel.message_encoding != "cdr" or schema is None:
            raise BadInputError(
                f"{where} holds {channel.message_encoding or 'unknown'} messages with "
                f"{'a ' + schema.encoding if schema else 'no'} schema; hrcdata decodes ROS 2 (cdr) and protobuf messages"
            )
        try:
            text = schema.data.decode("utf-8")
        except UnicodeDecodeError as err:
            raise corrupt(where, "its schema is not UTF-8 text", err) from None
        return cached_decoder(schema.name, text, schema.encoding, False, where).decode

    def messages(self, topics: Collection[str], decode: Collection[str] = ()) -> Iterator[tuple[str, int, Any]]:
        decode = set(decode)
        for group in self._file_groups():
            streams = []
            for index in group:
                wanted = {cid: topic for topic in topics for i, cid in self._channels.get(topic, ()) if i == index}
                if wanted:
                    streams.append(self._file_messages(index, wanted, decode))
            # Split files of one recording follow each other; files that overlap in time
            # (a bag assembled by hand) are merged by log time, earlier file first on ties.
            merged = streams[0] if len(streams) == 1 else heapq.merge(*streams, key=lambda m: (m[0], m[1]))
            for log_time, _, topic, message in merged:
                yield topic, log_time, message

    def close(self) -> None:
        for mcap in self._mcaps:
            mcap.close()


# ----------------------------------------------------------------------------- rosbags-backed
class _RosbagsSource(Source):
    """ROS 1 bags and rosbag2 sqlite3 bags, read by the `rosbags` library."""

    ros1 = False

    def _open_reader(self, reader_type, what: str):
        try:
            reader = reader_type(self.path)
            reader.open()
        except Exception as err:  # rosbags' ReaderError and what a damaged file makes it raise
            raise corrupt(str(self.path), f"cannot read the {what}", err) from None
        self._reader = reader
        by_topic: dict[str, list] = {}
        for conn in reader.connections:
            by_topic.setdefault(conn.topic, []).append(conn)
        self._connections = by_topic
        for topic, conns in by_topic.items():
            types = {c.msgtype for c in conns}
            if len(types) != 1:
                raise self._fail(f"{topic} carries several types ({', '.join(sorted(types))})")
            counts = [c.msgcount for c in conns]
            self.topics[topic] = TopicInfo(topic, conns[0].msgtype, "ros1" if self.ros1 else "cdr", sum(counts))
        if reader.message_count:
            self.time_range = (reader.start_time, reader.end_time - 1)  # rosbags: end = after the last

    def messages(self, topics: Collection[str], decode: Collection[str] = ()) -> Iterator[tuple[str, int, Any]]:
        conns = [c for t in topics for c in self._connections.get(t, ())]
        if not conns:
            return
        decode = set(decode)
        decoders: dict[int, Callable] = {}
        last = None
        try:
            for conn, log_time, raw in self._reader.messages(connections=conns):
                last = (conn.topic, log_time)
                if conn.topic not in decode:
                    yield conn.topic, log_time, None
                    continue
                if conn.id not in decoders:
                    decoders[conn.id] = self._decoder(conn)
                try:
                    message = decoders[conn.id](raw)
                except Exception as err:
                    raise corrupt(str(self.path), f"cannot decode {conn.topic} at log time {log_time} ns", err) from None
                yield conn.topic, log_time, message
        except BadInputError:
            raise
        except Exception as err:  # rosbags raises its own errors (and AssertionError) on damaged chunks
            where = f" after {last[0]} at log time {last[1]} ns" if last else ""
            raise corrupt(str(self.path), f"cannot read a chunk{where}", err) from None

    def _decoder(self, conn) -> Callable:
        where = f"{self.path}: {conn.topic}"
        fmt = getattr(conn.msgdef.format, "name", "MSG")
        encoding = "ros2idl" if fmt == "IDL" else ("ros1msg" if self.ros1 else "ros2msg")
        return cached_decoder(conn.msgtype, conn.msgdef.data or "", encoding, self.ros1, where).decode

    def close(self) -> None:
        reader = getattr(self, "_reader", None)
        if reader is not None:
            reader.close()


class Ros1Source(_RosbagsSource):
    kind = "ros1"
    ros1 = True

    def __init__(self, path: Path):
        super().__init__(path)
        from rosbags.rosbag1 import Reader
        from rosbags.rosbag1 import reader as ros1_reader

        self.files = (path,)
        self.storage = "rosbag v2.0"
        self._open_reader(Reader, "ROS 1 bag")
        names = {fn: name for name, fn in getattr(ros1_reader, "decompressors", {}).items()}
        codecs = sorted({names.get(c.decompressor, "?") for c in self._reader.chunks.values()})
        self.compression = f"{'/'.join(codecs)} chunks" if codecs and codecs != ["none"] else "none"


class Db3Source(_RosbagsSource):
    kind = "rosbag2"

    def __init__(self, path: Path, files: list[Path], metadata: dict):
        super().__init__(path)
        from rosbags.rosbag2 import Reader

        self.files = tuple(files)
        self.storage = "sqlite3"
        mode = str(metadata.get("compression_mode") or "").lower()
        self.compression = {"file": "zstd per file", "message": "zstd per message"}.get(mode, "none")
        self._open_reader(Reader, "rosbag2 sqlite3 bag")


# ----------------------------------------------------------------------------- opening
def _read_metadata(directory: Path) -> dict:
    import yaml

    try:
        document = yaml.safe_load((directory / METADATA_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise BadInputError(f"{directory / METADATA_FILE}: cannot read it ({one_line(err)}); run `ros2 bag reindex` on a copy") from None
    info = document.get("rosbag2_bagfile_information") if isinstance(document, dict) else None
    if not isinstance(info, dict):
        raise BadInputError(f"{directory / METADATA_FILE}: not rosbag2 metadata (no rosbag2_bagfile_information)")
    return info


def _metadata_files(directory: Path, info: dict) -> list[Path]:
    names = info.get("relative_file_paths")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise BadInputError(f"{directory / METADATA_FILE}: relative_file_paths lists no files")
    files = []
    for name in names:
        # A path in the metadata is data: it may only name a file in this directory.
        file = directory / PurePath(name).name
        if not file.is_file():
            raise BadInputError(f"{directory}: {METADATA_FILE} lists {name}, which is missing; copy the whole bag directory")
        files.append(file)
    return files


def _split_index(name: str, stem: str) -> int | None:
    match = re.fullmatch(re.escape(stem) + r"_(\d+)\.mcap(\.zstd)?", name)
    return int(match.group(1)) if match else None


def bag_files_without_metadata(directory: Path) -> list[Path]:
    """`NAME_0.mcap, NAME_1.mcap, ...` of a rosbag2 directory named NAME, in index order."""
    found = [(i, p) for p in directory.iterdir() if (i := _split_index(p.name, directory.name)) is not None]
    return [p for _, p in sorted(found)]


def open_source(path: str | os.PathLike, *, recover: bool = False) -> Source:
    """The container at `path` (see the module docstring), checked and ready to read."""
    path = Path(path)
    if path.is_dir():
        return _open_directory(path, recover)
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as err:
        raise BadInputError(f"{path}: cannot open ({err.strerror}); check the path") from None
    if head.startswith(MCAP_MAGIC) or head.startswith(ZSTD_MAGIC):
        return McapSource(path, [path], recover=recover)
    if head.startswith(ROS1_MAGIC):
        if recover:
            raise BadInputError(f"{path}: --recover reads MCAP files; a ROS 1 bag has no CRCs to tell intact data from corrupt (try `rosbag reindex` on a copy)")
        return Ros1Source(path)
    if head.startswith(SQLITE_MAGIC):
        raise BadInputError(f"{path}: a rosbag2 sqlite3 file; pass its bag directory (the one with {METADATA_FILE})")
    raise BadInputError(f"{path}: not an MCAP file (bad magic bytes); {_FORMATS}")


def _open_directory(directory: Path, recover: bool) -> Source:
    if (directory / METADATA_FILE).is_file():
        info = _read_metadata(directory)
        files = _metadata_files(directory, info)
        storage = info.get("storage_identifier")
        if storage == "sqlite3":
            if recover:
                raise BadInputError(f"{directory}: --recover reads MCAP storage; for sqlite3 try `ros2 bag reindex` on a copy")
            return Db3Source(directory, files, info)
        if storage != "mcap":
            raise BadInputError(f"{directory}: storage {storage!r} is not supported (mcap or sqlite3)")
        return McapSource(directory, files, recover=recover, kind="rosbag2", metadata=info)
    files = bag_files_without_metadata(directory)
    if not files:
        raise BadInputError(f"{directory}: a directory without {METADATA_FILE} or {directory.name}_0.mcap; {_FORMATS}")
    source = McapSource(directory, files, recover=recover, kind="rosbag2")
    source.notes.append(f"no {METADATA_FILE}: read {len(files)} files in the order of their index")
    return source


__all__ = ["RECOVER_HINT", "Source", "TopicInfo", "open_source", "bag_files_without_metadata"]
