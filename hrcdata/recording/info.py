"""What `hrcdata record info` reports: the `ros2 bag info` of hrcdata.

`summarise(path)` reads every message of the recording once, so a recording it calls
good reads whole: it decodes every image of every camera (and registers depth where
that happens on read), every /tf, /tf_static, /joint_states and /groundtruth message,
counts the messages of every other topic, and checks the counts against what the
container declares. `RecordingInfo` holds the result; `to_json` / `from_json` round
trip it exactly (scripts read `record info --json`), `render` writes it for people.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import asdict, dataclass, fields
from datetime import datetime, timezone

from hrcdata.frames import GROUNDTRUTH_PREFIX, JOINT_STATES, TF, TF_STATIC
from hrcdata.recording import msgdefs
from hrcdata.recording.images import stamp_ns
from hrcdata.recording.integrity import corrupt
from hrcdata.recording.reader import Recording
from hrcdata.recording.streams import check_stream_types, parse_groundtruth, parse_joint_states, parse_transforms
from hrcdata.recording.sync import skew_summary_ms

_CONTAINERS = {"mcap": "MCAP file", "rosbag2": "rosbag2 directory", "ros1": "ROS 1 bag"}
# Types `record info` decodes (and so checks) wherever they appear; others are counted.
_CHECKED_TYPES = {msgdefs.TF_MESSAGE, msgdefs.JOINT_STATE}


@dataclass(frozen=True)
class TopicSummary:
    topic: str
    type: str
    count: int
    serialization: str


@dataclass(frozen=True)
class CameraSummary:
    name: str
    width: int
    height: int
    rate_hz: float | None  # colour frames per second over the recording (None: one frame)
    color_topic: str
    depth_topic: str
    camera_info_topic: str
    depth: str  # how depth reaches the colour pixels
    registered_on_read: bool
    depth_skew_ms: dict | None  # |depth stamp - colour stamp| of the pairs: median_ms, max_ms
    camera_skew_ms: dict | None  # |colour stamp - reference stamp| (None for the reference)
    color_transport: str = "raw"  # raw, compressed jpeg, compressed png, foxglove.CompressedImage <format>, foxglove.CompressedVideo <codec>
    depth_transport: str = "raw"  # raw, compressedDepth png, compressedDepth rvl, foxglove.RawImage <encoding>


@dataclass(frozen=True)
class RecordingInfo:
    path: str
    container: str  # mcap, rosbag2, ros1
    storage: str
    files: tuple[str, ...]
    size_bytes: int
    compression: str
    start_ns: int | None
    end_ns: int | None
    message_count: int
    topics: tuple[TopicSummary, ...]
    cameras: tuple[CameraSummary, ...]
    reference_camera: str
    sync_tolerance_ms: float
    synchronised_frames: int
    unmatched_frames: int
    groundtruth: dict  # key -> messages
    tf_messages: int
    tf_static_transforms: int
    joint_states: int
    notes: tuple[str, ...] = ()
    dropped: tuple[str, ...] = ()  # what --recover left out

    @property
    def duration_s(self) -> float:
        return 0.0 if self.start_ns is None else (self.end_ns - self.start_ns) / 1e9

    def to_dict(self) -> dict:
        out = asdict(self)
        out["duration_s"] = self.duration_s
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict) -> "RecordingInfo":
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in data.items() if k in known}
        values["files"] = tuple(values["files"])
        values["notes"] = tuple(values.get("notes", ()))
        values["dropped"] = tuple(values.get("dropped", ()))
        values["topics"] = tuple(TopicSummary(**t) for t in values["topics"])
        values["cameras"] = tuple(CameraSummary(**c) for c in values["cameras"])
        return cls(**values)

    @classmethod
    def from_json(cls, text: str) -> "RecordingInfo":
        return cls.from_dict(json.loads(text))

    def render(self) -> str:
        """Human-readable, in the spirit of `ros2 bag info`."""
        rows = [("Path", self.path), ("Files", "\n".join(self.files)), ("Bag size", _size(self.size_bytes)),
                ("Storage", f"{self.storage} ({_CONTAINERS.get(self.container, self.container)}, {len(self.files)} file{'s' if len(self.files) != 1 else ''})"), ("Duration", f"{self.duration_s:.3f} s"),
                ("Start", _time(self.start_ns)), ("End", _time(self.end_ns)), ("Messages", str(self.message_count)),
                ("Compression", self.compression)]
        width = max(len(t.topic) for t in self.topics) if self.topics else 0
        rows.append(("Topic information", "\n".join(
            f"Topic: {t.topic:<{width}} | Type: {t.type} | Count: {t.count} | Serialization Format: {t.serialization}" for t in self.topics
        )))
        rows.append(("Cameras", "\n".join(_camera_line(c) for c in self.cameras)))
        rows.append(("Synchronisation", (
            f"{self.synchronised_frames} synchronised frames ({self.unmatched_frames} unmatched) of reference camera "
            f"{self.reference_camera}, sync tolerance {self.sync_tolerance_ms:g} ms"
        )))
        gt = ", ".join(f"{key} ({n})" for key, n in sorted(self.groundtruth.items())) or "none"
        rows.append(("Ground truth", gt))
        rows.append(("Robot", f"{TF} {self.tf_messages} messages, {TF_STATIC} {self.tf_static_transforms} transforms, {JOINT_STATES} {self.joint_states} messages"))
        for label, items in (("Notes", self.notes), ("Recovered", self.dropped)):
            if items:
                rows.append((label, "\n".join(items)))
        pad = max(len(label) for label, _ in rows) + 2
        lines = []
        for label, value in rows:
            first, *rest = value.split("\n") if value else [""]
            lines.append(f"{label + ':':<{pad}}{first}")
            lines += [" " * pad + line for line in rest]
        return "\n".join(lines)


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n} B" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return ""


def _time(ns: int | None) -> str:
    if ns is None:
        return "-"
    sec, nsec = divmod(ns, 10**9)
    when = datetime.fromtimestamp(sec, tz=timezone.utc)
    return f"{when:%b %d %Y %H:%M:%S}.{nsec:09d} UTC ({sec}.{nsec:09d})"


def _skew(label: str, skew: dict | None) -> str:
    return f"{label} {skew['median_ms']:.1f} ms median, {skew['max_ms']:.1f} ms max" if skew else f"{label} -"


def _camera_line(c: CameraSummary) -> str:
    rate = f"{c.rate_hz:.2f} Hz" if c.rate_hz else "one frame"
    parts = [f"{c.name}: {c.width}x{c.height} at {rate}, depth {c.depth}", _skew("colour-depth skew", c.depth_skew_ms)]
    if (c.color_transport, c.depth_transport) != ("raw", "raw"):
        parts.insert(1, f"colour {c.color_transport}, depth {c.depth_transport}")
    if c.camera_skew_ms is not None:
        parts.append(_skew("skew to the reference camera", c.camera_skew_ms))
    return "; ".join(parts)


def summarise(path: str | os.PathLike, *, sync_tolerance_ns: int | None = None, recover: bool = False) -> RecordingInfo:
    """Read the whole recording at `path` and describe it (see the module docstring)."""
    with Recording(path, sync_tolerance_ns=sync_tolerance_ns, recover=recover) as rec:
        source = rec.source
        topic_types = rec.topic_types()
        frame_topics = set(rec.frame_topics())
        gt_topics = {t for t in topic_types if t.startswith(GROUNDTRUTH_PREFIX)}
        # The streams the reader's API reads by name must have their types, like any other.
        robot = {TF: msgdefs.TF_MESSAGE, TF_STATIC: msgdefs.TF_MESSAGE, JOINT_STATES: msgdefs.JOINT_STATE}
        for topic, type_name in robot.items():
            check_stream_types(source.topics, [topic] if topic in topic_types else [], type_name, str(rec.path))
        check_stream_types(source.topics, gt_topics, msgdefs.STRING, str(rec.path))
        decode = frame_topics | gt_topics | {t for t, ty in topic_types.items() if ty in _CHECKED_TYPES}
        color_topics = {c.color: c.camera for c in rec.cameras}
        counts: Counter = Counter()
        times: list[int] = []
        color_stamps: dict[str, list[int]] = {c.camera: [] for c in rec.cameras}
        static_children: set[str] = set()

        def read_and_check():
            for topic, log_time, msg in source.messages(list(topic_types), decode=decode):
                counts[topic] += 1
                if not times:
                    times[:] = [log_time, log_time]
                times[0], times[1] = min(times[0], log_time), max(times[1], log_time)
                where = f"{rec.path}: {topic} at log time {log_time} ns"
                type_name = topic_types[topic]
                if topic in color_topics:
                    stamps = color_stamps[color_topics[topic]]
                    stamps[:] = [*stamps[:1], stamp_ns(msg.header)]  # first and last
                    counts[("frames", topic)] += 1
                elif topic in gt_topics:
                    parse_groundtruth(topic, log_time, msg, str(rec.path))
                elif type_name == msgdefs.TF_MESSAGE:
                    message = parse_transforms(msg, log_time, where)
                    if topic == TF_STATIC:
                        static_children.update(tf.child for tf in message.transforms)
                elif type_name == msgdefs.JOINT_STATE:
                    parse_joint_states(msg, where)
                yield topic, log_time, msg

        pairer = rec.new_pairer()
        synchronised = sum(1 for _ in rec.synchronise(read_and_check(), pairer))
        if not source.dropped:
            for topic, info in source.topics.items():
                if info.count is not None and info.count != counts[topic]:
                    raise corrupt(str(rec.path), f"{topic} holds {counts[topic]} messages, the container declares {info.count}")
        stats = pairer.stats
        cameras = []
        for s in rec.streams:
            k = rec.intrinsics[s.camera]
            first_last = color_stamps[s.camera]
            n = counts[("frames", s.topics.color)]
            rate = (n - 1) * 1e9 / (first_last[1] - first_last[0]) if n > 1 and first_last[1] > first_last[0] else None
            cameras.append(CameraSummary(
                s.camera, k.width, k.height, rate, s.topics.color, s.topics.depth, s.topics.camera_info,
                rec.depth_registration(s.camera), s.camera in rec.registrations,
                skew_summary_ms(stats.depth_skews_ns.get(s.camera, [])),
                None if s.camera == pairer.reference else skew_summary_ms(stats.camera_skews_ns.get(s.camera, [])),
                *rec.transports(s.camera),
            ))
        topics = tuple(
            TopicSummary(t, info.type, counts[t], info.serialization) for t, info in sorted(source.topics.items())
        )
        return RecordingInfo(
            path=str(rec.path), container=source.kind, storage=source.storage, files=tuple(str(f) for f in source.files),
            size_bytes=source.size_bytes, compression=source.compression,
            start_ns=times[0] if times else None, end_ns=times[1] if times else None,
            message_count=sum(counts[t] for t in topic_types), topics=topics, cameras=tuple(cameras),
            reference_camera=pairer.reference, sync_tolerance_ms=pairer.tolerance_ns / 1e6,
            synchronised_frames=synchronised, unmatched_frames=stats.unmatched_frames,
            groundtruth={t[len(GROUNDTRUTH_PREFIX):]: counts[t] for t in sorted(gt_topics)},
            tf_messages=counts[TF], tf_static_transforms=len(static_children), joint_states=counts[JOINT_STATES],
            notes=tuple(rec.notes), dropped=tuple(rec.dropped),
        )
