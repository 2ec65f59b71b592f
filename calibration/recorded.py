"""Hand-eye pose pairs from a calibration recording (`hrcdata record calibration`, or a
real rig's bag of the same kind).

Reads only what a real rig records: the camera topics and camera_info, /tf and
/tf_static, never /groundtruth.

- Set-up per camera, from /tf_static: a camera whose optical frame hangs from the
  base (through any static chain, e.g. world -> camera) is eye-to-hand; one that hangs
  from the gripper frame is eye-in-hand (`--setup` overrides).
- T_base_gripper from /tf at each image's stamp (the nearest /tf within the sync
  tolerance; /tf messages may carry a whole tree or single links: the latest transform
  of each link is kept).
- Still frames: those whose T_base_gripper equals the one of the /tf before it
  (STILL_POSITION_M, STILL_ANGLE_DEG); a run of them at one pose is a "station", and a
  moving frame ends it. Moving frames are never used (motion blur, and the image and
  /tf stamps of a real rig differ by a few ms).
- Per station and camera: the board is detected in each still frame
  (`cv2.aruco.CharucoDetector`); each corner seen in at least half of them is
  averaged; T_camera_target by solvePnP on the averaged corners with the camera_info K
  and D; a pose that reprojects worse than `max_reprojection_px` is rejected.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from hrcdata.calibration.charuco import BoardDetection, BoardDetector, CharucoTarget, estimate_board_pose
from hrcdata.calibration.handeye import HandEyeData, PosePair, check_setup, rotation_angle_deg
from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics
from hrcdata.recording.reader import Recording
from hrcdata.recording.streams import transform_between

# The gripper counts as still when it moved less than this since the /tf before.
STILL_POSITION_M = 5e-5
STILL_ANGLE_DEG = 0.003
DEFAULT_MAX_REPROJECTION_PX = 1.5


@dataclass(frozen=True)
class RecordedCamera:
    """What one camera of a calibration recording gives: its set-up, intrinsics (from
    camera_info) and pose pairs (None where too few; `note` says why)."""

    name: str
    setup: str
    intrinsics: CameraIntrinsics
    data: HandEyeData | None
    stations_seen: int
    rejected: int
    note: str | None = None


@dataclass(frozen=True)
class RecordedCalibration:
    source: str
    base_frame: str
    gripper_frame: str
    stations: int
    still_frames: int
    cameras: dict[str, RecordedCamera] = field(default_factory=dict)

    @property
    def usable(self) -> dict[str, RecordedCamera]:
        return {name: cam for name, cam in self.cameras.items() if cam.data is not None}


def _moved(T_a: np.ndarray, T_b: np.ndarray) -> bool:
    return bool(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) > STILL_POSITION_M
                or rotation_angle_deg(T_a[:3, :3].T @ T_b[:3, :3]) > STILL_ANGLE_DEG)


def gripper_track(recording: Recording, static, base_frame: str, gripper_frame: str) -> tuple[np.ndarray, list, list]:
    """(stamps [N], T_base_gripper per /tf message, station id per message or -1 while
    moving) over /tf (module docstring)."""
    latest = {tf.child: tf for tf in static}
    stamps, poses, stations = [], [], []
    station, previous = -1, None
    for message in recording.transforms():
        for tf in message.transforms:
            latest[tf.child] = tf
        T = transform_between(latest.values(), base_frame, gripper_frame)
        if T is None:
            continue
        if previous is None or _moved(previous, T):
            state = -1
        else:
            if not stations or stations[-1] == -1:
                station += 1
            state = station
        stamps.append(message.stamp_ns)
        poses.append(T)
        stations.append(state)
        previous = T
    if not stamps:
        raise BadInputError(f"{recording.path}: /tf never relates {base_frame!r} and {gripper_frame!r}; pass "
                            "--base-frame and --gripper-frame as the robot names them")
    return np.asarray(stamps, np.int64), poses, stations


def camera_setup(static, camera_frame: str, base_frame: str, gripper_frame: str, where: str) -> str:
    """eye-to-hand when /tf_static joins the camera to the base, eye-in-hand when to the gripper."""
    if transform_between(static, base_frame, camera_frame) is not None:
        return "eye-to-hand"
    if transform_between(static, gripper_frame, camera_frame) is not None:
        return "eye-in-hand"
    raise BadInputError(f"{where}: /tf_static joins {camera_frame!r} to neither {base_frame!r} nor {gripper_frame!r}; "
                        "pass --setup eye-to-hand or eye-in-hand")


def recording_setups(path: str | os.PathLike, base_frame: str = "panda_link0",
                     gripper_frame: str = "panda_hand") -> dict[str, str]:
    """camera -> set-up of each camera of a recording, from /tf_static (`camera_setup`)."""
    with Recording(Path(path)) as recording:
        static = recording.static_transforms()
        return {name: camera_setup(static, frame, base_frame, gripper_frame, f"{path}: camera {name!r}")
                for name, frame in recording.camera_frames.items()}


def _mean_corners(detections: list[BoardDetection]) -> BoardDetection | None:
    """Corners seen in at least half the detections, averaged."""
    if not detections:
        return None
    by_id: dict[int, list] = {}
    objects: dict[int, np.ndarray] = {}
    for d in detections:
        for i, uv, xyz in zip(d.ids, d.image_points, d.object_points):
            by_id.setdefault(int(i), []).append(uv)
            objects[int(i)] = xyz
    keep = sorted(i for i, seen in by_id.items() if 2 * len(seen) >= len(detections))
    if not keep:
        return None
    return BoardDetection(np.array(keep), np.array([np.mean(by_id[i], axis=0) for i in keep]),
                          np.array([objects[i] for i in keep]))


def hand_eye_data_from_recording(path: str | os.PathLike, target: CharucoTarget, *, base_frame: str = "panda_link0",
                                 gripper_frame: str = "panda_hand", cameras: tuple[str, ...] | None = None,
                                 setup: str | None = None, max_reprojection_px: float = DEFAULT_MAX_REPROJECTION_PX,
                                 on_frame: Callable[[], None] | None = None) -> RecordedCalibration:
    """Pose pairs per camera of a calibration recording (module docstring).

    cameras: which to use (default all); setup: force one set-up for all of them. A
    recording without still frames, or in which the board is never seen, raises
    BadInputError; cameras with too few or degenerate pairs come back with a note."""
    where = str(path)
    if setup is not None:
        check_setup(setup, where)
    with Recording(Path(path)) as recording:
        names = recording.camera_names
        if cameras:
            unknown = [c for c in cameras if c not in names]
            if unknown:
                raise BadInputError(f"{where}: no camera {', '.join(map(repr, unknown))} (it has {', '.join(names)})")
            names = tuple(cameras)
        static = recording.static_transforms()
        stamps, poses, station_of = gripper_track(recording, static, base_frame, gripper_frame)
        detector = BoardDetector(target)
        detections: dict[str, dict[int, list[BoardDetection]]] = {n: {} for n in names}
        frames_of_station: dict[int, int] = {}
        still_frames = 0
        frame_ids = recording.camera_frames
        setups = {name: setup or camera_setup(static, frame_ids[name], base_frame, gripper_frame,
                                              f"{where}: camera {name!r}") for name in names}
        for synced in recording.frames():
            if on_frame is not None:
                on_frame()
            k = int(np.argmin(np.abs(stamps - synced.stamp_ns)))
            if abs(int(stamps[k]) - synced.stamp_ns) > recording.sync_tolerance_ns or station_of[k] < 0:
                continue
            station = station_of[k]
            still_frames += 1
            frames_of_station[station] = frames_of_station.get(station, 0) + 1
            for name in names:
                found = detector.detect(synced.frames[name].color)
                if found is not None:
                    detections[name].setdefault(station, []).append(found)
        intrinsics = {n: recording.intrinsics[n] for n in names}
    if not still_frames:
        raise BadInputError(f"{where}: the gripper is never held still (no two /tf poses of {gripper_frame!r} alike "
                            "in a row); record each calibration pose for a few frames")
    board = f"{target.squares_x}x{target.squares_y} squares of {target.square_m * 100:g} cm, {target.dictionary}"
    if not any(detections.values()):
        raise BadInputError(f"{where}: the board ({board}) is seen in none of the {still_frames} still frames of "
                            f"{', '.join(names)}; check the --board-* options and that the cameras see it")
    # Station index -> T_base_gripper (any /tf of it: they are alike).
    station_pose = {}
    for T, s in zip(poses, station_of):
        if s >= 0:
            station_pose.setdefault(s, T)
    out = {}
    for name in names:
        cam_setup = setups[name]
        pairs, rejected = [], 0
        for station, found in sorted(detections[name].items()):
            corners = _mean_corners(found)
            pose = estimate_board_pose(corners, intrinsics[name]) if corners is not None else None
            if pose is None or pose.reprojection_rms_px > max_reprojection_px:
                rejected += 1
                continue
            pairs.append(PosePair(station_pose[station], pose.T_camera_target))
        data, note = None, None
        if not pairs:
            note = (f"all {rejected} board poses reproject worse than {max_reprojection_px:g} px" if rejected else
                    f"the board is seen in none of its {len(frames_of_station)} still poses")
        else:
            try:
                data = HandEyeData(cam_setup, tuple(pairs), source=f"{where}: camera {name!r}",
                                   target_size_m=target.size_m)
            except BadInputError as err:
                note = str(err).split(": ", 2)[-1]
        out[name] = RecordedCamera(name, cam_setup, intrinsics[name], data, len(pairs), rejected, note)
    return RecordedCalibration(where, base_frame, gripper_frame, len(frames_of_station), still_frames, out)


def true_camera_extrinsic(path: str | os.PathLike, camera: str) -> tuple[str, np.ndarray]:
    """For evaluation only (reads /groundtruth/cameras): ("T_base_camera" or
    "T_gripper_camera", the true 4x4) of a recorded calibration camera."""
    with Recording(Path(path)) as recording:
        for truth in recording.groundtruth(["cameras"]):
            entry = truth.data.get(camera)
            if entry is None:
                break
            if "T_gripper_camera" in entry:
                return "T_gripper_camera", np.asarray(entry["T_gripper_camera"], float)
            return "T_base_camera", np.asarray(entry["T_base_camera"], float)
    raise BadInputError(f"{path}: no ground truth of camera {camera!r} under /groundtruth/cameras")

