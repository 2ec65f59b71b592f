"""Read RGB-D recordings from any bag a real rig produces, lazily.

`Recording(path)` opens an MCAP file, a rosbag2 directory (split, compressed) or a
ROS 1 bag (`sources`), finds the cameras from the topics (`discovery`: hrcdata's
layout, the RealSense ROS 1 / ROS 2 and Azure Kinect drivers', the librealsense SDK's,
or topics you pass as `CameraTopics`), and `Recording.frames()` yields `SyncedFrames`:
for every frame of a reference camera, each camera's colour frame and its depth in the
colour camera's pixels, paired by best match within the sync tolerance (`sync`).
Depth that the recorder did not register to colour is registered on read
(`registration`) with the depth->colour extrinsic from /tf_static or the SDK's
per-stream extrinsics; where that extrinsic is unknown the file is refused rather than
pixels paired that do not correspond. Messages stream in log-time order through small
buffers, so memory stays flat whatever the file's length.

Colour and depth recorded through image_transport's compressed transports
(`.../compressed` JPEG or PNG, `.../compressedDepth` PNG or RVL; the `compressed` module) are
found and decoded to the same frames as raw topics; raw wins where both exist. So are
Foxglove's own messages as its SDK writes them (`foxglove`: CompressedImage or
CompressedVideo colour, RawImage depth, CameraCalibration, paired by frame_id); a video
stream is decoded in order, from its first key frame.

Every corruption the containers, the schemas or the images reveal raises
`BadInputError` with one line naming the file and what to do (`integrity`).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.frames import GROUNDTRUTH_PREFIX, JOINT_STATES, TF, TF_STATIC, CameraTopics, groundtruth_topic
from hrcdata.geometry import CameraIntrinsics
from hrcdata.recording import foxglove, msgdefs
from hrcdata.recording.compressed import color_transport, decode_compressed_color, decode_compressed_depth_m, depth_transport
from hrcdata.recording.camera_streams import resolve_cameras
from hrcdata.recording.discovery import SDK_LAYOUT, CameraStreams
from hrcdata.recording.integrity import FrameDrops
from hrcdata.recording.images import (  # noqa: F401  (COLOR_/DEPTH_ENCODINGS: importable from here, as before)
    COLOR_ENCODINGS, DEPTH_ENCODINGS, MILLIMETRE, decode_color, decode_depth_m, distortion_model, intrinsics_from_camera_info,
    stamp_ns,
)
from hrcdata.recording.registration import DepthRegistration
from hrcdata.recording.sources import open_source
from hrcdata.recording.streams import (
    GroundTruth, JointStates, TimedTransforms, check_stream_types, parse_groundtruth, parse_joint_states, parse_transform,
    parse_transforms, transform_between,
)
from hrcdata.recording.sync import FramePairer, PairingStats, default_tolerance_ns, median_period_ns
from hrcdata.types import CameraFrame, SyncedFrames

__all__ = [
    "COLOR_ENCODINGS", "DEPTH_ENCODINGS", "GroundTruth", "JointStates", "Recording", "TimedTransforms", "decode_color",
    "decode_depth_m", "intrinsics_from_camera_info", "iter_synced_frames", "stamp_ns",
]

# Stamps per image stream read on opening to estimate its rate.
_PERIOD_SAMPLES = 8


class Recording:
    """A recording of RGB-D cameras and robot streams, read lazily.

    path: an MCAP file, a rosbag2 directory or a ROS 1 .bag file.
    cameras: topics of each camera; found from the topic names when None.
    sync_tolerance_ns: how far a frame may be from its partner's stamp to be paired
    with it; default half the period of the slowest image stream.
    recover: read what is provably intact of a corrupt MCAP file instead of refusing
    it, and drop the synchronised frames whose images do not decode (a corrupt JPEG,
    PNG, compressedDepth or video packet); what was dropped is listed in `dropped`.

    Opening reads the container's index and the first few messages of each camera; it
    checks that every camera has its topics with messages. After opening: `cameras`,
    `camera_names`, `intrinsics` (camera -> colour intrinsics from its first
    camera_info), `registrations` (camera -> DepthRegistration, for depth registered on
    read), `frame_period_ns` (the reference camera's), `sync_tolerance_ns`. After a
    `frames()` pass: `unmatched_frames` and `pairing` (PairingStats, the skews).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        cameras: Sequence[CameraTopics] | None = None,
        sync_tolerance_ns: int | None = None,
        *,
        tolerance_ns: int | None = None,
        recover: bool = False,
    ):
        sync_tolerance_ns = _tolerance_argument(sync_tolerance_ns, tolerance_ns)
        self.path = Path(path)
        if sync_tolerance_ns is not None and sync_tolerance_ns < 0:
            raise BadInputError(f"{self.path}: sync tolerance must be >= 0 ns, got {sync_tolerance_ns}")
        self._source = open_source(self.path, recover=recover)
        self._frame_drops = FrameDrops(recover)
        try:
            self._streams = self._resolve_cameras(cameras)
            self.cameras = tuple(s.topics for s in self._streams)
            self._scan_start()
            self.sync_tolerance_ns = int(sync_tolerance_ns) if sync_tolerance_ns is not None else default_tolerance_ns(list(self.stream_periods_ns.values()))
        except BaseException:
            self._source.close()
            raise
        self.unmatched_frames = 0
        self.pairing: PairingStats | None = None

    @property
    def tolerance_ns(self) -> int:
        """Deprecated name of `sync_tolerance_ns`."""
        return self.sync_tolerance_ns

    @property
    def dropped(self) -> list[str]:
        """What `recover=True` left out (empty for an intact file): the container's
        dropped chunks and the frames dropped for an image that does not decode."""
        return [*self._source.dropped, *self._frame_drops.lines]

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """The container's MCAP Metadata records, name -> {key: value} (the `hrcdata.rig`
        record hrcdata's cells write, `rosbag2`'s); empty for other containers."""
        return self._source.metadata

    @property
    def notes(self) -> list[str]:
        """Facts about a valid recording worth saying: the container's (`source.notes`)
        and the reader's (a raw topic read where a compressed one exists too)."""
        return [*self._source.notes, *self._notes]

    def _fail(self, what: str) -> BadInputError:
        return BadInputError(f"{self.path}: {what}")

    # -- opening
    def topic_types(self) -> dict[str, str]:
        """topic -> message type of every topic in the recording."""
        return {t: info.type for t, info in self._source.topics.items()}

    def message_count(self, topic: str) -> int | None:
        """Messages on `topic` the container declares (None when it declares none)."""
        info = self._source.topics.get(topic)
        return info.count if info else 0

    def _resolve_cameras(self, cameras: Sequence[CameraTopics] | None) -> list[CameraStreams]:
        resolved = resolve_cameras(self._source, self.topic_types(), cameras, self.message_count)
        if resolved.error is not None:
            raise self._fail(resolved.error)
        self._notes: list[str] = list(resolved.notes)
        self._compressed, self._foxglove = resolved.compressed, resolved.foxglove
        return resolved.streams

    @property
    def streams(self) -> tuple[CameraStreams, ...]:
        """Each camera's topics and how its depth relates to its colour."""
        return tuple(self._streams)

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(s.camera for s in self._streams)

    @property
    def camera_frames(self) -> dict[str, str]:
        """camera -> the frame_id of its first colour camera_info (its optical frame)."""
        return {s.camera: self._info_messages[s.topics.camera_info].header.frame_id for s in self._streams}

    def _scan_start(self) -> None:
        """First camera_infos, depth units and extrinsics, and each image stream's rate."""
        infos = {s.topics.camera_info: s for s in self._streams}
        depth_infos = {s.depth_info: s for s in self._streams if s.depth_info}
        extras = {t for s in self._streams for t in (*(s.extrinsics or ()), s.depth_units) if t}
        images = [t for s in self._streams for t in (s.topics.color, s.topics.depth)]
        samples = {t: min(_PERIOD_SAMPLES, self.message_count(t) or _PERIOD_SAMPLES) for t in images}
        self.intrinsics: dict[str, CameraIntrinsics] = {}
        self._info_messages: dict[str, Any] = {}
        extra_messages: dict[str, Any] = {}
        stamps: dict[str, list[int]] = {t: [] for t in images}
        self._formats: dict[str, str] = {}  # compressed image topic -> its first message's format
        wanted = [*infos, *depth_infos, *extras, *images]
        for topic, _, msg in self._source.messages(wanted, decode=wanted):
            if topic in infos or topic in depth_infos:
                if topic not in self._info_messages:
                    self._info_messages[topic] = msg
                    self._intrinsics_of(msg, topic)  # checked here, so a bad one fails on opening
            elif topic in extras:
                extra_messages.setdefault(topic, msg)
            elif len(stamps[topic]) < samples[topic]:
                stamps[topic].append(stamp_ns(msg.header))
                if topic in self._compressed or topic in self._foxglove:
                    self._formats.setdefault(topic, foxglove.format_of(msg))
            if (
                len(self._info_messages) == len(infos) + len(depth_infos)
                and extras <= set(extra_messages)
                and all(len(stamps[t]) >= samples[t] for t in images)
            ):
                break
        for s in self._streams:
            for topic in (s.topics.camera_info, s.depth_info):
                if topic and topic not in self._info_messages:
                    raise self._fail(f"camera {s.camera!r} has no camera_info message on {topic}")
            self.intrinsics[s.camera] = self._intrinsics_of(self._info_messages[s.topics.camera_info], s.topics.camera_info)
        self.stream_periods_ns = {t: median_period_ns(v) for t, v in stamps.items()}
        self.frame_period_ns = self.stream_periods_ns[self._streams[0].topics.color] or 0
        self._depth_units = {s.camera: self._depth_units_of(s, extra_messages) for s in self._streams}
        self.registrations: dict[str, DepthRegistration] = {}
        for s in self._streams:
            if not s.registered:
                self.registrations[s.camera] = self._registration(s, extra_messages)

    def _depth_units_of(self, stream: CameraStreams, extra_messages: dict) -> float:
        if not stream.depth_units or stream.depth_units not in extra_messages:
            return MILLIMETRE
        units = float(extra_messages[stream.depth_units].data)
        if not (np.isfinite(units) and 0 < units < 1):
            raise self._fail(f"{stream.depth_units}: depth units {units} m are impossible; the file is corrupt")
        return units

    def _registration(self, stream: CameraStreams, extra_messages: dict) -> DepthRegistration:
        color_msg = self._info_messages[stream.topics.camera_info]
        depth_msg = self._info_messages[stream.depth_info]
        color_frame, depth_frame = color_msg.header.frame_id, depth_msg.header.frame_id
        sdk = stream.layout == SDK_LAYOUT
        T = None
        if sdk and stream.extrinsics is not None:
            color_tf, depth_tf = stream.extrinsics
            if color_tf not in extra_messages or depth_tf not in extra_messages:
                raise self._fail(f"camera {stream.camera!r}: {color_tf} or {depth_tf} has no message; the depth->colour extrinsic is unknown")
            # librealsense: stream/tf/<r> maps points of reference stream r into the stream.
            T_color_ref = parse_transform(extra_messages[color_tf], color_tf)
            T_depth_ref = parse_transform(extra_messages[depth_tf], depth_tf)
            T = T_color_ref @ np.linalg.inv(T_depth_ref)
            source = f"{color_tf} and {depth_tf}"
        elif not sdk and color_frame and depth_frame:  # frames without names cannot be looked up
            T = transform_between(self.static_transforms(), color_frame, depth_frame)
            source = f"{TF_STATIC} {depth_frame} -> {color_frame}"
        if T is None:
            where = (
                f"{stream.topics.color.rsplit('/image/', 1)[0]}/tf/<r> and the depth stream's, for a shared reference r" if sdk
                else f"{TF_STATIC} between {depth_frame!r} and {color_frame!r}"
            )
            remedy = (
                "re-record with the RealSense Viewer or librealsense, which write them" if sdk
                else f"record with align_depth.enable:=true (RealSense), or record {TF_STATIC}"
            )
            raise self._fail(
                f"camera {stream.camera!r}: depth {stream.topics.depth} is not registered to colour and the file has no "
                f"depth->colour extrinsic ({where}); {remedy}"
            )
        try:
            return DepthRegistration(
                self._intrinsics_of(depth_msg, stream.depth_info), self.intrinsics[stream.camera], T,
                depth_model=distortion_model(depth_msg), color_model=distortion_model(color_msg), extrinsic_source=source,
            )
        except (ValueError, BadInputError) as err:
            raise self._fail(f"camera {stream.camera!r}: cannot register depth to colour ({err})") from None

    def _intrinsics_of(self, msg, topic: str) -> CameraIntrinsics:
        try:
            return intrinsics_from_camera_info(msg)
        except (ValueError, TypeError, AttributeError) as err:
            raise self._fail(f"{topic}: unusable camera_info ({err})") from None

    def transports(self, camera: str) -> tuple[str, str]:
        """How `camera`'s colour and depth were recorded: "raw", "compressed jpeg",
        "compressed png", "compressedDepth png", "compressedDepth rvl", or a Foxglove type
        with its codec or encoding ("foxglove.CompressedVideo h264", "foxglove.RawImage 16UC1")."""
        stream = next(s for s in self._streams if s.camera == camera)

        def transport(topic: str, compressed_transport) -> str:
            fmt = self._formats.get(topic, "")
            if topic in self._foxglove:
                return foxglove.transport(self._foxglove[topic], fmt)
            return compressed_transport(fmt) if topic in self._compressed else "raw"

        return transport(stream.topics.color, color_transport), transport(stream.topics.depth, depth_transport)

    def depth_registration(self, camera: str) -> str:
        """How `camera`'s depth reaches the colour pixels (for `record info`)."""
        registration = self.registrations.get(camera)
        if registration is None:
            return "registered to colour by the recorder"
        return f"registered to colour on read (extrinsic from {registration.extrinsic_source})"

    # -- frames
    def _camera_frame(self, stream: CameraStreams, intrinsics: CameraIntrinsics, color_msg, depth_msg) -> CameraFrame:
        cam, name = stream.topics, stream.camera
        stamp = stamp_ns(color_msg.header)
        color_where = f"{self.path}: {cam.color} at {stamp} ns"
        if cam.color in self._foxglove:
            color = foxglove.decode_color(color_msg, color_where)
        else:
            color = decode_compressed_color(color_msg, color_where) if cam.color in self._compressed else decode_color(color_msg, color_where)
        where = f"{self.path}: {cam.depth} at {stamp_ns(depth_msg.header)} ns"
        decode_depth = decode_compressed_depth_m if cam.depth in self._compressed else decode_depth_m
        depth = decode_depth(depth_msg, where, self._depth_units[name])
        size = (intrinsics.height, intrinsics.width)
        if color.shape[:2] != size:
            raise self._fail(f"{cam.color} is {color.shape[1]}x{color.shape[0]} but {cam.camera_info} says {size[1]}x{size[0]}")
        registration = self.registrations.get(name)
        if registration is not None:
            try:
                depth = registration.register(depth)
            except BadInputError as err:
                raise BadInputError(f"{where}: {err}") from None
        elif depth.shape != size:
            raise self._fail(
                f"{cam.depth} is {depth.shape[1]}x{depth.shape[0]}, colour is {size[1]}x{size[0]}: depth is not registered to colour; record aligned depth"
            )
        return CameraFrame(name, stamp, color, depth, intrinsics, color_msg.header.frame_id)

    def default_reference(self) -> str:
        """The camera every other is paired with: the first, unless another's colour
        stream is clearly slower (a 15 Hz Kinect beside a 30 Hz RealSense): pairing to
        the slowest leaves no frame of it unused."""
        periods = {s.camera: self.stream_periods_ns.get(s.topics.color) or 0 for s in self._streams}
        first = self._streams[0].camera
        slowest = max(periods, key=lambda name: periods[name])
        return slowest if periods[slowest] > 1.5 * periods[first] else first

    def new_pairer(self, reference: str | None = None, sync_tolerance_ns: int | None = None) -> FramePairer:
        """A FramePairer for this recording's cameras (see `synchronise`)."""
        names = self.camera_names
        ref = reference or self.default_reference()
        if ref not in names:
            raise self._fail(f"no camera {ref!r} (cameras: {', '.join(names)})")
        tol = self.sync_tolerance_ns if sync_tolerance_ns is None else int(sync_tolerance_ns)
        if tol < 0:
            raise self._fail(f"sync tolerance must be >= 0 ns, got {tol}")
        return FramePairer([(s.camera, s.topics.color, s.topics.depth) for s in self._streams], ref, tol)

    def frame_topics(self) -> list[str]:
        """The image and camera_info topics `frames()` reads."""
        return [t for s in self._streams for t in (s.topics.color, s.topics.depth, s.topics.camera_info, s.depth_info) if t]

    def synchronise(self, messages: Iterable[tuple[str, int, Any]], pairer: FramePairer) -> Iterator[SyncedFrames]:
        """SyncedFrames of a stream of decoded messages (other topics pass by unused)."""
        by_stream = {s.camera: s for s in self._streams}
        infos = {s.topics.camera_info: s.camera for s in self._streams}
        depth_infos = {s.depth_info: s for s in self._streams if s.depth_info}
        images = {t for s in self._streams for t in (s.topics.color, s.topics.depth)}
        intrinsics = dict(self.intrinsics)
        # Video frames decode in stream order, so on arrival, not when paired.
        videos = foxglove.VideoStreams(self.path, {t: s.camera for s in self._streams for t in (s.topics.color,) if self._foxglove.get(t) == foxglove.COMPRESSED_VIDEO})

        def synced(stamp: int, pairs: dict) -> SyncedFrames | None:  # None: dropped (recover)
            return self._frame_drops.attempt(stamp, lambda: SyncedFrames(
                stamp, {n: self._camera_frame(by_stream[n], intrinsics[n], c, d) for n, (c, d) in pairs.items()}))

        for topic, _, msg in messages:
            if topic in videos:
                decoded = self._frame_drops.attempt(stamp_ns(msg.header), lambda: videos.decode(topic, msg))
                if decoded is None:
                    continue  # a delta frame before the stream's first key frame, or a bad packet dropped
                msg = decoded
            if topic in images:
                for stamp, pairs in pairer.add(topic, stamp_ns(msg.header), msg):
                    if (frame := synced(stamp, pairs)) is not None:
                        yield frame
            elif topic in infos:
                intrinsics[infos[topic]] = self._intrinsics_of(msg, topic)
            elif topic in depth_infos:
                self._update_registration(depth_infos[topic], msg)
        for stamp, pairs in pairer.finish():
            if (frame := synced(stamp, pairs)) is not None:
                yield frame
        videos.finish()
        self._notes += [note for note in videos.notes if note not in self._notes]
        self.pairing = pairer.stats
        self.unmatched_frames = pairer.stats.unmatched_frames
        if pairer.stats.reference_frames and not pairer.stats.paired_frames:
            closest = pairer.stats.closest_miss
            raise self._fail(
                f"none of the {pairer.stats.reference_frames} frames of camera {pairer.reference!r} pairs with a frame of every camera "
                f"within the sync tolerance of {pairer.tolerance_ns / 1e6:g} ms"
                + (f" (the smallest skew found: {closest})" if closest else "")
                + "; pass a larger one (record info --sync-tolerance-ms, Recording(sync_tolerance_ns=...))"
            )

    def _update_registration(self, stream: CameraStreams, msg) -> None:
        current = self.registrations.get(stream.camera)
        depth_k = self._intrinsics_of(msg, stream.depth_info)
        if current is not None and current.depth != depth_k:
            self.registrations[stream.camera] = DepthRegistration(
                depth_k, current.color, current.T_color_depth, current.depth_model, current.color_model, current.extrinsic_source
            )

    def frames(
        self, reference: str | None = None, sync_tolerance_ns: int | None = None, *, tolerance_ns: int | None = None
    ) -> Iterator[SyncedFrames]:
        """Synchronised frames of all cameras, one per frame of the `reference` camera
        (default: `default_reference()`).

        A reference frame is skipped (and counted in `unmatched_frames`) when some
        camera has no colour or depth frame paired with it. If frames exist but none
        pairs, BadInputError says so with the smallest skew found."""
        pairer = self.new_pairer(reference, _tolerance_argument(sync_tolerance_ns, tolerance_ns))
        topics = self.frame_topics()
        yield from self.synchronise(self._source.messages(topics, decode=topics), pairer)

    # -- other streams
    def _read(self, topics: list[str], type_name: str) -> Iterator[tuple[str, int, Any]]:
        present = [t for t in topics if t in self._source.topics]
        check_stream_types(self._source.topics, present, type_name, str(self.path))
        return self._source.messages(present, decode=present)

    def transforms(self, static: bool = False) -> Iterator[TimedTransforms]:
        """/tf messages (or /tf_static with static=True), in log-time order."""
        topic = TF_STATIC if static else TF
        for _, log_time, msg in self._read([topic], msgdefs.TF_MESSAGE):
            yield parse_transforms(msg, log_time, f"{self.path}: {topic}")

    def static_transforms(self):
        """All static transforms; for a child published twice, the later one wins."""
        by_child = {}
        for message in self.transforms(static=True):
            for tf in message.transforms:
                by_child[tf.child] = tf
        return tuple(by_child.values())

    def joint_states(self, topic: str = JOINT_STATES) -> Iterator[JointStates]:
        for _, log_time, msg in self._read([topic], msgdefs.JOINT_STATE):
            yield parse_joint_states(msg, f"{self.path}: {topic} at log time {log_time} ns", log_time)

    def groundtruth_keys(self) -> tuple[str, ...]:
        prefix = GROUNDTRUTH_PREFIX
        return tuple(sorted(t[len(prefix):] for t in self._source.topics if t.startswith(prefix)))

    def groundtruth(self, keys: Iterable[str] | None = None) -> Iterator[GroundTruth]:
        """/groundtruth/<key> messages (JSON parsed), in log-time order."""
        keys = self.groundtruth_keys() if keys is None else tuple(keys)
        for topic, log_time, msg in self._read([groundtruth_topic(k) for k in keys], msgdefs.STRING):
            yield parse_groundtruth(topic, log_time, msg, str(self.path))

    # -- lifetime
    @property
    def source(self):
        """The container (`sources.Source`): files, storage, compression, topics."""
        return self._source

    def close(self) -> None:
        self._source.close()

    def __enter__(self) -> "Recording":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _tolerance_argument(sync_tolerance_ns: int | None, tolerance_ns: int | None) -> int | None:
    if tolerance_ns is not None:
        warnings.warn("tolerance_ns is deprecated; use sync_tolerance_ns", DeprecationWarning, stacklevel=3)
        if sync_tolerance_ns is None:
            return tolerance_ns
    return sync_tolerance_ns


def iter_synced_frames(
    path: str | os.PathLike,
    cameras: Sequence[CameraTopics] | None = None,
    sync_tolerance_ns: int | None = None,
    *,
    tolerance_ns: int | None = None,
) -> Iterator[SyncedFrames]:
    """Synchronised frames of a recording, opened and closed around the iteration."""
    with Recording(path, cameras=cameras, sync_tolerance_ns=_tolerance_argument(sync_tolerance_ns, tolerance_ns)) as recording:
        yield from recording.frames()

