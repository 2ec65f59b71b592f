"""The robot and ground-truth streams of a recording: /tf, /tf_static, /joint_states,
/groundtruth/<key>, parsed and checked (a transform with a zero quaternion or a
non-finite value is corrupt, not a pose)."""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.frames import GROUNDTRUTH_PREFIX
from hrcdata.geometry import invert_transform, transform_from_pose
from hrcdata.recording.images import stamp_ns
from hrcdata.types import Transform


@dataclass(frozen=True)
class TimedTransforms:
    """One /tf or /tf_static message: transforms sharing a stamp."""

    stamp_ns: int
    transforms: tuple[Transform, ...]


@dataclass(frozen=True)
class JointStates:
    stamp_ns: int                 # the header's
    names: tuple[str, ...]
    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    efforts: tuple[float, ...]
    log_time_ns: int | None = None  # when the recorder logged it (None: not read from a file)

    def __post_init__(self):
        if len(self.positions) not in (0, len(self.names)):
            raise ValueError("joint positions and names differ in length")


@dataclass(frozen=True)
class GroundTruth:
    """One /groundtruth/<key> message, its JSON parsed."""

    stamp_ns: int
    key: str
    data: Any


def check_stream_types(declared: dict, topics: Iterable[str], type_name: str, where: str) -> None:
    """Each of `topics` must carry `type_name` (a /tf of another type is no /tf)."""
    for topic in topics:
        got = declared[topic].type
        if got != type_name:
            raise BadInputError(f"{where}: {topic} is {got or 'schemaless'}, expected {type_name}; the file is corrupt or foreign")


def parse_transform(transform, where: str) -> np.ndarray:
    """4x4 matrix of a geometry_msgs/Transform, or BadInputError if it is no pose."""
    tr, q = transform.translation, transform.rotation
    position = np.array([tr.x, tr.y, tr.z], dtype=float)
    quaternion = np.array([q.x, q.y, q.z, q.w], dtype=float)
    with np.errstate(all="ignore"):  # a corrupt 1e300 must give our one line, not numpy's warning
        norm = float(np.linalg.norm(quaternion)) if np.isfinite(quaternion).all() else 0.0
    if not np.isfinite(position).all() or not 0.5 < norm < 2.0:
        raise BadInputError(f"{where}: a transform with translation {position.tolist()} and rotation {quaternion.tolist()} is no rigid pose; the data is corrupt")
    return transform_from_pose(position, quaternion)


def parse_transforms(msg, log_time: int, where: str) -> TimedTransforms:
    """A tf2_msgs/TFMessage; its stamp is the first transform's (the log time if empty)."""
    out = []
    for t in msg.transforms:
        out.append(Transform(t.header.frame_id, t.child_frame_id, parse_transform(t.transform, f"{where} ({t.child_frame_id})")))
    return TimedTransforms(stamp_ns(msg.transforms[0].header) if msg.transforms else log_time, tuple(out))


def _floats(values) -> tuple[float, ...]:
    return tuple(float(x) for x in values)


def parse_joint_states(msg, where: str, log_time_ns: int | None = None) -> JointStates:
    try:
        return JointStates(stamp_ns(msg.header), tuple(msg.name), _floats(msg.position), _floats(msg.velocity),
                           _floats(msg.effort), log_time_ns)
    except ValueError as err:
        raise BadInputError(f"{where}: {err}; the message is corrupt") from None


def parse_groundtruth(topic: str, log_time: int, msg, where: str) -> GroundTruth:
    try:
        data = json.loads(msg.data)
    except json.JSONDecodeError as err:
        raise BadInputError(f"{where}: {topic} at {log_time} ns is not JSON ({err.msg})") from None
    return GroundTruth(log_time, topic[len(GROUNDTRUTH_PREFIX):], data)


def _frame(name: str) -> str:
    return name.lstrip("/")  # ROS 1's tf accepted "/base_link" for "base_link"


def transform_between(transforms: Iterable[Transform], target: str, source: str) -> np.ndarray | None:
    """T_target_source through a tree of transforms (each maps child into parent),
    or None when no chain joins the two frames."""
    target, source = _frame(target), _frame(source)
    if target == source:
        return np.eye(4)
    return frames_reached(transforms, source).get(target)


def frames_reached(transforms: Iterable[Transform], source: str) -> dict[str, np.ndarray]:
    """frame -> T_frame_source for every frame a chain of transforms joins to `source`
    (itself included), in one breadth-first walk of the tree."""
    source = _frame(source)
    edges: dict[str, list[tuple[str, np.ndarray]]] = {}
    for tf in transforms:
        parent, child = _frame(tf.parent), _frame(tf.child)
        edges.setdefault(parent, []).append((child, tf.matrix))  # T_parent_child: child -> parent
        edges.setdefault(child, []).append((parent, invert_transform(tf.matrix)))
    reached = {source: np.eye(4)}
    queue = deque([source])
    while queue:
        frame = queue.popleft()
        for other, T_frame_other in edges.get(frame, ()):
            if other not in reached:
                # T_other_source = T_other_frame · T_frame_source
                reached[other] = invert_transform(T_frame_other) @ reached[frame]
                queue.append(other)
    return reached
