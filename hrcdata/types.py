"""Core data types shared by the simulator, the recorder and the readers.

Small frozen dataclasses that check their invariants on construction, so a malformed
frame fails where it is made, not three stages later.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hrcdata.geometry import CameraIntrinsics


@dataclass(frozen=True)
class CameraFrame:
    """One camera's RGB-D frame as the pipeline consumes it.

    color: uint8 [H, W, 3] RGB. depth_m: float32 [H, W] metres along the optical axis,
    NaN where the sensor gave no depth. frame_id: the optical frame (OpenCV convention).
    """

    camera: str
    stamp_ns: int
    color: np.ndarray
    depth_m: np.ndarray
    intrinsics: CameraIntrinsics
    frame_id: str = ""

    def __post_init__(self):
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.color.shape != (h, w, 3) or self.color.dtype != np.uint8:
            raise ValueError(f"{self.camera}: color must be uint8 [{h}, {w}, 3], got {self.color.dtype} {self.color.shape}")
        if self.depth_m.shape != (h, w):
            raise ValueError(f"{self.camera}: depth must be [{h}, {w}], got {self.depth_m.shape}")


@dataclass(frozen=True)
class SyncedFrames:
    """Frames of several cameras taken at (about) the same time."""

    stamp_ns: int
    frames: dict[str, CameraFrame]

    def __getitem__(self, camera: str) -> CameraFrame:
        return self.frames[camera]


@dataclass(frozen=True)
class RenderedCamera:
    """What the simulator hands the recorder for one camera at one tick.

    color: uint8 [H, W, 3] RGB; depth_mm: uint16 [H, W] millimetres, 0 = no depth
    (already degraded: quantised, noisy, with holes). T_world_camera: 4x4 pose of the
    OpenCV optical frame in the world (ground truth; published on /groundtruth only).
    """

    name: str
    color: np.ndarray
    depth_mm: np.ndarray
    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray

    def __post_init__(self):
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.color.shape != (h, w, 3) or self.color.dtype != np.uint8:
            raise ValueError(f"{self.name}: color must be uint8 [{h}, {w}, 3]")
        if self.depth_mm.shape != (h, w) or self.depth_mm.dtype != np.uint16:
            raise ValueError(f"{self.name}: depth_mm must be uint16 [{h}, {w}]")


@dataclass(frozen=True)
class Transform:
    """A named rigid transform as published on /tf or /tf_static."""

    parent: str
    child: str
    matrix: np.ndarray  # 4x4, maps child-frame points into the parent frame


@dataclass(frozen=True)
class SimTick:
    """Everything a simulated cell produces at one recording tick.

    cameras: rendered, degraded frames per camera name.
    tf: dynamic transforms for /tf (e.g. robot links); tf_static goes once per episode.
    joint_names / joint_positions / joint_velocities: the robot's /joint_states.
    groundtruth: JSON-serialisable dict published on /groundtruth/... topics (camera
    poses, object poses and classes, each agent's true local state and action).
    """

    stamp_ns: int
    cameras: dict[str, RenderedCamera]
    tf: tuple[Transform, ...] = ()
    joint_names: tuple[str, ...] = ()
    joint_positions: tuple[float, ...] = ()
    joint_velocities: tuple[float, ...] = ()
    groundtruth: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if self.stamp_ns < 0:
            raise ValueError(f"stamp_ns must be non-negative, got {self.stamp_ns}")
        if not (len(self.joint_names) == len(self.joint_positions)):
            raise ValueError("joint_names and joint_positions differ in length")
