"""Which topics are each camera's, checked before a recording is read.

`resolve_cameras` finds the cameras of a file's topics (`discovery`: hrcdata's layout,
the drivers' and the SDK's; then Foxglove's topics, paired by the frame_id of their
first messages, `foxglove`), or takes the `CameraTopics` a user passes, and checks that
every topic is in the file with the type it must have (sensor_msgs/Image,
image_transport's CompressedImage on a `.../compressed` or `.../compressedDepth` topic,
a Foxglove image type; CameraInfo or Foxglove's CameraCalibration) and has messages.
What is wrong comes back as one line (`CameraResolution.error`) for the reader to name
the file in.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from hrcdata.errors import BadInputError
from hrcdata.frames import CameraTopics
from hrcdata.recording import foxglove, msgdefs
from hrcdata.recording.discovery import CameraStreams, compressed_notes, discover_cameras, looked_for


@dataclass
class CameraResolution:
    streams: list[CameraStreams] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    compressed: set[str] = field(default_factory=set)        # image_transport CompressedImage topics
    foxglove: dict[str, str] = field(default_factory=dict)   # Foxglove image topic -> its type
    error: str | None = None


def resolve_cameras(source, types: dict[str, str], cameras: Sequence[CameraTopics] | None,
                    message_count: Callable[[str], int | None]) -> CameraResolution:
    """The cameras of a file (`source`, its topic `types`): found, or the `cameras`
    given, each topic checked; `message_count(topic)`: None where the file does not say."""
    out = CameraResolution()
    if cameras is None:
        try:
            streams = discover_cameras(types)
            streams += _foxglove_cameras(source, types, streams, message_count, out.notes)
        except BadInputError as err:
            out.error = str(err)
            return out
        out.notes += compressed_notes(types, streams)
        if not streams:
            out.error = f"no camera topics (looked for {looked_for()}); pass the topics explicitly if they are named otherwise"
            return out
    else:
        streams = [CameraStreams(c, "explicit") for c in cameras]
    if len({s.camera for s in streams}) != len(streams):
        out.error = "two cameras share a name; give each camera its own name"
        return out
    for s in streams:
        wanted = [(s.topics.color, image_type(types, s.topics.color)), (s.topics.depth, image_type(types, s.topics.depth, depth=True)),
                  (s.topics.camera_info, info_type(types, s.topics.camera_info))]
        if s.depth_info:
            wanted.append((s.depth_info, info_type(types, s.depth_info)))
        for topic, want in wanted:
            if topic not in types:
                out.error = f"camera {s.camera!r}: topic {topic} is not in the file"
            elif types[topic] != want:
                out.error = f"camera {s.camera!r}: {topic} is {types[topic] or 'schemaless'}, expected {want}"
            elif message_count(topic) == 0:
                out.error = f"camera {s.camera!r}: {topic} has no messages"
            if out.error is not None:
                return out
    out.streams = streams
    out.compressed = {t for s in streams for t in (s.topics.color, s.topics.depth) if types[t] == msgdefs.COMPRESSED_IMAGE}
    out.foxglove = {t: types[t] for s in streams for t in (s.topics.color, s.topics.depth) if types[t] in foxglove.IMAGE_TYPES}
    return out


def _foxglove_cameras(source, types: dict[str, str], ros_streams: list[CameraStreams],
                      message_count: Callable[[str], int | None], notes: list[str]) -> list[CameraStreams]:
    """Cameras of Foxglove topics, paired by the frame_id of their first messages; a
    frame that ROS topics already give is read from those (with a note)."""
    topics = foxglove.camera_topics(types)
    if not topics:
        return []
    infos = {s.topics.camera_info: s.camera for s in ros_streams}
    wanted = [t for t in (*topics, *infos) if message_count(t) != 0]
    first: dict[str, Any] = {}
    for topic, _, msg in source.messages(wanted, decode=wanted):
        first.setdefault(topic, msg)
        if len(first) == len(wanted):
            break
    ros_frames = {str(first[t].header.frame_id).strip("/"): camera for t, camera in infos.items() if t in first}
    cameras, found_notes = foxglove.discover_cameras(types, {t: first[t] for t in topics if t in first}, ros_frames)
    notes += found_notes
    return cameras


def image_type(types: dict[str, str], topic: str, depth: bool = False) -> str:
    """The type an image topic must have: CompressedImage on image_transport's
    compressed topics, sensor_msgs/Image elsewhere; a Foxglove image type where the topic
    has one (depth: RawImage only)."""
    if types.get(topic) in foxglove.IMAGE_TYPES:
        return foxglove.RAW_IMAGE if depth else types[topic]
    compressed = topic.endswith("/compressed") or topic.endswith("/compressedDepth")
    return msgdefs.COMPRESSED_IMAGE if compressed and types.get(topic) == msgdefs.COMPRESSED_IMAGE else msgdefs.IMAGE


def info_type(types: dict[str, str], topic: str) -> str:
    return foxglove.CAMERA_CALIBRATION if types.get(topic) == foxglove.CAMERA_CALIBRATION else msgdefs.CAMERA_INFO
