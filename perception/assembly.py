"""What an assembly cell's recording shows, frame by frame (`AssemblyFrame`): where each
tagged part is, whether the completion tag shows, where the robot's hand is and whether
its gripper is closed, and where the human's glove is.

One pass over a recording, for a task (`TaskSpec`) and a rig (`RigSpec`), importing
neither the simulator nor a task's module:
- parts: in every camera of the rig, the AprilTags (`perception.apriltags`: the
  recording's tag layout, its `hrcdata.tags` record) and a pose per part from all of its
  visible tags, into the base frame through /tf_static (or a calibration); a part seen
  by several cameras gets the pose of the camera that fits it on the most tag corners
  (a lone small tag's pose is least sure along the line of sight: the depth refinement
  takes that out, so it stays on: at 320x240, 2.6 % of part positions off by more than
  5 cm with it, 24 % without);
- the completion tag: its id detected in any camera (the thesis's rig signalled a
  finished step with a tag just outside the workspace, 7.3.2; the simulated cell's 6 cm
  tag is not found at 320x240);
- not the call lamp: in the simulated cell's rig no camera has it in view (its post
  stands on the bench's corner behind them), so a call is read from the robot's motion;
- the robot's hand: its `hand_frame` from /tf in the base frame, its gripper from
  /joint_states (`perception.proprioception`);
- the glove: the classical detector's `glove` class (`hrcdata.detectors.classical`, its
  hue), localised with the depth ROI into the base frame, kept inside the rig's
  workspace (the median over the cameras that see it there): the human inside the cell.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrcdata.errors import BadInputError


@dataclass(frozen=True)
class AssemblyFrame:
    """One synchronised frame as perception sees it (module docstring); positions are
    metres in the base frame, None where not seen."""

    stamp_ns: int
    parts: dict[str, np.ndarray] = field(default_factory=dict)   # part -> position (the part frame's origin)
    completion_tag: bool = False
    robot_hand: np.ndarray | None = None
    gripping: bool | None = None
    glove: np.ndarray | None = None


class AssemblyPerception:
    """The assembly cell's perception pass (module docstring): `scene_frames(recording, rig)`."""

    name = "apriltags"

    def __init__(self, task, calibration=None, depth: bool = True):
        self.task = task
        self.depth = depth
        self.calibration = calibration

    def scene_frames(self, recording, rig, on_synced=None) -> list[AssemblyFrame]:
        from hrcdata.detectors.loading import load_detector
        from hrcdata.perception.apriltags import (PartPoseConfig, TagDetector, estimate_part_poses, parts_in_base,
                                                  tag_layout_from_metadata)
        from hrcdata.perception.camera_poses import CameraPoses, base_frame_of, read_calibration_arg
        from hrcdata.perception.config import PerceptionConfig
        from hrcdata.perception.pipeline import localise_labelled
        from hrcdata.perception.proprioception import GripperJoints, robot_gripping
        from hrcdata.perception.camera_poses import T_from_base
        from hrcdata.recording.tf_timeline import TfTimeline

        if rig.task != self.task.name:
            raise BadInputError(f"{recording.path}: a {rig.task} recording, not one of the {self.task.name} task")
        layout = tag_layout_from_metadata(recording.metadata, str(recording.path))
        layout.check_task(self.task)
        calibration = read_calibration_arg(self.calibration)
        static = tuple(recording.static_transforms())
        timeline = TfTimeline.read(recording, static) if "/tf" in recording.topic_types() else None
        base_frame = base_frame_of(recording, calibration, timeline, static, rig.base_frame)
        poses = CameraPoses(recording, calibration, base_frame, static, timeline)
        cameras = [c for c in rig.cameras if c in recording.camera_names] or list(recording.camera_names)
        tags = TagDetector(layout.family)
        pose_config = PartPoseConfig(depth=self.depth)
        gloves = load_detector("classical", None, False)
        config = PerceptionConfig()
        workspace = rig.workspace
        T_ws_base = None if workspace is None else T_from_base(
            static, workspace.frame, base_frame, f"{recording.path}: /tf_static does not place the workspace's frame "
                                                 f"{workspace.frame!r} beside the robot base {base_frame!r}")
        robot = rig.agents.get("robot")
        hand_frame = robot.hand_frame if robot is not None else None
        intrinsics = {}
        out = []
        for synced in recording.frames():
            if on_synced is not None:
                on_synced(synced)
            seen: dict[str, list] = {}
            completion, glove_points = False, []
            for camera in cameras:
                frame = synced.frames.get(camera)
                if frame is None:
                    continue
                if camera not in intrinsics or intrinsics[camera][0] != frame.intrinsics:
                    intrinsics[camera] = (frame.intrinsics, poses.intrinsics(camera, frame.intrinsics))
                K = intrinsics[camera][1]
                T = poses.T_base_camera(camera, frame.frame_id, frame.stamp_ns)
                found = tags.detect(frame.color)
                completion |= layout.completion_tag is not None and bool(np.any(found.ids == layout.completion_tag))
                estimated = estimate_part_poses(found, layout, K, frame.depth_m if self.depth else None, pose_config)
                for part, T_part in parts_in_base(estimated, T).items():
                    pose = estimated[part]
                    seen.setdefault(part, []).append(((pose.n_inliers, -pose.reprojection_px), T_part[:3, 3]))
                hands = [d for d in gloves.detect(frame.color, frame.depth_m) if d.label == "glove"]
                if hands:
                    points = localise_labelled(hands, frame.depth_m, K, T, config)
                    if T_ws_base is not None:
                        points = points[workspace.inside(points, T_ws_base) & np.isfinite(points).all(axis=1)]
                    glove_points += [p for p in points if np.isfinite(p).all()]
            hand = None
            if timeline is not None and hand_frame is not None:
                try:
                    hand = timeline.lookup(base_frame, hand_frame, synced.stamp_ns)[:3, 3].copy()
                except (KeyError, ValueError, BadInputError):
                    hand = None
            out.append(AssemblyFrame(
                synced.stamp_ns, {p: max(v, key=lambda e: e[0])[1] for p, v in seen.items()}, completion, hand,
                None, np.median(np.array(glove_points), axis=0) if glove_points else None))
        joints = rig.gripper_joints("robot")
        if joints and out:
            gripping = robot_gripping(recording, [f.stamp_ns for f in out], GripperJoints(tuple(joints)))
            if gripping is not None:
                out = [AssemblyFrame(f.stamp_ns, f.parts, f.completion_tag, f.robot_hand,
                                     None if g < 0 else bool(g), f.glove) for f, g in zip(out, gripping)]
        return out
