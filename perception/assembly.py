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
  workspace, then tracked per camera as the sorting pipeline tracks its objects
  (`perception.pipeline.perceive_pass`: one `detectors.tracking.MultiObjectTracker` per
  camera under `PerceptionConfig`'s tracker, a track's tentative frames reported once it
  is confirmed, its fragments stitched, `perception.detections`): a glove-coloured blob
  that no track confirms (seen for fewer than `min_hits` frames in a row, a flicker of
  the hue somewhere in the cell) is not taken for the human, and a confirmed track's
  missed frames, up to `glove_bridge_s` between two of its localised frames, are bridged
  by its base-frame point interpolated at each missed frame's stamp (`bridge_track_gaps`).
  The glove of a frame is the median over the cameras' tracked points there: the human
  inside the cell. `glove_tracking=False` takes every detection per frame instead (the
  reference in tools/bench_assembly_extract.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.perception.config import GLOVE_LABEL, PerceptionConfig
from hrcdata.perception.detections import TrackedDetections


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

    def __init__(self, task, calibration=None, depth: bool = True, glove_tracking: bool = True,
                 glove_bridge_s: float = 0.35, config: PerceptionConfig = PerceptionConfig()):
        # glove_bridge_s: two missed frames at the cell's 10 Hz; a glove hidden for longer
        # (behind the robot's arm, out of the cell) is unseen, not guessed.
        if glove_bridge_s < 0:
            raise ValueError(f"glove_bridge_s must be >= 0, got {glove_bridge_s}")
        self.task = task
        self.depth = depth
        self.calibration = calibration
        self.glove_tracking = glove_tracking
        self.glove_bridge_s = glove_bridge_s
        self.config = config

    def scene_frames(self, recording, rig, on_synced=None) -> list[AssemblyFrame]:
        from hrcdata.detectors.loading import load_detector
        from hrcdata.detectors.tracking import MultiObjectTracker
        from hrcdata.perception.apriltags import PartPoseConfig, TagDetector, estimate_part_poses, parts_in_base
        from hrcdata.perception.tag_layout import tag_layout_from_metadata
        from hrcdata.perception.camera_poses import CameraPoses, T_from_base, base_frame_of, read_calibration_arg
        from hrcdata.perception.pipeline import localise_labelled
        from hrcdata.perception.proprioception import GripperJoints, robot_gripping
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
        config = self.config
        trackers = {c: MultiObjectTracker(config.tracker, report_tentative=config.report_tentative) for c in cameras}
        glove_rows: list[TrackedDetections] = []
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
                hands = [d for d in gloves.detect(frame.color, frame.depth_m) if d.label == GLOVE_LABEL]
                points = localise_labelled(hands, frame.depth_m, K, T, config) if hands else np.empty((0, 3))
                if T_ws_base is not None and hands:
                    keep = workspace.inside(points, T_ws_base)
                    hands, points = [d for d, k in zip(hands, keep) if k], points[keep]
                if not self.glove_tracking:
                    glove_points += [p for p in points if np.isfinite(p).all()]
                    continue
                # A glove without depth is still tracked (its box), never localised.
                tracked = trackers[camera].update(hands, frame.stamp_ns, frame.color)
                glove_rows.append(TrackedDetections.of_frame(tracked, hands, points, camera, frame.stamp_ns,
                                                             synced.stamp_ns, keep_embeddings=config.stitch is not None))
            hand = None
            if timeline is not None and hand_frame is not None:
                try:
                    hand = timeline.lookup(base_frame, hand_frame, synced.stamp_ns)[:3, 3].copy()
                except (KeyError, ValueError, BadInputError):
                    hand = None
            out.append(AssemblyFrame(
                synced.stamp_ns, {p: max(v, key=lambda e: e[0])[1] for p, v in seen.items()}, completion, hand,
                None, np.median(np.array(glove_points), axis=0) if glove_points else None))
        if self.glove_tracking and out:
            out = [replace(f, glove=g) for f, g in
                   zip(out, tracked_gloves(glove_rows, trackers, [f.stamp_ns for f in out], config, self.glove_bridge_s))]
        joints = rig.gripper_joints("robot")
        if joints and out:
            gripping = robot_gripping(recording, [f.stamp_ns for f in out], GripperJoints(tuple(joints)))
            if gripping is not None:
                out = [AssemblyFrame(f.stamp_ns, f.parts, f.completion_tag, f.robot_hand,
                                     None if g < 0 else bool(g), f.glove) for f, g in zip(out, gripping)]
        return out


def bridge_track_gaps(rows: TrackedDetections, synced_stamps: list[int], max_gap_s: float) -> TrackedDetections:
    """`rows` and, for each synchronised frame a (camera, track) misses between two of its
    localised rows at most `max_gap_s` apart, a row at that frame's stamp whose point is
    the two rows' points interpolated linearly in time (the rest of it the earlier row's:
    only the point is read). Rows without a point bridge nothing."""
    finite = np.isfinite(rows.points).all(axis=1)
    stamps = np.asarray(synced_stamps, np.int64)
    source, at, points = [], [], []
    for camera, track in dict.fromkeys(zip(rows.camera, rows.track_id.tolist())):
        r = np.flatnonzero((rows.camera == camera) & (rows.track_id == track) & finite)
        r = r[np.argsort(rows.sync[r], kind="stable")]
        for a, b in zip(r[:-1], r[1:]):
            t0, t1 = int(rows.sync[a]), int(rows.sync[b])
            missed = stamps[(stamps > t0) & (stamps < t1)]
            if not len(missed) or (t1 - t0) * 1e-9 > max_gap_s:
                continue
            w = ((missed - t0) / (t1 - t0))[:, None]
            source += [a] * len(missed)
            at.append(missed)
            points.append((1 - w) * rows.points[a] + w * rows.points[b])
    if not source:
        return rows
    at, src = np.concatenate(at), np.asarray(source)
    bridged = TrackedDetections(at, rows.camera[src], rows.track_id[src], rows.label[src], rows.score[src],
                                rows.presence[src], rows.boxes[src], np.concatenate(points), at)
    return TrackedDetections.concat([replace(rows, embedding=()), bridged])


def tracked_gloves(glove_rows: list[TrackedDetections], trackers: dict, synced_stamps: list[int],
                   config: PerceptionConfig, bridge_s: float) -> list[np.ndarray | None]:
    """Per synchronised frame the glove (module docstring) from each camera's tracked
    glove detections (`TrackedDetections.of_frame` of its `MultiObjectTracker`'s output,
    every frame): tentative rows resolved as `perception.pipeline.perceive_pass` resolves
    them (those of tracks that never got confirmed go), fragments stitched under
    `config.stitch`, gaps up to `bridge_s` bridged (`bridge_track_gaps`), then the median
    of the localised points over the cameras; None where no camera has one."""
    from hrcdata.perception.detections import resolve_tentative, stitch

    rows = resolve_tentative(TrackedDetections.concat(glove_rows), trackers)
    if config.stitch is not None and len(rows):
        rows = stitch(rows, config.stitch)
    rows = bridge_track_gaps(rows, synced_stamps, bridge_s)
    finite = np.isfinite(rows.points).all(axis=1)
    by_frame: dict[int, list[np.ndarray]] = {}
    for sync, point in zip(rows.sync[finite].tolist(), rows.points[finite]):
        by_frame.setdefault(sync, []).append(point)
    return [np.median(np.array(by_frame[s]), axis=0) if s in by_frame else None for s in synced_stamps]
