"""Foxglove's camera messages, as Foxglove's own SDK (`foxglove-sdk`) writes them to MCAP.

The SDK writes protobuf messages (message and schema encoding `protobuf`), each channel's
schema a FileDescriptorSet in the file; `mcap-protobuf-support` builds the message classes
from it, and each class is checked for the fields read here before a message is trusted.
A decoded message is a `FoxgloveMessage`: the protobuf message with a ROS-style `header`
(its `timestamp` and `frame_id`), so the reader treats it as it treats sensor_msgs:

- `foxglove.CompressedImage`: colour, `format` jpeg, png, webp or avif (decoded by OpenCV,
  through `compressed` where image_transport's transport has the same payload).
- `foxglove.CompressedVideo`: colour, `format` h264 / h265 (Annex B), av1 (low-overhead OBUs)
  or vp9, one frame per message. A video stream is decoded in order (`VideoStreams`, with
  PyAV) from its first key frame; leading delta frames, which cannot decode, are skipped
  with a note.
- `foxglove.RawImage`: depth `16UC1` / `mono16` (millimetres) or `32FC1` (metres), read by
  `images.decode_depth_m` (the SDK writes little-endian data); colour encodings as
  sensor_msgs/Image's.
- `foxglove.CameraCalibration`: K, D, width, height and the distortion model (read as a
  CameraInfo: `images.intrinsics_from_camera_info` reads K, D, P by either case).

Topics are named as the user chose, so a camera is the colour, depth and calibration topics
sharing a `frame_id` (`discover_cameras`); it is named after that frame, without a trailing
`_color_optical_frame` / `_optical_frame`. Every payload that does not decode raises
BadInputError naming the file, topic and stamp.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.frames import CameraTopics
from hrcdata.recording import images
from hrcdata.recording.compressed import _imdecode, decode_compressed_color
from hrcdata.recording.discovery import CameraStreams
from hrcdata.recording.integrity import corrupt, one_line
from hrcdata.recording.images import stamp_ns

COMPRESSED_IMAGE = "foxglove.CompressedImage"
COMPRESSED_VIDEO = "foxglove.CompressedVideo"
RAW_IMAGE = "foxglove.RawImage"
CAMERA_CALIBRATION = "foxglove.CameraCalibration"
IMAGE_TYPES = (COMPRESSED_IMAGE, COMPRESSED_VIDEO, RAW_IMAGE)
LAYOUT = "Foxglove"
# Suffixes of a frame_id dropped to name its camera (the ROS optical-frame convention).
_FRAME_SUFFIXES = ("_color_optical_frame", "_optical_frame")
# Image formats whose payload image_transport's compressed colour has too (`compressed`).
_SHARED_FORMATS = ("jpeg", "jpg", "png")
_OPENCV_FORMATS = ("webp", "avif")
# Foxglove `format` -> PyAV decoders, in order of preference (FFmpeg's own av1 decoder
# needs hardware; libdav1d is the software one).
VIDEO_DECODERS = {"h264": ("h264",), "h265": ("hevc",), "av1": ("libdav1d", "av1"), "vp9": ("vp9",)}

# protobuf field types (google.protobuf.descriptor.FieldDescriptor.TYPE_*)
_DOUBLE, _STRING, _MESSAGE, _BYTES, _FIXED32 = 1, 9, 11, 12, 7
_STAMPED = {"timestamp": (_MESSAGE, False), "frame_id": (_STRING, False)}
# The fields read here, as Foxglove's schemas declare them: name -> (type, repeated).
_FIELDS = {
    COMPRESSED_IMAGE: {**_STAMPED, "data": (_BYTES, False), "format": (_STRING, False)},
    COMPRESSED_VIDEO: {**_STAMPED, "data": (_BYTES, False), "format": (_STRING, False)},
    RAW_IMAGE: {**_STAMPED, "width": (_FIXED32, False), "height": (_FIXED32, False), "encoding": (_STRING, False),
                "step": (_FIXED32, False), "data": (_BYTES, False)},
    CAMERA_CALIBRATION: {**_STAMPED, "width": (_FIXED32, False), "height": (_FIXED32, False), "distortion_model": (_STRING, False),
                         "D": (_DOUBLE, True), "K": (_DOUBLE, True), "P": (_DOUBLE, True)},
}


# ----------------------------------------------------------------------------- decoding
class FoxgloveMessage:
    """A decoded Foxglove message seen as a ROS one: `header.stamp` (sec, nanosec) and
    `header.frame_id` from its `timestamp` and `frame_id`; its own fields read through.
    `image` holds the RGB frame of a CompressedVideo message once decoded in order."""

    is_bigendian = 0  # Foxglove's RawImage data is little-endian

    def __init__(self, message):
        self.message = message
        stamp = message.timestamp
        self.header = SimpleNamespace(stamp=SimpleNamespace(sec=stamp.seconds, nanosec=stamp.nanos), frame_id=message.frame_id)
        self.stamped = message.HasField("timestamp")
        self.image: np.ndarray | None = None

    @property
    def type_name(self) -> str:
        return self.message.DESCRIPTOR.full_name

    def __getattr__(self, name: str):
        return getattr(self.message, name)


@functools.lru_cache(maxsize=64)
def _message_class(type_name: str, schema: bytes) -> type | str:
    """The protobuf class of `type_name` built from the file's FileDescriptorSet, or why
    there is none."""
    from mcap.records import Schema
    from mcap_protobuf.decoder import DecoderFactory

    try:
        decode = DecoderFactory().decoder_for("protobuf", Schema(id=1, name=type_name, encoding="protobuf", data=schema))
        message_class = type(decode(b""))
    except Exception as err:  # protobuf's and mcap's errors on a damaged FileDescriptorSet
        return f"its protobuf schema {type_name!r} does not parse ({one_line(err)})"
    fields = {f.name: f for f in message_class.DESCRIPTOR.fields}
    for name, (kind, repeated) in _FIELDS.get(type_name, {}).items():
        field = fields.get(name)
        if field is None:
            return f"its schema {type_name!r} is not Foxglove's: it has no field {name!r}"
        if field.type != kind or field.is_repeated != repeated:
            return f"its schema {type_name!r} is not Foxglove's: field {name!r} is of protobuf type {field.type}, Foxglove's of {kind}"
    return message_class


def protobuf_decoder(type_name: str, schema: bytes, where: str) -> Callable[[Any], Any]:
    """A decoder of `type_name` protobuf messages from the file's own schema; Foxglove's
    stamped messages come out as `FoxgloveMessage`. Raises BadInputError naming `where`."""
    message_class = _message_class(type_name, bytes(schema))
    if isinstance(message_class, str):
        raise corrupt(where, message_class)
    stamped = all(f in message_class.DESCRIPTOR.fields_by_name for f in _STAMPED)

    def decode(data):
        message = message_class.FromString(bytes(data))
        return FoxgloveMessage(message) if stamped else message

    return decode


def format_of(msg) -> str:
    """What says how an image is stored: `format` (compressed) or `encoding` (raw)."""
    return str(getattr(msg, "format", "") or getattr(msg, "encoding", "") or "")


def transport(type_name: str, fmt: str) -> str:
    """How a Foxglove image stream was recorded, for `record info`: the type and its
    codec or encoding (`foxglove.CompressedVideo h264`, `foxglove.RawImage 16UC1`)."""
    return f"{type_name} {fmt.strip().lower() if type_name != RAW_IMAGE else fmt.strip()}".strip()


def decode_color(msg: FoxgloveMessage, where: str) -> np.ndarray:
    """uint8 RGB [H, W, 3] of a Foxglove colour message (a CompressedVideo one must have
    been decoded in order first, by `VideoStreams`)."""
    if msg.image is not None:
        return msg.image
    if msg.type_name == RAW_IMAGE:
        return images.decode_color(msg, where)
    if msg.type_name == COMPRESSED_VIDEO:
        raise BadInputError(f"{where}: a video frame read out of order; read the stream from its start")
    fmt = str(msg.format).strip().lower()
    if fmt in _SHARED_FORMATS:
        return decode_compressed_color(msg, where)  # plain "jpeg"/"png": a file of true colours
    if fmt not in _OPENCV_FORMATS:
        raise BadInputError(f"{where}: {COMPRESSED_IMAGE} format {msg.format!r} is not supported (jpeg, png, webp or avif)")
    image = _imdecode(bytes(msg.data), where, fmt)
    if image.dtype != np.uint8:
        raise BadInputError(f"{where}: the {fmt} image is {image.dtype}; only 8-bit colour is supported")
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    return np.ascontiguousarray(image[:, :, 2::-1])  # OpenCV decodes to BGR(A)


# ----------------------------------------------------------------------------- video
def _annexb_nal_units(data: bytes) -> list[bytes]:
    """The NAL units of an Annex B byte stream (split at 00 00 01 start codes)."""
    units, start = [], data.find(b"\x00\x00\x01")
    while start >= 0:
        start += 3
        end = data.find(b"\x00\x00\x01", start)
        units.append(data[start : end if end >= 0 else len(data)].rstrip(b"\x00"))
        start = end
    return [u for u in units if u]


def _leb128(data: bytes, at: int) -> tuple[int, int]:
    value = shift = 0
    while at < len(data):
        byte = data[at]
        value |= (byte & 0x7F) << shift
        at, shift = at + 1, shift + 7
        if not byte & 0x80:
            break
    return value, at


def _av1_key_frame(data: bytes) -> bool:
    """A low-overhead AV1 temporal unit holding a key frame: a frame (header) OBU with
    show_existing_frame 0 and frame_type KEY_FRAME (AV1 spec 5.3, 5.9.2)."""
    at = 0
    while at < len(data):
        header = data[at]
        obu_type, has_extension, has_size = (header >> 3) & 0xF, header & 0x4, header & 0x2
        at += 2 if has_extension else 1
        size, at = _leb128(data, at) if has_size else (len(data) - at, at)
        if obu_type in (3, 6) and at < len(data):  # OBU_FRAME_HEADER, OBU_FRAME
            first = data[at]
            return not first & 0x80 and (first >> 5) & 0x3 == 0
        at += size
    return False


def _vp9_key_frame(data: bytes) -> bool:
    """A VP9 frame whose uncompressed header says KEY_FRAME (VP9 spec 6.2)."""
    if not data or data[0] >> 6 != 0b10:  # frame_marker
        return False
    bits = data[0] & 0x3F  # profile_low_bit, profile_high_bit, [reserved_zero], show_existing_frame, frame_type
    profile = ((bits >> 5) & 1) | (((bits >> 4) & 1) << 1)
    position = 3 if profile < 3 else 2  # the bit index of show_existing_frame, counted from the right
    return not (bits >> position) & 1 and not (bits >> (position - 1)) & 1


def is_key_frame(fmt: str, data: bytes) -> bool:
    """Whether a CompressedVideo packet can start decoding: an H.264 IDR, an H.265 IRAP
    (NAL types 16-23), an AV1 or VP9 key frame."""
    if fmt == "h264":
        return any(unit[0] & 0x1F == 5 for unit in _annexb_nal_units(data))
    if fmt == "h265":
        return any(16 <= (unit[0] >> 1) & 0x3F <= 23 for unit in _annexb_nal_units(data))
    if fmt == "av1":
        return _av1_key_frame(data)
    return _vp9_key_frame(data)


def _open_decoder(fmt: str, where: str):
    import av

    for name in VIDEO_DECODERS[fmt]:
        try:
            codec = av.CodecContext.create(name, "r")
        except Exception:  # a build without this decoder: try the next
            continue
        # One picture out per packet in: slice threads only (frame threads delay output),
        # and a damaged packet fails instead of being concealed.
        codec.thread_type = "SLICE"
        codec.options = {"err_detect": "explode", **({"max_frame_delay": "1"} if name == "libdav1d" else {})}
        return codec
    raise BadInputError(f"{where}: this PyAV build has no {fmt} decoder ({', '.join(VIDEO_DECODERS[fmt])}); install the `av` wheel from PyPI")


@dataclass
class _Video:
    camera: str
    format: str = ""
    codec: Any = None
    packets: int = 0
    skipped: int = 0
    broken: bool = False  # a packet did not decode: nothing does until the next key frame (--recover reads on)


class VideoStreams:
    """The CompressedVideo topics of one pass over a recording, each decoded in order.

    `decode(topic, msg)` decodes a packet into `msg.image` and returns the message, or
    returns None for a delta frame before the stream's first key frame (counted, said in
    `notes`). `finish()` refuses a stream that never had a key frame."""

    def __init__(self, path, cameras: dict[str, str]):
        self.path = path
        self._videos = {topic: _Video(camera) for topic, camera in cameras.items()}
        self.notes: list[str] = []

    def __contains__(self, topic: str) -> bool:
        return topic in self._videos

    def decode(self, topic: str, msg: FoxgloveMessage) -> FoxgloveMessage | None:
        import av

        video = self._videos[topic]
        where = f"{self.path}: {topic} at {stamp_ns(msg.header)} ns"
        fmt = str(msg.format).strip().lower()
        if not video.format:
            if fmt not in VIDEO_DECODERS:
                raise BadInputError(f"{where}: {COMPRESSED_VIDEO} format {msg.format!r} is not supported ({', '.join(VIDEO_DECODERS)})")
            video.format = fmt
        elif fmt != video.format:
            raise BadInputError(f"{where}: the video's format changes from {video.format!r} to {fmt!r}; the stream is corrupt")
        data = bytes(msg.data)
        video.packets += 1
        if video.codec is None:
            if not is_key_frame(fmt, data):
                if video.broken:
                    raise BadInputError(f"{where}: a {fmt} delta frame after a packet that did not decode; nothing decodes before the next key frame; the video is corrupt")
                video.skipped += 1
                return None
            video.broken = False
            video.codec = _open_decoder(fmt, where)
            if video.skipped:
                self.notes.append(
                    f"camera {video.camera!r}: {topic} starts with {video.skipped} delta frame{'s' if video.skipped != 1 else ''} "
                    f"before its first key frame; read from the key frame at {stamp_ns(msg.header)} ns"
                )
        try:
            pictures = video.codec.decode(av.Packet(data)) if data else None
        except av.FFmpegError as err:
            video.codec, video.broken = None, True
            why = getattr(err, "strerror", None) or one_line(err)
            raise BadInputError(f"{where}: the {fmt} packet ({len(data)} bytes) does not decode ({why}); the video is corrupt") from None
        if not pictures or len(pictures) != 1:
            video.codec, video.broken = None, True
            got = "no picture" if not pictures else f"{len(pictures)} pictures"
            raise BadInputError(f"{where}: the {fmt} packet ({len(data)} bytes) decodes to {got}, not one frame; the video is corrupt or has B-frames")
        msg.image = pictures[0].to_ndarray(format="rgb24")
        return msg

    def finish(self) -> None:
        for topic, video in self._videos.items():
            if video.packets and video.codec is None and not video.broken:
                raise BadInputError(f"{self.path}: {topic} holds {video.packets} video packets and no key frame; nothing decodes (record with key frames)")


# ----------------------------------------------------------------------------- discovery
def camera_topics(types: dict[str, str]) -> list[str]:
    """The Foxglove image and calibration topics of a recording."""
    return sorted(t for t, ty in types.items() if ty in (*IMAGE_TYPES, CAMERA_CALIBRATION))


def camera_name(frame_id: str) -> str:
    name = frame_id.strip("/")
    for suffix in _FRAME_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def _role(type_name: str, msg) -> str:
    if type_name == CAMERA_CALIBRATION:
        return "calibration"
    if type_name == RAW_IMAGE and str(msg.encoding) in images.DEPTH_ENCODINGS:
        return "depth"
    return "color"


def discover_cameras(types: dict[str, str], first: dict[str, Any], ros_frames: dict[str, str]) -> tuple[list[CameraStreams], list[str]]:
    """Cameras of Foxglove topics, paired by frame_id, and notes on what is left unread.

    first: topic -> its first message (topics without one cannot be paired and are left
    unread with a note); ros_frames: frame_id -> the camera found from ROS topics on that
    frame (its topics win, as raw ones do over compressed)."""
    notes: list[str] = []
    frames: dict[str, dict[str, list[str]]] = {}  # frame_id -> role -> topics
    for topic in camera_topics(types):
        msg = first.get(topic)
        if msg is None:
            notes.append(f"{topic} ({types[topic]}) has no messages; left unread")
            continue
        if not getattr(msg, "stamped", False):
            raise BadInputError(f"{topic}: its first message has no timestamp; hrcdata pairs colour and depth by it (set `timestamp` when logging)")
        frame_id = str(msg.header.frame_id).strip("/")
        frames.setdefault(frame_id, {}).setdefault(_role(types[topic], msg), []).append(topic)
    cameras = []
    for frame_id, roles in sorted(frames.items()):
        present = [t for role in ("color", "depth", "calibration") for t in roles.get(role, ())]
        listed = ", ".join(present)
        since = f" (from {min(stamp_ns(first[t].header) for t in present)} ns)"
        if frame_id in ros_frames:
            notes.append(f"camera {ros_frames[frame_id]!r}: read its ROS topics; {listed} (Foxglove, frame {frame_id!r}) left unread")
            continue
        if not frame_id and (roles.get("color") or roles.get("depth")):
            raise BadInputError(f"{listed} have an empty frame_id; Foxglove streams are paired by frame_id (pass the topics as CameraTopics)")
        for role in ("color", "depth", "calibration"):
            if len(roles.get(role, ())) > 1:
                raise BadInputError(
                    f"frame {frame_id!r} has {len(roles[role])} {role} topics ({', '.join(roles[role])}); pass the camera's topics as CameraTopics"
                )
        if not roles.get("color") and not roles.get("depth"):
            continue  # a calibration alone: no camera
        missing = [what for role, what in (
            ("color", f"colour image ({COMPRESSED_IMAGE}, {COMPRESSED_VIDEO} or an {RAW_IMAGE} in a colour encoding)"),
            ("depth", f"depth ({RAW_IMAGE} 16UC1 millimetres or 32FC1 metres)"),
            ("calibration", f"{CAMERA_CALIBRATION}"),
        ) if not roles.get(role)]
        if missing:
            raise BadInputError(
                f"frame {frame_id!r} has {listed}{since} but no {' and no '.join(missing)} with that frame_id; a camera's colour, "
                "depth (registered to colour) and calibration are paired by frame_id: log them with the same one, or pass the topics as CameraTopics"
            )
        topics = CameraTopics(camera_name(frame_id), roles["color"][0], roles["depth"][0], roles["calibration"][0])
        cameras.append(CameraStreams(topics, LAYOUT))
    return cameras, notes
