"""Where each camera is, in the robot base frame: from a calibration file (`hrcdata
calibrate`: a fixed camera's T_base_camera, or a wrist camera's T_gripper_camera
composed with the gripper's /tf at the image stamp) or from /tf_static; and which
frame is the base (the calibration's, the rig's, else the root of /tf).
"""

from __future__ import annotations

import os

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.frames import optical_frame
from hrcdata.geometry import CameraIntrinsics
from hrcdata.recording.tf_timeline import TfTimeline


class CameraPoses:
    """T_base_camera of every camera: from the calibration or /tf_static, with /tf for
    wrist cameras (the latest /tf at or before each image stamp)."""

    def __init__(self, recording, calibration, base_frame: str, static: tuple, timeline: "TfTimeline | None"):
        from hrcdata.recording.streams import transform_between

        self._between = transform_between
        self.recording = recording
        self.calibration = calibration
        self.base_frame = base_frame
        self.static = static
        self.timeline = timeline
        self._fixed: dict[str, np.ndarray] = {}

    def intrinsics(self, camera: str, seen: CameraIntrinsics) -> CameraIntrinsics:
        """The calibration's intrinsics where it has them (checked to be this camera's),
        else the recording's camera_info."""
        if self.calibration is None:
            return seen
        entry = self.calibration.camera(camera, seen)
        return entry.intrinsics or seen

    def T_base_camera(self, camera: str, frame_id: str, stamp_ns: int) -> np.ndarray:
        if camera in self._fixed:
            return self._fixed[camera]
        if self.calibration is not None:
            entry = self.calibration.camera(camera)
            if entry.setup == "eye-to-hand":
                self._fixed[camera] = entry.transform
                return entry.transform
            gripper = entry.gripper_frame or "panda_hand"
            if self.timeline is None:
                raise BadInputError(f"{self.recording.path}: camera {camera!r} is on the wrist but the recording has "
                                    "no /tf to place the gripper")
            return self.timeline.lookup(self.base_frame, gripper, stamp_ns) @ entry.transform
        optical = frame_id or optical_frame(camera)
        T = self._between(self.static, self.base_frame, optical)
        if T is None:
            raise BadInputError(f"{self.recording.path}: /tf_static does not place camera {camera!r} ({optical}) "
                                f"relative to {self.base_frame}; pass --calibration CALIB.yaml (hrcdata calibrate)")
        self._fixed[camera] = T
        return T


def base_frame_of(recording, calibration, timeline: "TfTimeline | None", static: tuple = (), rig_base: str | None = None) -> str:
    if calibration is not None:
        return calibration.base_frame
    if rig_base is not None:
        from hrcdata.rigs.resolve import check_frame

        known = {f for tf in static for f in (tf.parent, tf.child)} | (timeline.frames() if timeline else set())
        check_frame(rig_base, known, f"{recording.path}", "the rig's base_frame")
        return rig_base
    if timeline is not None:
        root = timeline.root()
        if root is not None:
            return root
    raise BadInputError(f"{recording.path}: cannot tell the robot's base frame (no /tf tree with one root); "
                        "pass --calibration CALIB.yaml, whose base_frame names it")


def read_calibration_arg(calibration):
    if calibration is None or not isinstance(calibration, (str, os.PathLike)):
        return calibration
    from hrcdata.calibration.files import read_calibration
    return read_calibration(calibration)


def T_from_base(static, frame: str, base_frame: str, missing: str) -> np.ndarray:
    """T_frame_base through /tf_static; the one-line error `missing` when no chain joins them."""
    from hrcdata.recording.streams import transform_between

    T = transform_between(static, frame, base_frame)
    if T is None:
        raise BadInputError(missing)
    return T
