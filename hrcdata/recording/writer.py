"""Write simulator ticks as a rosbag2-compatible MCAP file (ROS 2 CDR messages).

One `EpisodeWriter` per file. Per camera it publishes the colour image, the depth image
registered to colour (16UC1 millimetres, 0 = no depth, REP 118) and the camera_info, all
in `<cam>_color_optical_frame`; plus /tf_static (once, latched), /tf, /joint_states and
/groundtruth/<key> (std_msgs/String JSON). The images go in one of two transports
(`image_transport`): "compressed" (the default, as real rigs record) publishes colour as
a JPEG sensor_msgs/CompressedImage on `<colour topic>/compressed` and depth as a
lossless compressedDepth PNG on `<depth topic>/compressedDepth`
(`hrcdata.recording.compressed`); "raw" publishes sensor_msgs/Image (rgb8, 16UC1).

Compressed images are encoded in a worker process where that pays (images of at least
`WORKER_MIN_PIXELS` per tick): PyBullet holds the GIL while it renders, so a thread
would wait for it, while a process encodes tick k while the simulator makes tick k+1.
A tick's messages are written once its images are encoded, in tick order, so the bytes
are the same whichever does the encoding.

Every time written is the sim clock shifted to the episode's start time `start_ns`
(header stamp = log time = publish time = start_ns + tick stamp), never the wall
clock of the writing, and channels are registered in a fixed order, so the same ticks
and start give the same bytes. The file is written under a temporary name and renamed when
complete: a crash leaves no file that looks whole.
"""

from __future__ import annotations

import collections
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer as Ros2Writer

from hrcdata.fileio import commit_partial, open_partial
from hrcdata.geometry import CameraIntrinsics, matrix_to_quat
from hrcdata import frames
from hrcdata.recording import compressed as compressed_images
from hrcdata.recording import msgdefs
from hrcdata.recording.encoding import EncodingProcessDied, PendingTick, encoding_process  # noqa: F401
from hrcdata.recording.topics import COMPRESSED_COLOR_SUFFIX, COMPRESSED_DEPTH_SUFFIX
from hrcdata.types import SimTick, Transform

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
# Chosen by tools/bench_recording.py (see BENCHMARKS.md, "Recording").
DEFAULT_COMPRESSION = "lz4"
# Several ticks of 320x240 RGB-D per chunk: bigger chunks compress a little better;
# a reader holds about one decompressed chunk per concurrently open chunk.
DEFAULT_CHUNK_SIZE = 4 * 1024 * 1024
IMAGE_TRANSPORTS = ("compressed", "raw")
# What `hrcdata record` writes unless told otherwise: what real rigs record (BENCHMARKS.md,
# "Compressed recording": 0.27-0.29 of the raw bytes).
DEFAULT_IMAGE_TRANSPORT = "compressed"
DEFAULT_JPEG_QUALITY = compressed_images.DEFAULT_JPEG_QUALITY
# Below this many pixels per tick the encoding (well under a millisecond) costs less
# than handing the images to a process.
WORKER_MIN_PIXELS = 3 * 160 * 120
_FORMATS = (compressed_images.COLOR_JPEG_FORMAT, compressed_images.DEPTH_PNG_FORMAT)
# Ticks whose images may be encoding at once: the simulator runs ahead by this much.
_MAX_PENDING_TICKS = 3
# builtin_interfaces/Time.sec is int32.
_MAX_STAMP_NS = (2**31 - 1) * 10**9


# ----------------------------------------------------------------------------- messages
def header(stamp_ns: int, frame_id: str) -> dict:
    sec, nanosec = divmod(int(stamp_ns), 10**9)
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame_id}


def image_message(stamp_ns: int, frame_id: str, pixels: np.ndarray, encoding: str) -> dict:
    """sensor_msgs/Image of a [H, W] or [H, W, C] array, rows packed, little-endian."""
    height, width = pixels.shape[:2]
    little_endian = pixels.dtype.newbyteorder("<")
    data = np.ascontiguousarray(pixels, dtype=little_endian).tobytes()
    return {
        "header": header(stamp_ns, frame_id),
        "height": height,
        "width": width,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": len(data) // height,
        "data": data,
    }


def compressed_image_message(stamp_ns: int, frame_id: str, fmt: str, data: bytes) -> dict:
    """sensor_msgs/CompressedImage: `format` as image_transport writes it, `data` the encoded bytes."""
    return {"header": header(stamp_ns, frame_id), "format": fmt, "data": data}


def camera_info_message(stamp_ns: int, frame_id: str, intrinsics: CameraIntrinsics) -> dict:
    """sensor_msgs/CameraInfo of a monocular pinhole camera with plumb-bob distortion."""
    return {
        "header": header(stamp_ns, frame_id),
        "height": intrinsics.height,
        "width": intrinsics.width,
        "distortion_model": "plumb_bob",
        "d": [float(x) for x in intrinsics.distortion],
        "k": [float(x) for x in intrinsics.K.ravel()],
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "p": [float(x) for x in intrinsics.P.ravel()],
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def tf_message(stamp_ns: int, transforms: Iterable[Transform]) -> dict:
    """tf2_msgs/TFMessage; each Transform maps child-frame points into its parent."""
    stamped = []
    for tf in transforms:
        matrix = np.asarray(tf.matrix, dtype=float)
        stamped.append(
            {
                "header": header(stamp_ns, tf.parent),
                "child_frame_id": tf.child,
                "transform": {
                    "translation": dict(zip("xyz", map(float, matrix[:3, 3]))),
                    "rotation": dict(zip("xyzw", matrix_to_quat(matrix))),
                },
            }
        )
    return {"transforms": stamped}


def joint_state_message(stamp_ns: int, tick: SimTick) -> dict:
    return {
        "header": header(stamp_ns, ""),
        "name": list(tick.joint_names),
        "position": [float(x) for x in tick.joint_positions],
        "velocity": [float(x) for x in tick.joint_velocities],
        "effort": [],
    }


def _finite(value: Any):
    """`value` with numpy values made plain and NaN / ±inf floats made None (JSON null).

    JSON has no NaN: Python's json would write the non-standard `NaN` token, which
    strict parsers (JavaScript, jq, Foxglove's) reject.
    """
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _json_default(value: Any):
    raise TypeError(f"ground truth value of type {type(value).__name__} is not JSON-serialisable")


def groundtruth_json(value: Any) -> str:
    """Canonical JSON (sorted keys, no spaces) so equal ground truth gives equal bytes;
    non-finite floats become null (strict JSON has no NaN)."""
    return json.dumps(_finite(value), sort_keys=True, separators=(",", ":"), default=_json_default, allow_nan=False)


# ----------------------------------------------------------------------------- writer
@dataclass
class RecordingStats:
    """What one written file holds: messages and payload bytes per topic, file size."""

    path: Path
    ticks: int = 0
    messages: dict[str, int] = field(default_factory=dict)
    payload_bytes: dict[str, int] = field(default_factory=dict)  # image data bytes per image topic (as written)
    file_bytes: int = 0


class _ChannelWriter(Ros2Writer):
    """mcap_ros2's writer with rosbag2's channel user data (QoS, type hash).

    mcap_ros2 registers a channel on a topic's first message with empty metadata;
    registering it here first, with the same ids the base class would use, lets
    `ros2 bag play` re-offer /tf_static as transient local.
    """

    def register_channel(self, topic: str, schema, metadata: Mapping[str, str]) -> None:
        # mcap_ros2 0.5-0.6 keep the mcap writer and topic->channel map in these
        # attributes; write_message() then finds the channel and does not re-register.
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema.id, metadata=dict(metadata)
        )
        self._channel_ids[topic] = channel_id


class EpisodeWriter:
    """Writes the ticks of one episode to `path` (an .mcap file), atomically.

    Use as a context manager: on a clean exit the file is finished and renamed into
    place; on an exception the temporary file is removed and nothing appears at `path`.
    image_transport: "compressed" (JPEG colour of `jpeg_quality`, compressedDepth PNG
    depth) or "raw" (sensor_msgs/Image). encoder: where compressed images are encoded,
    "process", "inline" or "auto" (a process for ticks of at least WORKER_MIN_PIXELS).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        static_transforms: Iterable[Transform] = (),
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        compression: str = DEFAULT_COMPRESSION,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        start_ns: int = 0,
        image_transport: str = DEFAULT_IMAGE_TRANSPORT,
        jpeg_quality: int = DEFAULT_JPEG_QUALITY,
        encoder: str = "auto",
    ):
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        check_image_transport(image_transport, jpeg_quality)
        if encoder not in ("auto", "process", "inline"):
            raise ValueError(f"encoder must be auto, process or inline, got {encoder!r}")
        self.path = Path(path)
        self.stats = RecordingStats(self.path)
        self.image_transport = image_transport
        self.jpeg_quality = int(jpeg_quality)
        self._encoder = encoder
        self._pending: collections.deque[PendingTick] = collections.deque()
        self._static_transforms = tuple(static_transforms)
        self._static_written = False
        self._last_stamp_ns = -1
        if not 0 <= int(start_ns) <= _MAX_STAMP_NS:
            raise ValueError(f"start_ns {start_ns} must be in [0, {_MAX_STAMP_NS}] (builtin_interfaces/Time)")
        self._start_ns = int(start_ns)
        self._file, self._tmp_path = open_partial(self.path, "wb")
        try:  # a failure (or SIGTERM) from here on must not leave the partial file behind
            # Chunk CRCs on, as libmcap writes by default: readers then detect corruption
            # that still decompresses (~0.4 ms per 320x240 RGB-D tick; BENCHMARKS.md).
            self._mcap = _ChannelWriter(self._file, chunk_size=chunk_size, compression=COMPRESSIONS[compression], enable_crcs=True)
            # Only the image type in use: a raw file's schemas are what they always were.
            unused = msgdefs.COMPRESSED_IMAGE if image_transport == "raw" else msgdefs.IMAGE
            self._schemas = {name: self._mcap.register_msgdef(name, msgdefs.schema_text(name))
                             for name in msgdefs.RECORDED_TYPES if name != unused}
            self._sequence: dict[str, int] = {}
            # rosbag2 writes this record; `ros2 bag info` shows the distro. The message
            # definitions and QoS format above are those of Jazzy and later.
            self._mcap.add_metadata("rosbag2", {"ROS_DISTRO": "jazzy"})
            for name, data in (metadata or {}).items():
                self._mcap.add_metadata(name, dict(data))
        except BaseException:
            self.abort()
            raise

    # -- writing
    def _publish(self, topic: str, type_name: str, message: dict, stamp_ns: int, *, latched: bool = False) -> None:
        if topic not in self._sequence:
            self._mcap.register_channel(topic, self._schemas[type_name], msgdefs.channel_metadata(type_name, latched=latched))
            self._sequence[topic] = 0
        self._mcap.write_message(
            topic, self._schemas[type_name], message, log_time=stamp_ns, publish_time=stamp_ns, sequence=self._sequence[topic]
        )
        self._sequence[topic] += 1
        self.stats.messages[topic] = self.stats.messages.get(topic, 0) + 1
        if type_name in (msgdefs.IMAGE, msgdefs.COMPRESSED_IMAGE):
            self.stats.payload_bytes[topic] = self.stats.payload_bytes.get(topic, 0) + len(message["data"])

    def _publish_static(self, stamp_ns: int) -> None:
        # Once, at the first tick's stamp (or the start for an episode without ticks).
        if not self._static_written and self._static_transforms:
            self._static_written = True
            self._publish(frames.TF_STATIC, msgdefs.TF_MESSAGE, tf_message(stamp_ns, self._static_transforms), stamp_ns, latched=True)

    def write_tick(self, tick: SimTick) -> None:
        """Publish everything one tick holds, in a fixed order, at the tick's stamp
        (shifted by the episode's start time). Compressed images may still be encoding
        when this returns; `close` writes what is left."""
        stamp = self._start_ns + tick.stamp_ns
        if stamp <= self._last_stamp_ns:
            raise ValueError(f"tick stamps must increase: {stamp} after {self._last_stamp_ns}")
        if stamp > _MAX_STAMP_NS:
            raise ValueError(f"stamp {stamp} ns does not fit builtin_interfaces/Time (int32 seconds)")
        self._last_stamp_ns = stamp
        raw = self.image_transport == "raw"
        messages: list = []
        for index, (name, cam) in enumerate(tick.cameras.items()):
            cam_topics = frames.hrcdata_camera_topics(name)
            frame_id = frames.optical_frame(name)
            messages.append((cam_topics.camera_info, msgdefs.CAMERA_INFO, camera_info_message(stamp, frame_id, cam.intrinsics)))
            if raw:
                messages.append((cam_topics.color, msgdefs.IMAGE, image_message(stamp, frame_id, cam.color, "rgb8")))
                messages.append((cam_topics.depth, msgdefs.IMAGE, image_message(stamp, frame_id, cam.depth_mm, "16UC1")))
            else:  # (camera, colour | depth): filled in once encoded
                messages.append((cam_topics.color + COMPRESSED_COLOR_SUFFIX, msgdefs.COMPRESSED_IMAGE, (index, 0)))
                messages.append((cam_topics.depth + COMPRESSED_DEPTH_SUFFIX, msgdefs.COMPRESSED_IMAGE, (index, 1)))
        if tick.tf:
            messages.append((frames.TF, msgdefs.TF_MESSAGE, tf_message(stamp, tick.tf)))
        if tick.joint_names:
            messages.append((frames.JOINT_STATES, msgdefs.JOINT_STATE, joint_state_message(stamp, tick)))
        for key in sorted(tick.groundtruth):
            messages.append((frames.groundtruth_topic(key), msgdefs.STRING, {"data": groundtruth_json(tick.groundtruth[key])}))
        images = [] if raw else [(cam.color, cam.depth_mm) for cam in tick.cameras.values()]
        self._pending.append(PendingTick(stamp, messages, images, self._encode(images)))
        self._write_encoded(wait=len(self._pending) > _MAX_PENDING_TICKS)

    def _encode(self, images: list):
        """encode_rgbd(images) now, or a Future of it from the encoding process."""
        if not images:
            return []
        pixels = sum(rgb.shape[0] * rgb.shape[1] for rgb, _ in images)
        if self._encoder == "process" or (self._encoder == "auto" and pixels >= WORKER_MIN_PIXELS):
            process = encoding_process()
            if process is not None:
                try:
                    return process.submit(images, self.jpeg_quality)
                except EncodingProcessDied:  # it died since the last tick: encode here
                    pass
        return compressed_images.encode_rgbd(images, self.jpeg_quality)

    def _write_encoded(self, *, wait: bool) -> None:
        """Write the pending ticks whose images are encoded, oldest first; with `wait`,
        wait for the oldest (the simulator is _MAX_PENDING_TICKS ahead)."""
        while self._pending and (wait or self._pending[0].done()):
            pending = self._pending[0]
            encoded = pending.result(self.jpeg_quality)
            self._publish_static(pending.stamp_ns)
            for topic, type_name, message in pending.messages:
                if isinstance(message, tuple):  # (camera index, 0 colour | 1 depth): encoded now
                    camera, which = message
                    message = compressed_image_message(pending.stamp_ns, frames.optical_frame(_camera_of(topic)),
                                                       _FORMATS[which], encoded[camera][which])
                self._publish(topic, type_name, message, pending.stamp_ns)
            self._pending.popleft()
            self.stats.ticks += 1
            wait = False

    def flush(self) -> None:
        """Write every tick given so far, waiting for its images' encoding."""
        while self._pending:
            self._write_encoded(wait=True)

    # -- finishing
    def close(self) -> RecordingStats:
        """Finish the file, make it durable and move it to `path`."""
        try:
            self.flush()
            self._publish_static(self._start_ns)
            self._mcap.finish()
            commit_partial(self._file, self._tmp_path, self.path)
        except BaseException:  # a full disk, or SIGTERM while finishing
            self.abort()
            raise
        self.stats.file_bytes = self.path.stat().st_size
        return self.stats

    def abort(self) -> None:
        """Drop the partial file (and the images still encoding)."""
        for pending in self._pending:
            if hasattr(pending.encoded, "cancel"):
                pending.encoded.cancel()
        self._pending.clear()
        try:
            self._file.close()
        except OSError:  # unflushed bytes on a full disk: the file goes anyway
            pass
        finally:
            self._tmp_path.unlink(missing_ok=True)

    def __enter__(self) -> "EpisodeWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _camera_of(topic: str) -> str:
    return topic.split("/")[1]


def check_image_transport(image_transport: str, jpeg_quality: int) -> None:
    if image_transport not in IMAGE_TRANSPORTS:
        raise ValueError(f"image transport must be one of {', '.join(IMAGE_TRANSPORTS)}, got {image_transport!r}")
    if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, int) or not 1 <= jpeg_quality <= 100:
        raise ValueError(f"JPEG quality must be an integer in [1, 100], got {jpeg_quality!r}")


def write_episode(
    path: str | os.PathLike,
    ticks: Iterable[SimTick],
    *,
    static_transforms: Iterable[Transform] = (),
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    compression: str = DEFAULT_COMPRESSION,
    on_tick=None,
    start_ns: int = 0,
    image_transport: str = DEFAULT_IMAGE_TRANSPORT,
    jpeg_quality: int = DEFAULT_JPEG_QUALITY,
    encoder: str = "auto",
) -> RecordingStats:
    """Write all `ticks` to `path` from `start_ns`; `on_tick(tick)` is called after each (progress)."""
    with EpisodeWriter(path, static_transforms=static_transforms, metadata=metadata, compression=compression,
                       start_ns=start_ns, image_transport=image_transport, jpeg_quality=jpeg_quality,
                       encoder=encoder) as writer:
        for tick in ticks:
            writer.write_tick(tick)
            if on_tick is not None:
                on_tick(tick)
    return writer.stats
