"""The recording's transform tree as inspection reads it: static transforms once, the
latest dynamic ones as /tf goes by, lookups into the base frame.

The base frame is the one the 3D view is drawn in: the one the user names, else the
root of /tf (the robot base: hrcdata's cell publishes panda_link0 -> each link), else
the root of /tf_static.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.geometry import invert_transform
from hrcdata.recording.streams import frames_reached, transform_between
from hrcdata.types import Transform


def frame_name(name: str) -> str:
    return str(name).lstrip("/")  # ROS 1's tf accepted "/base_link" for "base_link"


class TransformTree:
    """/tf_static plus the latest /tf transform of each child frame."""

    def __init__(self, static: Iterable[Transform]):
        self._static = {frame_name(t.child): t for t in static}
        self._dynamic: dict[str, Transform] = {}

    def update(self, transforms: Iterable[Transform]) -> None:
        for t in transforms:
            self._dynamic[frame_name(t.child)] = t

    def dynamic_transforms(self) -> list[Transform]:
        """The latest /tf transform of each child, in the order the children first came."""
        return list(self._dynamic.values())

    @property
    def frames(self) -> set[str]:
        return {frame_name(n) for t in (*self._static.values(), *self._dynamic.values()) for n in (t.parent, t.child)}

    def _current(self, static_only: bool) -> list[Transform]:
        return list(self._static.values()) if static_only else list({**self._static, **self._dynamic}.values())

    def lookup(self, target: str, source: str, *, static_only: bool = False) -> np.ndarray | None:
        """T_target_source, or None where no chain of (static) transforms joins them."""
        return transform_between(self._current(static_only), target, source)

    def poses_in(self, base: str) -> dict[str, np.ndarray]:
        """frame -> T_base_frame of every frame joined to `base` now (one walk of the tree)."""
        return {frame: invert_transform(T) for frame, T in frames_reached(self._current(False), base).items()}


def tree_root(transforms: Sequence[Transform]) -> str | None:
    """The parent that is no child, of the most transforms (None for none)."""
    children = {frame_name(t.child) for t in transforms}
    roots = [frame_name(t.parent) for t in transforms if frame_name(t.parent) not in children]
    return max(set(roots), key=roots.count) if roots else None


def resolve_base_frame(requested: str | None, static: Sequence[Transform], first_tf: Sequence[Transform],
                       where: str, tracks_frame: tuple[str, str] | None = None) -> str | None:
    """The base frame (module docstring); None when the recording has no transforms.

    tracks_frame: (tracks file, the frame its points are in): the base frame, which
    must then be the one asked for, if any."""
    known = TransformTree(static)
    known.update(first_tf)
    listed = ", ".join(sorted(known.frames)) or "none"
    if tracks_frame is not None:
        path, frame = tracks_frame[0], frame_name(tracks_frame[1])
        if requested is not None and frame_name(requested) != frame:
            raise BadInputError(f"--base-frame {requested}: the points of {path} are in {frame!r}; leave --base-frame "
                                f"out or pass {frame}")
        if frame not in known.frames:
            raise BadInputError(f"{path}: its points are in frame {frame!r}, which is not in the /tf_static or /tf of "
                                f"{where} (frames: {listed}); are these tracks of another rig?")
        return frame
    if requested is not None:
        name = frame_name(requested)
        if name not in known.frames:
            raise BadInputError(f"{where}: frame {name!r} is not in its /tf_static or /tf (frames: {listed}); "
                                f"pass --base-frame with one of them")
        return name
    return tree_root(first_tf) or tree_root(static)


def chain_segments(transforms: Sequence[Transform]) -> list[tuple[str, str]]:
    """(from, to) frame pairs that draw the robot: parent to child in a tree; where a /tf
    lists every frame under one parent (the way hrcdata's cell publishes the arm, each
    link straight from the base), the frames are joined in the listed order, which is
    the arm's kinematic order, instead of drawing a star from the base."""
    parents = {frame_name(t.parent) for t in transforms}
    children = [frame_name(t.child) for t in transforms]
    if len(parents) == 1 and len(children) > 1:
        chain = [next(iter(parents)), *children]
        return list(zip(chain[:-1], chain[1:]))
    return [(frame_name(t.parent), frame_name(t.child)) for t in transforms]
