"""Write simulator ticks as a rosbag2-compatible MCAP file (ROS 2 CDR messages).

One `EpisodeWriter` per file. Per camera it publishes the colour image (rgb8), the
depth image registered to colour (16UC1 millimetres, 0 = no depth, REP 118) and the
camera_info, all in `<cam>_color_optical_frame`; plus /tf_static (once, latched),
/tf, /joint_states and /groundtruth/<key> (std_msgs/String JSON).

Every time written is the sim clock shifted to the episode's start time `start_ns`
(header stamp = log time = publish time = start_ns + tick stamp), never the wall
clock of the writing, and channels are registered in a fixed order, so the same ticks
and start give the same bytes. The file is written under a temporary name and renamed when
complete: a crash leaves no file that looks whole.
"""

from __future__ import annotations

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
from hrcdata.recording import msgdefs
from hrcdata.types import SimTick, Transform

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
# Chosen by tools/bench_recording.py (see BENCHMARKS.md, "Recording").
DEFAULT_COMPRESSION = "lz4"
# Several ticks of 320x240 RGB-D per chunk: bigger chunks compress a little better;
# a reader holds about one decompressed chunk per concurrently open chunk.
DEFAULT_CHUNK_SIZE = 4 * 1024 * 1024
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
    payload_bytes: dict[str, int] = field(default_factory=dict)  # image data bytes per image topic, uncompressed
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
    ):
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        self.path = Path(path)
        self.stats = RecordingStats(self.path)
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
            self._schemas = {name: self._mcap.register_msgdef(name, msgdefs.schema_text(name)) for name in msgdefs.RECORDED_TYPES}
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

    def _publish_static(self, stamp_ns: int) -> None:
        # Once, at the first tick's stamp (or the start for an episode without ticks).
        if not self._static_written and self._static_transforms:
            self._static_written = True
            self._publish(frames.TF_STATIC, msgdefs.TF_MESSAGE, tf_message(stamp_ns, self._static_transforms), stamp_ns, latched=True)

    def write_tick(self, tick: SimTick) -> None:
        """Publish everything one tick holds, in a fixed order, at the tick's stamp
        (shifted by the episode's start time)."""
        stamp = self._start_ns + tick.stamp_ns
        if stamp <= self._last_stamp_ns:
            raise ValueError(f"tick stamps must increase: {stamp} after {self._last_stamp_ns}")
        if stamp > _MAX_STAMP_NS:
            raise ValueError(f"stamp {stamp} ns does not fit builtin_interfaces/Time (int32 seconds)")
        self._last_stamp_ns = stamp
        self._publish_static(stamp)
        for name, cam in tick.cameras.items():
            cam_topics = frames.hrcdata_camera_topics(name)
            frame_id = frames.optical_frame(name)
            self._publish(cam_topics.camera_info, msgdefs.CAMERA_INFO, camera_info_message(stamp, frame_id, cam.intrinsics), stamp)
            self._publish_image(cam_topics.color, image_message(stamp, frame_id, cam.color, "rgb8"), stamp)
            self._publish_image(cam_topics.depth, image_message(stamp, frame_id, cam.depth_mm, "16UC1"), stamp)
        if tick.tf:
            self._publish(frames.TF, msgdefs.TF_MESSAGE, tf_message(stamp, tick.tf), stamp)
        if tick.joint_names:
            self._publish(frames.JOINT_STATES, msgdefs.JOINT_STATE, joint_state_message(stamp, tick), stamp)
        for key in sorted(tick.groundtruth):
            self._publish(frames.groundtruth_topic(key), msgdefs.STRING, {"data": groundtruth_json(tick.groundtruth[key])}, stamp)
        self.stats.ticks += 1

    def _publish_image(self, topic: str, message: dict, stamp_ns: int) -> None:
        self._publish(topic, msgdefs.IMAGE, message, stamp_ns)
        self.stats.payload_bytes[topic] = self.stats.payload_bytes.get(topic, 0) + len(message["data"])

    # -- finishing
    def close(self) -> RecordingStats:
        """Finish the file, make it durable and move it to `path`."""
        try:
            self._publish_static(self._start_ns)
            self._mcap.finish()
            commit_partial(self._file, self._tmp_path, self.path)
        except BaseException:  # a full disk, or SIGTERM while finishing
            self.abort()
            raise
        self.stats.file_bytes = self.path.stat().st_size
        return self.stats

    def abort(self) -> None:
        """Drop the partial file."""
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


def write_episode(
    path: str | os.PathLike,
    ticks: Iterable[SimTick],
    *,
    static_transforms: Iterable[Transform] = (),
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    compression: str = DEFAULT_COMPRESSION,
    on_tick=None,
    start_ns: int = 0,
) -> RecordingStats:
    """Write all `ticks` to `path` from `start_ns`; `on_tick(tick)` is called after each (progress)."""
    with EpisodeWriter(path, static_transforms=static_transforms, metadata=metadata, compression=compression,
                       start_ns=start_ns) as writer:
        for tick in ticks:
            writer.write_tick(tick)
            if on_tick is not None:
                on_tick(tick)
    return writer.stats
