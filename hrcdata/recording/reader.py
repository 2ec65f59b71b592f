"""Read RGB-D recordings from any ROS 2 MCAP file, lazily.

`Recording(path)` finds the cameras from the topics (hrcdata's layout
`/<cam>/color/image_raw` + `/<cam>/depth/image_raw` + `/<cam>/color/camera_info`, the
RealSense driver's `/camera/aligned_depth_to_color/image_raw`, the Azure Kinect
driver's `/rgb/image_raw` + `/depth_to_rgb/image_raw` + `/rgb/camera_info`, or topics
you pass as `CameraTopics`), and `Recording.frames()` yields `SyncedFrames`: for every frame of a
reference camera, each camera's colour and registered depth nearest in header stamp
within a tolerance (default half a frame period). Messages stream in log-time order
through a small buffer, so memory stays flat whatever the file's length.

Colour: rgb8, bgr8, rgba8, bgra8, mono8 -> uint8 RGB. Depth: 16UC1 / mono16
(millimetres, 0 = none) and 32FC1 (metres) -> float32 metres, NaN where no depth.
Row padding (`step`) and `is_bigendian` are honoured. Intrinsics come from the
camera_info's K, or from P where a driver leaves K all zeros. Chunk CRCs are checked
where the file has them. Anything unusable (a corrupt chunk included) raises
`BadInputError` with one line naming the file and what to do.
"""

from __future__ import annotations

import io
import json
import os
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap_ros2.decoder import DecoderFactory

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, transform_from_pose
from hrcdata.recording import msgdefs, topics
from hrcdata.frames import GROUNDTRUTH_PREFIX, JOINT_STATES, TF, TF_STATIC, CameraTopics, groundtruth_topic
from hrcdata.types import CameraFrame, SyncedFrames, Transform

_MCAP_MAGIC = b"\x89MCAP0\r\n"
# The smallest file a reader can look into: magic, footer record (opcode, length,
# summary start, summary offset start, CRC), magic.
_MIN_MCAP_BYTES = len(_MCAP_MAGIC) + (1 + 8 + 8 + 8 + 4) + len(_MCAP_MAGIC)
# A stream that has not caught up this far behind the newest image is taken as
# stalled (a camera that stopped), so the others are not held back for ever.
_MAX_STREAM_LAG_NS = 2 * 10**9
_PERIOD_SAMPLES = 8

# encoding -> (bytes per pixel, channel indices giving R, G, B)
COLOR_ENCODINGS = {
    "rgb8": (3, (0, 1, 2)),
    "rgba8": (4, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "bgra8": (4, (2, 1, 0)),
    "mono8": (1, (0, 0, 0)),
}
# encoding -> (numpy dtype without byte order, stored units per metre)
DEPTH_ENCODINGS = {"16UC1": ("u2", 1000.0), "mono16": ("u2", 1000.0), "32FC1": ("f4", 1.0)}
_RECOVER_HINT = "re-record it, or try `mcap recover` (MCAP CLI) on a copy"


# ----------------------------------------------------------------------------- streams
@dataclass(frozen=True)
class TimedTransforms:
    """One /tf or /tf_static message: transforms sharing a stamp."""

    stamp_ns: int
    transforms: tuple[Transform, ...]


@dataclass(frozen=True)
class JointStates:
    stamp_ns: int
    names: tuple[str, ...]
    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    efforts: tuple[float, ...]

    def __post_init__(self):
        if len(self.positions) not in (0, len(self.names)):
            raise ValueError("joint positions and names differ in length")


@dataclass(frozen=True)
class GroundTruth:
    """One /groundtruth/<key> message, its JSON parsed."""

    stamp_ns: int
    key: str
    data: Any


def stamp_ns(header) -> int:
    return int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)


def _transforms(msg) -> tuple[Transform, ...]:
    out = []
    for t in msg.transforms:
        tr, q = t.transform.translation, t.transform.rotation
        out.append(Transform(t.header.frame_id, t.child_frame_id, transform_from_pose((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w))))
    return tuple(out)


# ----------------------------------------------------------------------------- images
def _pixel_rows(msg, bytes_per_pixel: int, where: str) -> np.ndarray:
    """uint8 [H, W*bpp] view of an Image's data, row padding (`step`) removed."""
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = width * bytes_per_pixel
    if height <= 0 or width <= 0:
        raise BadInputError(f"{where}: image is {width}x{height}; it holds no pixels")
    if step < row_bytes:
        raise BadInputError(f"{where}: step {step} is shorter than a row of {width} px x {bytes_per_pixel} B; the image header is corrupt")
    if len(msg.data) != step * height:
        raise BadInputError(
            f"{where}: data holds {len(msg.data)} bytes but height {height} x step {step} = {step * height}; the image is corrupt or truncated"
        )
    return np.frombuffer(msg.data, dtype=np.uint8).reshape(height, step)[:, :row_bytes]


def decode_color(msg, where: str) -> np.ndarray:
    """uint8 RGB [H, W, 3] of a sensor_msgs/Image in a supported colour encoding."""
    if msg.encoding not in COLOR_ENCODINGS:
        raise BadInputError(
            f"{where}: colour encoding {msg.encoding!r} is not supported (use one of {', '.join(COLOR_ENCODINGS)}); convert the topic first"
        )
    channels, rgb = COLOR_ENCODINGS[msg.encoding]
    pixels = _pixel_rows(msg, channels, where).reshape(int(msg.height), int(msg.width), channels)
    return np.ascontiguousarray(pixels[:, :, list(rgb)])


def decode_depth_m(msg, where: str) -> np.ndarray:
    """float32 metres [H, W] of a depth sensor_msgs/Image, NaN where there is no depth."""
    if msg.encoding not in DEPTH_ENCODINGS:
        raise BadInputError(
            f"{where}: depth encoding {msg.encoding!r} is not supported (use 16UC1 millimetres or 32FC1 metres)"
        )
    kind, units_per_metre = DEPTH_ENCODINGS[msg.encoding]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    rows = _pixel_rows(msg, dtype.itemsize, where)
    values = np.ascontiguousarray(rows).view(dtype).reshape(int(msg.height), int(msg.width))
    depth = values.astype(np.float32)
    if units_per_metre != 1.0:
        depth /= np.float32(units_per_metre)  # divide, as geometry.depth_mm_u16_to_m does: same floats
    depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    return depth


def intrinsics_from_camera_info(msg) -> CameraIntrinsics:
    """Intrinsics from K, or from P's left 3x3 where K is all zeros (some drivers fill only P)."""
    k = [float(x) for x in msg.k]
    p = [float(x) for x in msg.p]
    if not any(k) and len(p) == 12 and any(p):
        k = p[0:3] + p[4:7] + p[8:11]
    return CameraIntrinsics.from_K(k, int(msg.width), int(msg.height), list(msg.d))


# ----------------------------------------------------------------------------- discovery
def discover_cameras(image_topics: Iterable[str], info_topics: Iterable[str]) -> list[CameraTopics]:
    """Cameras whose colour, registered depth and camera_info topics are all present.

    Topics are grouped by camera prefix over every suffix of every known layout
    (`topics.CAMERA_LAYOUTS`: hrcdata / RealSense / openni, Azure Kinect), so a camera
    with any of its three topics missing raises BadInputError naming the camera and
    the missing topic (the caller adds the file name); it is never dropped quietly.
    The camera of `/<ns>/color/...` is `<ns>` without its leading slash (`/camera` ->
    `camera`); topics at the root make the camera `topics.ROOT_CAMERA_NAME`.
    """
    images, infos = set(image_topics), set(info_topics)
    # prefix -> layout index -> role -> topics present, in the layout's order of preference
    groups: dict[str, dict[int, dict[str, list[str]]]] = {}
    for index, layout in enumerate(topics.CAMERA_LAYOUTS):
        for role, suffix in layout.suffixes():
            for topic in sorted(infos if role == "camera_info" else images):
                if topic.endswith(suffix):
                    roles = groups.setdefault(topic[: -len(suffix)], {}).setdefault(index, {})
                    roles.setdefault(role, []).append(topic)
    cameras = []
    for prefix in sorted(groups):
        name = prefix.lstrip("/") or topics.ROOT_CAMERA_NAME
        by_layout = groups[prefix]
        complete = [i for i in sorted(by_layout) if len(by_layout[i]) == 3]
        if complete:
            roles = by_layout[complete[0]]
            cameras.append(CameraTopics(name, roles["color"][0], roles["depth"][0], roles["camera_info"][0]))
            continue
        # The layout this camera follows most closely says what is missing.
        index = max(sorted(by_layout), key=lambda i: len(by_layout[i]))
        layout, roles = topics.CAMERA_LAYOUTS[index], by_layout[index]
        present = ", ".join(t for role in ("color", "depth", "camera_info") for t in roles.get(role, [])[:1])
        if "color" not in roles:
            raise BadInputError(f"camera {name!r} has {present} but no colour image {prefix + layout.color} (sensor_msgs/msg/Image)")
        if "depth" not in roles:
            wanted = " or ".join(prefix + s for s in layout.depths)
            raise BadInputError(f"camera {name!r} has {present} but no depth registered to colour ({wanted})")
        raise BadInputError(f"camera {name!r} has {present} but no {prefix + layout.camera_info} (sensor_msgs/msg/CameraInfo)")
    return cameras


class Recording:
    """An MCAP recording of RGB-D cameras and robot streams, read lazily.

    cameras: topics of each camera; found from the topic names when None.
    tolerance_ns: how far a camera's frame may be from the reference frame's stamp to
    be synchronised with it; default half the reference camera's frame period.

    Opening reads only the summary and the first few messages; it checks that every
    camera has its three topics with messages. After opening: `cameras`,
    `camera_names`, `intrinsics` (camera -> from its first camera_info),
    `frame_period_ns` (median of the reference camera's first stamp steps),
    `tolerance_ns`; `unmatched_frames` counts reference frames skipped by `frames()`.
    """

    def __init__(self, path: str | os.PathLike, cameras: Sequence[CameraTopics] | None = None, tolerance_ns: int | None = None):
        self.path = Path(path)
        self._file = self._open_checked()
        try:
            self._reader = SeekingReader(self._file, validate_crcs=True)
            self._decoder_factory = DecoderFactory()
            self._has_summary = True
            self._channels, self._schemas, counts = self._read_channels()
            self._message_counts = counts
            self.cameras = self._resolve_cameras(cameras)
            self.intrinsics, period_ns = self._scan_start()
            if tolerance_ns is not None and tolerance_ns < 0:
                raise BadInputError(f"{self.path}: sync tolerance must be >= 0 ns, got {tolerance_ns}")
            self.frame_period_ns = period_ns
            self.tolerance_ns = int(tolerance_ns) if tolerance_ns is not None else (period_ns // 2 if period_ns else 0)
        except BaseException:
            self._file.close()
            raise
        # Reference frames for which some camera had no frame within the tolerance.
        self.unmatched_frames = 0

    # -- opening
    def _fail(self, what: str) -> BadInputError:
        return BadInputError(f"{self.path}: {what}")

    def _open_checked(self):
        try:
            f = open(self.path, "rb")
        except OSError as err:
            raise self._fail(f"cannot open ({err.strerror}); check the path") from None
        head = f.read(len(_MCAP_MAGIC))
        f.seek(0, io.SEEK_END)
        size = f.tell()
        if head != _MCAP_MAGIC:
            f.close()
            raise self._fail("not an MCAP file (bad magic bytes); hrcdata reads ROS 2 recordings in MCAP (`ros2 bag record -s mcap`)")
        f.seek(max(0, size - len(_MCAP_MAGIC)))
        tail = f.read(len(_MCAP_MAGIC))
        f.seek(0)
        if size < _MIN_MCAP_BYTES or tail != _MCAP_MAGIC:
            f.close()
            why = f"{size} bytes, less than magic + footer + magic" if size < _MIN_MCAP_BYTES else "no end magic"
            raise self._fail(f"MCAP file is truncated ({why}; the recorder stopped before finishing it); {_RECOVER_HINT}")
        return f

    def _read_channels(self) -> tuple[dict[int, Channel], dict[int, Schema], dict[int, int] | None]:
        try:
            summary = self._reader.get_summary()
            self._has_summary = summary is not None
            if summary is not None:
                counts = dict(summary.statistics.channel_message_counts) if summary.statistics else None
                return dict(summary.channels), dict(summary.schemas), counts
            # A valid MCAP without summary: one pass over the records to list channels.
            self._file.seek(0)
            channels, schemas = {}, {}
            for record in StreamReader(self._file, validate_crcs=True).records:
                if isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Schema):
                    schemas[record.id] = record
            return channels, schemas, None
        except Exception as err:  # whatever a corrupt file makes mcap raise (OSError of a seek included)
            raise self._corrupt("cannot read the summary", err) from None

    def _corrupt(self, what: str, err: Exception) -> BadInputError:
        if isinstance(err, CRCValidationError):
            return self._fail(f"{what}: CRC mismatch, the data is corrupt ({err}); {_RECOVER_HINT}")
        return self._fail(f"{what}: the file is corrupt ({type(err).__name__}: {' '.join(str(err).split())}); {_RECOVER_HINT}")

    def topic_types(self) -> dict[str, str]:
        """topic -> message type of every channel in the file."""
        out = {}
        for ch in self._channels.values():
            schema = self._schemas.get(ch.schema_id)
            out[ch.topic] = schema.name if schema is not None else ""
        return out

    def message_count(self, topic: str) -> int | None:
        """Messages on `topic` (None when the file has no statistics)."""
        if self._message_counts is None:
            return None
        return sum(n for cid, n in self._message_counts.items() if cid in self._channels and self._channels[cid].topic == topic)

    def _resolve_cameras(self, cameras: Sequence[CameraTopics] | None) -> tuple[CameraTopics, ...]:
        types = self.topic_types()
        images = [t for t, ty in types.items() if ty == msgdefs.IMAGE]
        infos = [t for t, ty in types.items() if ty == msgdefs.CAMERA_INFO]
        if cameras is None:
            try:
                found = discover_cameras(images, infos)
            except BadInputError as err:
                raise self._fail(f"{err}; pass the topics explicitly") from None
            if not found:
                raise self._fail(
                    "no camera topics (expected /<cam>/color/image_raw with /<cam>/depth/image_raw and "
                    "/<cam>/color/camera_info, the RealSense layout /camera/color/image_raw + "
                    "/camera/aligned_depth_to_color/image_raw, or the Azure Kinect layout /rgb/image_raw + "
                    "/depth_to_rgb/image_raw + /rgb/camera_info); pass the topics explicitly if they are named otherwise"
                )
            cameras = found
        if len({c.camera for c in cameras}) != len(cameras):
            raise self._fail("two cameras share a name; give each camera its own name")
        for cam in cameras:
            for topic, wanted in ((cam.color, msgdefs.IMAGE), (cam.depth, msgdefs.IMAGE), (cam.camera_info, msgdefs.CAMERA_INFO)):
                if topic not in types:
                    raise self._fail(f"camera {cam.camera!r}: topic {topic} is not in the file")
                if types[topic] != wanted:
                    raise self._fail(f"camera {cam.camera!r}: {topic} is {types[topic] or 'schemaless'}, expected {wanted}")
                if self.message_count(topic) == 0:
                    raise self._fail(f"camera {cam.camera!r}: {topic} has no messages")
        return tuple(cameras)

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(c.camera for c in self.cameras)

    # -- decoding
    def _messages(self, wanted: list[str]) -> Iterator[tuple[Schema | None, Channel, Any]]:
        if self._has_summary:
            return self._reader.iter_messages(topics=wanted, log_time_order=True)
        # mcap's own fall-back for files without a summary does not check chunk CRCs.
        self._file.seek(0)
        return NonSeekingReader(self._file, validate_crcs=True).iter_messages(topics=wanted, log_time_order=True)

    def _decoder(self, schema: Schema | None, channel: Channel):
        try:
            decoder = self._decoder_factory.decoder_for(channel.message_encoding, schema)
        except Exception as err:
            raise self._fail(f"{channel.topic}: cannot parse its schema {schema.name!r} ({type(err).__name__}: {err})") from None
        if decoder is None:
            raise self._fail(
                f"{channel.topic}: no decoder for {channel.message_encoding!r} messages with "
                f"{schema.encoding if schema else 'no'} schema; only ros2msg schemas with CDR messages are supported"
            )
        return decoder

    def _decoded(self, topic_names: Iterable[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, log_time, decoded message) in log-time order.

        Any error of mcap, of the decompressors (lz4's RuntimeError, zstandard's
        ZstdError) or of the CDR decoder becomes a BadInputError naming the file and
        the message (or, for a chunk, the last message read before it).
        """
        wanted = list(topic_names)
        if not wanted:  # mcap would read every chunk to filter out every message
            return
        decoders: dict[int, Any] = {}
        last = None
        try:
            for schema, channel, message in self._messages(wanted):
                last = (channel.topic, message.log_time)
                if channel.id not in decoders:
                    decoders[channel.id] = self._decoder(schema, channel)
                try:
                    decoded = decoders[channel.id](message.data)
                except Exception as err:
                    raise self._corrupt(f"cannot decode {channel.topic} at log time {message.log_time} ns", err) from None
                yield channel.topic, message.log_time, decoded
        except BadInputError:
            raise
        except Exception as err:  # KeyboardInterrupt / SystemExit go through
            where = self._chunk_near(self._file.tell())
            if last:
                where += f" after {last[0]} at log time {last[1]} ns"
            raise self._corrupt(f"cannot read the chunk{where}", err) from None

    def _chunk_near(self, position: int) -> str:
        """' at byte N' of the chunk that ends at `position` (where mcap stops after
        reading a chunk it then fails to decompress or check), else ''."""
        try:
            summary = self._reader.get_summary() if self._has_summary else None
            for index in summary.chunk_indexes if summary else ():
                if index.chunk_start_offset < position <= index.chunk_start_offset + index.chunk_length:
                    return f" at byte {index.chunk_start_offset}"
        except Exception:  # only for the message; the original error is the one to report
            pass
        return ""

    def _scan_start(self) -> tuple[dict[str, CameraIntrinsics], int]:
        """First camera_info of each camera and the reference camera's frame period."""
        info_to_camera = {c.camera_info: c.camera for c in self.cameras}
        reference = self.cameras[0].color
        intrinsics: dict[str, CameraIntrinsics] = {}
        stamps: list[int] = []
        for topic, _, msg in self._decoded([*info_to_camera, reference]):
            if topic == reference:
                stamps.append(stamp_ns(msg.header))
            elif info_to_camera[topic] not in intrinsics:
                intrinsics[info_to_camera[topic]] = self._intrinsics(msg, topic)
            if len(intrinsics) == len(self.cameras) and len(stamps) >= _PERIOD_SAMPLES:
                break
        missing = [c for c in self.camera_names if c not in intrinsics]
        if missing:
            raise self._fail(f"camera {missing[0]!r} has no camera_info message")
        steps = np.diff(sorted(stamps))
        steps = steps[steps > 0]
        return intrinsics, int(np.median(steps)) if len(steps) else 0

    def _intrinsics(self, msg, topic: str) -> CameraIntrinsics:
        try:
            return intrinsics_from_camera_info(msg)
        except ValueError as err:
            raise self._fail(f"{topic}: unusable camera_info ({err})") from None

    def _camera_frame(self, cam: CameraTopics, intrinsics: CameraIntrinsics, color_msg, depth_msg) -> CameraFrame:
        stamp = stamp_ns(color_msg.header)
        color = decode_color(color_msg, f"{self.path}: {cam.color} at {stamp} ns")
        depth = decode_depth_m(depth_msg, f"{self.path}: {cam.depth} at {stamp_ns(depth_msg.header)} ns")
        size = (intrinsics.height, intrinsics.width)
        if color.shape[:2] != size:
            raise self._fail(f"{cam.color} is {color.shape[1]}x{color.shape[0]} but {cam.camera_info} says {size[1]}x{size[0]}")
        if depth.shape != size:
            raise self._fail(
                f"{cam.depth} is {depth.shape[1]}x{depth.shape[0]}, colour is {size[1]}x{size[0]}: depth is not registered to colour; record aligned depth"
            )
        return CameraFrame(cam.camera, stamp, color, depth, intrinsics, color_msg.header.frame_id)

    # -- frames
    def frames(self, reference: str | None = None, tolerance_ns: int | None = None) -> Iterator[SyncedFrames]:
        """Synchronised frames of all cameras, one per frame of the `reference` camera.

        A reference frame is skipped (and counted in `unmatched_frames`) when some
        camera has no colour or depth frame within the tolerance of its stamp.
        """
        by_name = {c.camera: c for c in self.cameras}
        ref_name = reference or self.cameras[0].camera
        if ref_name not in by_name:
            raise self._fail(f"no camera {ref_name!r} (cameras: {', '.join(by_name)})")
        tol = self.tolerance_ns if tolerance_ns is None else int(tolerance_ns)
        ref_topic = by_name[ref_name].color
        image_topics = [t for c in self.cameras for t in (c.color, c.depth)]
        others = [t for t in image_topics if t != ref_topic]
        info_to_camera = {c.camera_info: c.camera for c in self.cameras}
        intrinsics = dict(self.intrinsics)
        queues: dict[str, deque] = {t: deque() for t in image_topics}
        newest = -1
        self.unmatched_frames = 0

        def settled(topic: str, limit: int, ended: bool) -> bool:
            q = queues[topic]
            return ended or (q and q[-1][0] > limit) or newest > limit + _MAX_STREAM_LAG_NS

        def ready(ended: bool) -> Iterator[SyncedFrames]:
            ref_queue = queues[ref_topic]
            while ref_queue:
                t = ref_queue[0][0]
                if not all(settled(topic, t + tol, ended) for topic in others):
                    return
                ref_msg = ref_queue.popleft()[1]
                matched = {ref_topic: ref_msg}
                for topic in others:
                    q = queues[topic]
                    while q and q[0][0] < t - tol:  # too old for this and every later reference frame
                        q.popleft()
                    best = min(range(len(q)), key=lambda i: abs(q[i][0] - t), default=None)
                    if best is not None and abs(q[best][0] - t) <= tol:
                        matched[topic] = q[best][1]
                        for _ in range(best + 1):
                            q.popleft()
                if len(matched) < len(image_topics):
                    self.unmatched_frames += 1
                    continue
                yield SyncedFrames(
                    t,
                    {c.camera: self._camera_frame(c, intrinsics[c.camera], matched[c.color], matched[c.depth]) for c in self.cameras},
                )

        for topic, _, msg in self._decoded([*image_topics, *info_to_camera]):
            if topic in info_to_camera:
                intrinsics[info_to_camera[topic]] = self._intrinsics(msg, topic)
                continue
            stamp = stamp_ns(msg.header)
            queues[topic].append((stamp, msg))
            newest = max(newest, stamp)
            yield from ready(ended=False)
        yield from ready(ended=True)

    # -- other streams
    def _topics_present(self, names: Iterable[str]) -> list[str]:
        types = self.topic_types()
        return [t for t in names if t in types]

    def transforms(self, static: bool = False) -> Iterator[TimedTransforms]:
        """/tf messages (or /tf_static with static=True), in log-time order."""
        topic = TF_STATIC if static else TF
        for _, log_time, msg in self._decoded(self._topics_present([topic])):
            tfs = _transforms(msg)
            yield TimedTransforms(stamp_ns(msg.transforms[0].header) if msg.transforms else log_time, tfs)

    def static_transforms(self) -> tuple[Transform, ...]:
        """All static transforms; for a child published twice, the later one wins."""
        by_child: dict[str, Transform] = {}
        for message in self.transforms(static=True):
            for tf in message.transforms:
                by_child[tf.child] = tf
        return tuple(by_child.values())

    def joint_states(self, topic: str = JOINT_STATES) -> Iterator[JointStates]:
        for _, _, msg in self._decoded(self._topics_present([topic])):
            yield JointStates(
                stamp_ns(msg.header), tuple(msg.name), tuple(msg.position), tuple(msg.velocity), tuple(msg.effort)
            )

    def groundtruth_keys(self) -> tuple[str, ...]:
        prefix = GROUNDTRUTH_PREFIX
        return tuple(sorted(t[len(prefix):] for t in self.topic_types() if t.startswith(prefix)))

    def groundtruth(self, keys: Iterable[str] | None = None) -> Iterator[GroundTruth]:
        """/groundtruth/<key> messages (JSON parsed), in log-time order."""
        keys = self.groundtruth_keys() if keys is None else tuple(keys)
        wanted = self._topics_present(groundtruth_topic(k) for k in keys)
        prefix_len = len(GROUNDTRUTH_PREFIX)
        for topic, log_time, msg in self._decoded(wanted):
            try:
                data = json.loads(msg.data)
            except json.JSONDecodeError as err:
                raise self._fail(f"{topic} at {log_time} ns is not JSON ({err.msg})") from None
            yield GroundTruth(log_time, topic[prefix_len:], data)

    # -- lifetime
    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "Recording":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def iter_synced_frames(
    path: str | os.PathLike, cameras: Sequence[CameraTopics] | None = None, tolerance_ns: int | None = None
) -> Iterator[SyncedFrames]:
    """Synchronised frames of a recording, opened and closed around the iteration."""
    with Recording(path, cameras=cameras, tolerance_ns=tolerance_ns) as recording:
        yield from recording.frames()
