"""A recording logged to rerun in one pass over its messages.

For every synchronised frame (`Recording.synchronise`; `every`/`max_frames` thin it):
each camera's colour image and depth (metres, NaN = no depth) under its `Pinhole`
(the recording's intrinsics; rerun's pinhole has no distortion, so the image of a
distorted camera sits a little off its frustum) and its pose as a `Transform3D` in the
base frame (static where /tf_static gives it, per frame where the chain runs through
/tf), the point cloud of its depth in the base frame (a pixel grid thinned to at most
`cloud_points`, undistorted, coloured), the robot's /tf frames as they stand at the
frame, the ground-truth onions, and the tracks' boxes and localised points. Each
agent's true state and action (/groundtruth/agents) is logged as text at each decision.

/tf and /groundtruth messages are read in the same pass as the images and applied as
the frames reach their stamps, so memory stays flat whatever the recording's length.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np
import rerun as rr

from hrcdata.errors import BadInputError
from hrcdata.frames import TF, WORLD_FRAME, groundtruth_topic
from hrcdata.geometry import CameraIntrinsics, transform_points
from hrcdata.recording import Recording, msgdefs
from hrcdata.recording.streams import check_stream_types, parse_groundtruth, parse_transforms
from hrcdata.types import CameraFrame, SyncedFrames
from hrcdata.datasets.inspection import layout
from hrcdata.datasets.inspection.tracks import Tracks, log_tracks_frame
from hrcdata.datasets.inspection.transforms import TransformTree, chain_segments, frame_name

GROUNDTRUTH_KEYS = ("agents", "objects")
_AXIS_LENGTH_M = 0.05
_AXIS_COLOURS = np.array([(230, 40, 40), (40, 200, 40), (40, 80, 230)], dtype=np.uint8)


@dataclass(frozen=True)
class FrameOptions:
    """How much of a recording to log: every `every`-th synchronised frame, at most
    `max_frames` of them; point clouds of at most `cloud_points` points per camera
    frame (0: none); colour as JPEG of `jpeg_quality` (0: the raw pixels)."""

    every: int = 1
    max_frames: int | None = None
    cloud_points: int = 5000
    jpeg_quality: int = 95

    def __post_init__(self):
        if self.every < 1:
            raise BadInputError(f"--every must be >= 1, got {self.every}")
        if self.max_frames is not None and self.max_frames < 1:
            raise BadInputError(f"--max-frames must be >= 1, got {self.max_frames}")
        if self.cloud_points < 0:
            raise BadInputError(f"--cloud-points must be >= 0, got {self.cloud_points}")
        if not 0 <= self.jpeg_quality <= 100:
            raise BadInputError(f"--jpeg-quality must be in [0, 100] (0: raw pixels), got {self.jpeg_quality}")


@dataclass
class RecordingCounts:
    """What was logged (for the summary line and the tests)."""

    frames_seen: int = 0
    frames_logged: int = 0
    images: dict[str, int] = field(default_factory=dict)
    cloud_points: int = 0
    boxes: int = 0
    robot_frames: int = 0
    truth_entries: dict[str, int] = field(default_factory=dict)
    first_stamp_ns: int | None = None
    last_stamp_ns: int | None = None
    stopped_early: bool = False


def camera_frame_ids(recording: Recording) -> dict[str, str]:
    """camera -> the frame_id of its first camera_info (its optical frame)."""
    wanted = {s.topics.camera_info: s.camera for s in recording.streams}
    found: dict[str, str] = {}
    for topic, _, msg in recording.source.messages(list(wanted), decode=list(wanted)):
        found.setdefault(wanted[topic], msg.header.frame_id)
        if len(found) == len(wanted):
            break
    return found


def read_agent_truth(recording: Recording) -> dict[tuple[str, int], int]:
    """(agent, stamp) -> true state index, from /groundtruth/agents (empty without)."""
    if "agents" not in recording.groundtruth_keys():
        return {}
    return {(agent, gt.stamp_ns): int(entry["state_index"]) for gt in recording.groundtruth(["agents"])
            for agent, entry in gt.data.items() if isinstance(entry, dict) and "state_index" in entry}


def _timestamp(stream: rr.RecordingStream, stamp_ns: int) -> None:
    stream.set_time(layout.TIMELINE, timestamp=np.datetime64(int(stamp_ns), "ns"))


def _transform3d(T: np.ndarray) -> rr.Transform3D:
    # Transform3D is transactional (rerun >= 0.28): every field is logged every time.
    return rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3], scale=1.0)


class RecordingView:
    """Logs one recording (module docstring) into a rerun stream."""

    def __init__(self, recording: Recording, base_frame: str | None, classes: layout.ClassTable,
                 options: FrameOptions, tracks: Tracks | None = None, notes: list[str] | None = None):
        self.recording = recording
        self.base_frame = base_frame
        self.classes = classes
        self.options = options
        self.tracks = tracks
        self.notes = notes if notes is not None else []
        self.tree = TransformTree(recording.static_transforms())
        self.frame_ids = camera_frame_ids(recording)
        self.static_poses = {c: self._pose(c, static_only=True) for c in recording.camera_names}
        self.groundtruth_keys = [k for k in GROUNDTRUTH_KEYS if k in recording.groundtruth_keys()]
        self.agents = self._agents() if "agents" in self.groundtruth_keys else ()
        self._pinholes: dict[str, CameraIntrinsics] = {}
        self._objects: list | None = None
        self._truth: dict[str, tuple] = {}
        self._unplaced: set[str] = set()

    def _where(self) -> str:
        return str(self.recording.path)

    def _agents(self) -> tuple[str, ...]:
        first = next(iter(self.recording.groundtruth(["agents"])), None)
        return tuple(a for a, entry in (first.data.items() if first and isinstance(first.data, dict) else ())
                     if isinstance(entry, dict))

    def _pose(self, camera: str, static_only: bool = False) -> np.ndarray | None:
        frame = self.frame_ids.get(camera)
        if not frame or self.base_frame is None:
            return None
        return self.tree.lookup(self.base_frame, frame, static_only=static_only)

    # -- static parts
    def log_static(self, stream: rr.RecordingStream) -> None:
        stream.log(layout.BASE, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for camera, T in self.static_poses.items():
            if T is not None:
                stream.log(layout.CameraPaths.of(camera).root, _transform3d(T), static=True)

    # -- the pass
    def log(self, stream: rr.RecordingStream, on_frame: Callable[[int], None] | None = None) -> RecordingCounts:
        counts = RecordingCounts(images={c: 0 for c in self.recording.camera_names},
                                 truth_entries={a: 0 for a in self.agents})
        pending: deque = deque()
        seen_frames: set[tuple[str, int]] = set()
        recording = self.recording
        topics = recording.frame_topics()
        side = self._side_topics()
        messages = recording.source.messages([*topics, *side], decode=[*topics, *side])
        frames = recording.synchronise(self._tee(messages, side, pending), recording.new_pairer())
        try:
            for synced in frames:
                counts.frames_seen += 1
                self._apply_pending(stream, pending, synced.stamp_ns, counts)
                seen_frames.update((name, f.stamp_ns) for name, f in synced.frames.items())
                if (counts.frames_seen - 1) % self.options.every:
                    continue
                self._log_frame(stream, synced, counts)
                if on_frame is not None:
                    on_frame(counts.frames_logged)
                if self.options.max_frames is not None and counts.frames_logged >= self.options.max_frames:
                    counts.stopped_early = True
                    break
        finally:
            frames.close()
        if not counts.stopped_early:
            self._apply_pending(stream, pending, None, counts)
        self._check_track_stamps(seen_frames, counts)
        return counts

    def _side_topics(self) -> list[str]:
        declared = self.recording.source.topics
        side = []
        if TF in declared:
            check_stream_types(declared, [TF], msgdefs.TF_MESSAGE, self._where())
            side.append(TF)
        gt = [groundtruth_topic(k) for k in self.groundtruth_keys]
        check_stream_types(declared, gt, msgdefs.STRING, self._where())
        return side + gt

    def _tee(self, messages, side: list[str], pending: deque):
        """The image messages for the pairer; /tf and /groundtruth parsed into `pending`."""
        side_topics = set(side)
        for topic, log_time, msg in messages:
            if topic not in side_topics:
                yield topic, log_time, msg
            elif topic == TF:
                parsed = parse_transforms(msg, log_time, f"{self._where()}: {TF}")
                pending.append((parsed.stamp_ns, "tf", parsed.transforms))
            else:
                truth = parse_groundtruth(topic, log_time, msg, self._where())
                pending.append((truth.stamp_ns, truth.key, truth.data))

    def _apply_pending(self, stream, pending: deque, up_to: int | None, counts: RecordingCounts) -> None:
        """Apply the /tf and /groundtruth messages stamped at or before `up_to` (all: None)."""
        keep = deque()
        while pending:
            stamp, kind, data = item = pending.popleft()
            if up_to is not None and stamp > up_to:
                keep.append(item)
            elif kind == "tf":
                self.tree.update(data)
            elif kind == "objects":
                self._objects = data if isinstance(data, list) else None
            elif kind == "agents" and isinstance(data, dict):
                self._log_truth(stream, stamp, data, counts)
        pending.extend(keep)

    def _log_truth(self, stream, stamp: int, agents: dict, counts: RecordingCounts) -> None:
        """One text line per agent and true MDP step: each time a decision starts (its
        `decision_id` changes) or, without ids, the true state or action changes."""
        for agent in self.agents:
            entry = agents.get(agent)
            if not isinstance(entry, dict):
                continue
            key = (entry.get("decision_id"), entry.get("state_index"), entry.get("action"))
            if self._truth.get(agent) == key:
                continue
            self._truth[agent] = key
            state = entry.get("state")
            names = ", ".join(f"{k}={v}" for k, v in state.items()) if isinstance(state, dict) else str(state)
            decision = f" (decision {key[0]})" if key[0] is not None else ""
            _timestamp(stream, stamp)
            stream.log(layout.AgentPaths.of(agent).truth,
                       rr.TextLog(f"true ({names}) {entry.get('action')}{decision}", level="INFO"))
            counts.truth_entries[agent] += 1

    # -- one frame
    def _log_frame(self, stream, synced: SyncedFrames, counts: RecordingCounts) -> None:
        counts.frames_logged += 1
        counts.first_stamp_ns = synced.stamp_ns if counts.first_stamp_ns is None else counts.first_stamp_ns
        counts.last_stamp_ns = synced.stamp_ns
        for name, frame in synced.frames.items():
            _timestamp(stream, frame.stamp_ns)
            self._log_camera(stream, name, frame, counts)
        _timestamp(stream, synced.stamp_ns)
        self._log_robot(stream, counts)
        self._log_onions(stream)
        if self.classes.changed:  # a class first seen in this frame
            self.classes.log(stream)

    def _log_camera(self, stream, name: str, frame: CameraFrame, counts: RecordingCounts) -> None:
        K = frame.intrinsics
        if self._pinholes.get(name) != K:
            self._pinholes[name] = K
            stream.log(layout.CameraPaths.of(name).image, rr.Pinhole(image_from_camera=K.K, resolution=[K.width, K.height],
                                                             camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1))
        stream.log(layout.CameraPaths.of(name).image, self._colour(frame.color))
        stream.log(layout.CameraPaths.of(name).depth, rr.DepthImage(frame.depth_m, meter=1.0))
        counts.images[name] += 1
        T = self.static_poses.get(name)
        if T is None:
            T = self._pose(name)
            if T is not None:
                stream.log(layout.CameraPaths.of(name).root, _transform3d(T))
            elif (name if self.base_frame else "") not in self._unplaced:
                self._unplaced.add(name if self.base_frame else "")
                self.notes.append(
                    f"{self._where()} has no /tf_static or /tf: images are logged without 3D poses or point clouds"
                    if self.base_frame is None else
                    f"camera {name!r}: its frame {self.frame_ids.get(name) or '(unnamed)'!r} is not joined to the base "
                    f"frame {self.base_frame!r} by /tf_static or /tf; its images are logged without a 3D pose or point cloud")
        if T is not None and self.options.cloud_points:
            counts.cloud_points += self._log_cloud(stream, name, frame, T)
        if self.tracks is not None and name in self.tracks.cameras:
            counts.boxes += log_tracks_frame(stream, name, self.tracks.rows_at(name, frame.stamp_ns), self.classes)

    def _colour(self, rgb: np.ndarray):
        if not self.options.jpeg_quality:
            return rr.Image(rgb, color_model="RGB")
        ok, jpeg = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, self.options.jpeg_quality])
        if not ok:
            raise RuntimeError("OpenCV could not encode a JPEG")
        return rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg")

    def _log_cloud(self, stream, name: str, frame: CameraFrame, T_base_camera: np.ndarray) -> int:
        """The depth of every stride-th pixel, in the base frame, in the pixel's colour;
        the points as wide as the patch of pixels one stands for at the median depth."""
        K = frame.intrinsics
        stride = max(1, math.ceil(math.sqrt(K.width * K.height / self.options.cloud_points)))
        v, u = np.mgrid[stride // 2:K.height:stride, stride // 2:K.width:stride]
        depth = frame.depth_m[v, u]
        valid = np.isfinite(depth) & (depth > 0)
        u, v, depth = u[valid], v[valid], depth[valid]
        points = transform_points(T_base_camera, K.deproject(u, v, depth))
        radius = 0.5 * stride / K.fx * float(np.median(depth)) if len(depth) else 0.0
        stream.log(layout.CameraPaths.of(name).cloud, rr.Points3D(points, colors=frame.color[v, u], radii=radius))
        return int(len(points))

    def _log_robot(self, stream, counts: RecordingCounts) -> None:
        links = self.tree.dynamic_transforms() if self.base_frame else []
        if not links:
            return
        poses = self.tree.poses_in(self.base_frame)
        names = [n for n in dict.fromkeys(frame_name(t.child) for t in links) if n in poses and n != self.base_frame]
        if not names:
            return
        origins = np.array([poses[n][:3, 3] for n in names])
        stream.log(layout.ROBOT_LINKS,
                   rr.Points3D(origins, radii=0.012, labels=names, show_labels=False, colors=(255, 200, 0)))
        chain = [[poses[a][:3, 3], poses[b][:3, 3]] for a, b in chain_segments(links) if a in poses and b in poses]
        stream.log(layout.ROBOT_CHAIN, rr.LineStrips3D(chain, radii=0.006, colors=(255, 170, 0)))
        vectors = np.concatenate([poses[n][:3, :3].T * _AXIS_LENGTH_M for n in names])
        stream.log(layout.ROBOT_AXES, rr.Arrows3D(origins=np.repeat(origins, 3, axis=0), vectors=vectors,
                                                  colors=np.tile(_AXIS_COLOURS, (len(names), 1))))
        counts.robot_frames += 1

    def _log_onions(self, stream) -> None:
        if not self._objects or self.base_frame is None:
            return
        T_base_world = self.tree.lookup(self.base_frame, WORLD_FRAME)
        if T_base_world is None:
            if "objects" not in self._unplaced:
                self._unplaced.add("objects")
                self.notes.append(f"ground-truth objects are in {WORLD_FRAME!r}, which /tf_static does not join to "
                                  f"{self.base_frame!r}; they are not drawn")
            return
        objects = [o for o in self._objects if isinstance(o, dict) and "position" in o]
        if not objects:
            return
        positions = transform_points(T_base_world, np.array([o["position"] for o in objects], dtype=float))
        labels = [layout.groundtruth_label(o) for o in objects]
        stream.log(layout.ONIONS, rr.Points3D(positions, radii=0.02, class_ids=[self.classes.id_of(k) for k in labels],
                                              labels=[f"{o.get('id', '')} {o.get('status', '')}".strip() for o in objects]))

    def _check_track_stamps(self, seen: set[tuple[str, int]], counts: RecordingCounts) -> None:
        """Every track row within the frames read must be at a frame of its camera."""
        if self.tracks is None or counts.last_stamp_ns is None:
            return
        rows = self.tracks.rows
        read_up_to = max(stamp for _, stamp in seen) if seen else counts.last_stamp_ns
        within = rows[rows["stamp_ns"] <= read_up_to]
        stray = [(c, s) for c, s in zip(within["camera"], within["stamp_ns"]) if (c, int(s)) not in seen]
        if stray:
            camera, stamp = stray[0]
            raise BadInputError(f"{self.tracks.path}: {len(stray)} of {len(within)} detections are at no frame of their "
                                f"camera in {self.recording.path} (the first: camera {camera!r} at {stamp} ns); "
                                f"are these tracks of another recording?")
