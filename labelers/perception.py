"""The perception pipeline: camera frames in, tracked and localised objects out.

Reads only what a real rig records: the camera topics, /tf_static, /tf and optionally
a calibration file (`hrcdata calibrate`), never /groundtruth.

`perceive_recording` runs, per camera and frame: the detector (`hrcdata.detectors`),
depth-ROI localisation of every detection (`labelers.localisation`, the thesis's ROI,
with the camera's intrinsics: pixels are undistorted before deprojection) into the
robot base frame, where a `Workspace` is given the detections localised outside it
dropped (a passer-by between a camera and the cell), and one `MultiObjectTracker` per
camera (its fragments linked over the whole recording afterwards,
`detectors.tracklets`); last, the onion tracks the detector finds too weak on average
go (`Detector.min_track_presence`: the classical detector's pieces of arms and
shirts). The camera's pose T_base_camera comes from the calibration file when given
(a fixed camera's T_base_camera, or a wrist camera's T_gripper_camera composed with
the gripper's /tf at the image stamp), else from /tf_static. A calibration made for
another camera or resolution is refused in one line
(`calibration.files.check_same_camera`).

The result is the tracks table of DESIGN.md ("Perception outputs"), one row per
detection a confirmed track claimed, per camera frame: stamp_ns, camera, track_id,
label, score, u0..v1, x, y, z (NaN without depth: never a guessed point), frame; plus
`detected_label`, the detector's class in that frame. `label` is the track's class by
score-weighted majority vote over the track's whole life (each detection votes for its
class with its score; the class with the largest sum wins), so one track has one
class, while `detected_label` keeps what each frame showed: a blemish is visible only
from some sides, so the per-frame class is what the labelers read for a verdict.

`make_perception` wraps this for `hrcdata extract`: `scene_frames(recording)` gives
one `SceneFrame` per synchronised frame in the WORLD frame of /tf_static (world ->
base gives T_world_base): the robot's hand from its own /tf (the grasp-target link),
the human's hand from the glove track of the camera facing the human, and per agent
the onions the camera facing that agent sees (robot -> cam_human, human -> cam_robot:
the "observes" lists of the sorting cell's cameras), with track id and, as the agent's
verdict on each, the class the camera on the agent's own side gave the same onion in
that frame (`verdict_cameras`: robot -> cam_robot, human -> cam_human; a blemish shows
from some sides only and an agent believes what its own viewpoint showed, which the
camera across the belt does not see); every camera's classes of the onions at each
agent's hand (`SceneFrame.at_hand`), and the robot's gripper from /joint_states
(`labelers.proprioception`). A hand not seen is None (occluded). Step rules live in
`labelers.rules`, not here.
"""

from __future__ import annotations

import os
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from hrcdata.detectors.base import ONION_LABELS, Detector, label_group, track_presence
from hrcdata.detectors.loading import load_detector, loaded_detector, resolve_kind
from hrcdata.detectors.tracking import CHI2_95_4DOF, MultiObjectTracker, TrackerConfig
from hrcdata.detectors.tracklets import StitchConfig, stitch_tracks
from hrcdata.errors import BadInputError
from hrcdata.frames import WORLD_FRAME, optical_frame
from hrcdata.geometry import CameraIntrinsics, transform_points
from hrcdata.labelers.localisation import DepthROIConfig, localise_boxes
from hrcdata.labelers.proprioception import GripperJoints, robot_gripping
from hrcdata.labelers.scene import SceneFrame, SeenOnion, gripping_entry
from hrcdata.rigs.resolve import RigChoice
from hrcdata.rigs.spec import RigSpec, Workspace

TRACK_COLUMNS = ("stamp_ns", "camera", "track_id", "label", "score", "u0", "v0", "u1", "v1", "x", "y", "z", "frame")
EXTRA_COLUMNS = ("detected_label",)
GLOVE_LABEL = "glove"


@dataclass(frozen=True)
class PerceptionConfig:
    """Detection threshold, tracker and depth-ROI settings of the pipeline."""

    min_score: float = 0.3            # detections the detector is less sure of (`Detection.presence`:
                                      # not the blemish classifier's class confidence) are dropped
                                      # before tracking
    # A whole recording is at hand, so identity is settled in two stages: the online
    # tracker keeps a track only through what its filter can follow (no wide re-
    # acquisition round, a lost track dies after 1 s), and the fragments it leaves are
    # linked afterwards knowing the motion on both sides of each gap
    # (`detectors.tracklets`; None leaves the tracker's ids). A confirmed track's first
    # detections, made while it was tentative, are reported too (`report_tentative`).
    # Chosen on the development episodes (seed 300; BENCHMARKS.md, "Tracking in two
    # stages"): IDF1 with the classical detector 0.859 -> 0.892.
    tracker: TrackerConfig = field(default_factory=lambda: TrackerConfig(lost_gate_chi2=CHI2_95_4DOF, max_age_s=1.0))
    stitch: StitchConfig | None = field(default_factory=StitchConfig)
    report_tentative: bool = True
    # An onion held in a gripper or hand has fingers in its ROI: its dominant depth layer
    # is the onion (sorting cell, truth boxes: the robot's held onion went from NaN in
    # most frames to localised, its onion factor from 0.35 to 0.94 with the rules).
    roi: DepthROIConfig = field(default_factory=lambda: DepthROIConfig(majority_share=0.6))
    # A glove is no sphere and its box holds fingers and cuff at other depths: the ROI
    # median without the spread check put it 2.3 cm from the hand's true centre in the
    # sorting cell (the thesis ROI's spread check refused 56 % of gloves; 2.8 cm on the rest).
    glove_roi: DepthROIConfig = field(default_factory=lambda: DepthROIConfig(method="median", max_spread_m=None))

    # Where objects can be (`Workspace`); None: anywhere.
    workspace: Workspace | None = None

    def __post_init__(self):
        if not 0.0 <= self.min_score <= 1.0:
            raise ValueError(f"min_score must be in [0, 1], got {self.min_score}")


# What perception did before the two-stage tracking: the online tracker's ids as they
# are, a track's tentative frames unreported (a reference for benchmarks).
ONLINE_TRACKING = PerceptionConfig(tracker=TrackerConfig(), stitch=None, report_tentative=False)


# ----------------------------------------------------------------------------- camera poses
class _CameraPoses:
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


@dataclass
class TfTimeline:
    """Every /tf transform of a recording by child frame, to look transforms up at a
    stamp: each edge as last published at or before it (its first before then), so a
    robot that publishes parts of its tree in separate messages or at other rates is
    read right."""

    edges: dict                       # child -> (stamps [n] int64, [Transform] * n), by stamp
    static: tuple
    where: str

    @classmethod
    def read(cls, recording, static=()) -> "TfTimeline":
        by_child: dict[str, tuple[list, list]] = {}
        for message in recording.transforms():
            for tf in message.transforms:
                stamps, transforms = by_child.setdefault(tf.child, ([], []))
                stamps.append(message.stamp_ns)
                transforms.append(tf)
        if not by_child:
            raise BadInputError(f"{recording.path}: /tf holds no transform")
        edges = {}
        for child, (stamps, transforms) in by_child.items():
            order = np.argsort(stamps, kind="stable")
            edges[child] = (np.asarray(stamps, np.int64)[order], [transforms[i] for i in order])
        return cls(edges, tuple(static), f"{recording.path} /tf")

    def at(self, stamp_ns: int) -> list:
        out = []
        for stamps, transforms in self.edges.values():
            k = max(int(np.searchsorted(stamps, stamp_ns, side="right")) - 1, 0)
            out.append(transforms[k])
        return out

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        from hrcdata.recording.streams import transform_between

        T = transform_between((*self.static, *self.at(stamp_ns)), target, source)
        if T is None:
            raise BadInputError(f"{self.where}: no transform from {source!r} to {target!r} at {stamp_ns} ns; "
                                f"is this the robot's /tf?")
        return T

    def root(self) -> str | None:
        """The frame the dynamic tree hangs from (a parent that is never a child)."""
        latest = [transforms[-1] for _, transforms in self.edges.values()]
        roots = sorted({tf.parent for tf in latest} - set(self.edges))
        return roots[0] if len(roots) == 1 else None


def _base_frame(recording, calibration, timeline: "TfTimeline | None", static: tuple = (), rig_base: str | None = None) -> str:
    if calibration is not None:
        return calibration.base_frame
    if rig_base is not None:
        known = {f for tf in static for f in (tf.parent, tf.child)}
        if timeline is not None:
            known |= {f for _, transforms in timeline.edges.values() for tf in transforms[:1] for f in (tf.parent, tf.child)}
        from hrcdata.rigs.resolve import check_frame
        check_frame(rig_base, known, f"{recording.path}", "the rig's base_frame")
        return rig_base
    if timeline is not None:
        root = timeline.root()
        if root is not None:
            return root
    raise BadInputError(f"{recording.path}: cannot tell the robot's base frame (no /tf tree with one root); "
                        "pass --calibration CALIB.yaml, whose base_frame names it")


def _read_calibration(calibration):
    if calibration is None or not isinstance(calibration, (str, os.PathLike)):
        return calibration
    from hrcdata.calibration.files import read_calibration
    return read_calibration(calibration)


# ----------------------------------------------------------------------------- perceive
@dataclass
class PerceivedRecording:
    """What one perception pass gives: the tracks table, the stamps of the synchronised
    frames, each row's synchronised frame, and the frames the base frame is in."""

    tracks: "object"                  # pandas.DataFrame of TRACK_COLUMNS + EXTRA_COLUMNS
    synced_stamps: list[int]
    row_synced_stamp: np.ndarray      # per row of `tracks`
    base_frame: str
    static: tuple                     # /tf_static
    timeline: TfTimeline | None       # /tf, None when the recording has none


def _detect(detector: Detector, frame, min_score: float):
    return [d for d in detector.detect(frame.color, frame.depth_m) if d.presence >= min_score]


def localise_labelled(boxed, depth_m: np.ndarray, intrinsics: CameraIntrinsics, T_base_camera,
                      config: PerceptionConfig) -> np.ndarray:
    """[n, 3] base-frame points of objects with `.box` and `.label` (detections or
    tracked boxes) in one depth image: onions by `config.roi`, gloves by their own ROI rule."""
    boxes = np.array([t.box for t in boxed], float).reshape(-1, 4)
    points = np.full((len(boxed), 3), np.nan)
    glove = np.array([t.label == GLOVE_LABEL for t in boxed], bool)
    for mask, roi in ((~glove, config.roi), (glove, config.glove_roi)):
        if mask.any():
            points[mask] = localise_boxes(boxes[mask], depth_m, intrinsics, T_base_camera, roi)
    return points


def _perceive(recording, detector: Detector, calibration=None, cameras: Iterable[str] | None = None,
              on_frame: Callable[[int], None] | None = None,
              config: PerceptionConfig = PerceptionConfig(), base_frame: str | None = None) -> PerceivedRecording:
    import pandas as pd

    names = recording.camera_names
    chosen = tuple(cameras) if cameras is not None else names
    unknown = [c for c in chosen if c not in names]
    if unknown:
        raise BadInputError(f"{recording.path}: no camera {unknown[0]!r} (cameras: {', '.join(names)})")
    calibration = _read_calibration(calibration)
    static = tuple(recording.static_transforms())
    timeline = TfTimeline.read(recording, static) if "/tf" in recording.topic_types() else None
    base_frame = _base_frame(recording, calibration, timeline, static, base_frame)
    poses = _CameraPoses(recording, calibration, base_frame, static, timeline)
    trackers = {c: MultiObjectTracker(config.tracker, report_tentative=config.report_tentative) for c in chosen}
    T_workspace_base = None if config.workspace is None else _from_base(
        static, config.workspace.frame, base_frame,
        f"{recording.path}: /tf_static does not place the workspace's frame {config.workspace.frame!r} "
        f"beside the robot base {base_frame!r}")
    intrinsics: dict[str, CameraIntrinsics] = {}
    columns: dict[str, list] = defaultdict(list)
    synced_stamps: list[int] = []
    for synced in recording.frames():
        synced_stamps.append(synced.stamp_ns)
        for camera in chosen:
            frame = synced.frames[camera]
            if camera not in intrinsics or intrinsics[camera] != frame.intrinsics:
                intrinsics[camera] = poses.intrinsics(camera, frame.intrinsics)
            detections, points = _detect(detector, frame, config.min_score), None
            if detections:
                T = poses.T_base_camera(camera, frame.frame_id, frame.stamp_ns)
                points = localise_labelled(detections, frame.depth_m, intrinsics[camera], T, config)
                if config.workspace is not None:
                    keep = config.workspace.inside(points, T_workspace_base)
                    detections, points = [d for d, k in zip(detections, keep) if k], points[keep]
            tracked = trackers[camera].update(detections, frame.stamp_ns, frame.color)
            for t in tracked:
                point = points[t.detection_index]
                columns["stamp_ns"].append(frame.stamp_ns)
                columns["camera"].append(camera)
                columns["track_id"].append(t.track_id)
                columns["detected_label"].append(t.label)
                columns["score"].append(t.score)
                columns["presence"].append(detections[t.detection_index].presence)
                for name, value in zip(("u0", "v0", "u1", "v1"), t.box):
                    columns[name].append(value)
                for name, value in zip("xyz", point):
                    columns[name].append(value)
                columns["sync"].append(synced.stamp_ns)
                if config.stitch is not None:   # appearance, for the linking only
                    columns["embedding"].append(t.embedding)
        if on_frame is not None:
            on_frame(synced.stamp_ns)
    _resolve_tentative(columns, trackers)
    if config.stitch is not None:
        _stitch(columns, config.stitch)
    _drop_weak_tracks(columns, track_presence(detector))
    table = pd.DataFrame({
        "stamp_ns": np.asarray(columns["stamp_ns"], np.int64),
        "camera": pd.Series(columns["camera"], dtype=str),
        "track_id": np.asarray(columns["track_id"], np.int64),
        "label": pd.Series(columns["detected_label"], dtype=str),
        "score": np.asarray(columns["score"], np.float64),
        **{c: np.asarray(columns[c], np.float64) for c in ("u0", "v0", "u1", "v1", "x", "y", "z")},
        "frame": pd.Series([base_frame] * len(columns["stamp_ns"]), dtype=str),
        "detected_label": pd.Series(columns["detected_label"], dtype=str),
    })
    if len(table):
        table["label"] = pd.Series(majority_labels(table), dtype=str)
    return PerceivedRecording(table, synced_stamps, np.asarray(columns["sync"], np.int64), base_frame, static, timeline)


def _resolve_tentative(columns: dict[str, list], trackers: dict[str, MultiObjectTracker]) -> None:
    """Rows of tentative tracks take the id their track was confirmed under; those of
    tracks that died tentative go (in place)."""
    ids = [trackers[c].resolve(t) for c, t in zip(columns["camera"], columns["track_id"])]
    columns["track_id"] = ids
    keep = [i is not None for i in ids]
    if not all(keep):
        for name, values in columns.items():
            columns[name] = [v for v, k in zip(values, keep) if k]


def _drop_weak_tracks(columns: dict[str, list], min_presence: float) -> None:
    """The rows of onion tracks whose mean presence (over the whole track, linked
    fragments together) is below `min_presence` go (in place); the detector sets it
    (`Detector.min_track_presence`), other labels are kept."""
    if min_presence <= 0 or not columns["track_id"]:
        return
    keys = list(zip(columns["camera"], columns["track_id"]))
    total: dict = defaultdict(float)
    count: dict = defaultdict(int)
    onion: dict = defaultdict(int)
    for key, p, label in zip(keys, columns["presence"], columns["detected_label"]):
        total[key] += p
        count[key] += 1
        onion[key] += label in ONION_LABELS
    weak = {k for k in total if 2 * onion[k] > count[k] and total[k] / count[k] < min_presence}
    if weak:
        keep = [k not in weak for k in keys]
        for name, values in columns.items():
            columns[name] = [v for v, q in zip(values, keep) if q]


def _stitch(columns: dict[str, list], config: StitchConfig) -> None:
    """Each camera's track fragments linked (in place), within a label group (`label_group`:
    an onion of either class continues as an onion, never as a glove)."""
    camera = np.asarray(columns["camera"], object)
    ids = np.asarray(columns["track_id"], np.int64)
    boxes = np.column_stack([np.asarray(columns[c], float) for c in ("u0", "v0", "u1", "v1")]).reshape(-1, 4)
    stamps = np.asarray(columns["stamp_ns"], np.int64) * 1e-9
    groups = np.array([label_group(label) for label in columns["detected_label"]], object)
    for name in dict.fromkeys(columns["camera"]):
        rows = np.flatnonzero(camera == name)
        ids[rows] = stitch_tracks(stamps[rows], ids[rows], boxes[rows], groups[rows],
                                  [columns["embedding"][r] for r in rows], config)
    columns["track_id"] = ids.tolist()


def majority_labels(table) -> np.ndarray:
    """Each row's track class: the label with the largest summed score over all the
    detections of its (camera, track_id) (module docstring)."""
    votes = table.groupby(["camera", "track_id", "detected_label"], sort=True)["score"].sum().reset_index()
    best = votes.sort_values(["camera", "track_id", "score", "detected_label"],
                             ascending=[True, True, False, True]).drop_duplicates(["camera", "track_id"])
    winner = {(c, t): label for c, t, label in zip(best["camera"], best["track_id"], best["detected_label"])}
    return np.array([winner[(c, t)] for c, t in zip(table["camera"], table["track_id"])], dtype=object)


def _open(recording):
    from hrcdata.recording import Recording

    if isinstance(recording, (str, os.PathLike)):
        return Recording(Path(recording)), True
    return recording, False


def perceive_recording(recording, detector: Detector, calibration=None, cameras: Iterable[str] | None = None,
                       on_frame: Callable[[int], None] | None = None,
                       config: PerceptionConfig = PerceptionConfig(), base_frame: str | None = None):
    """The tracks table (module docstring) of a recording (a path or an open
    `Recording`); `calibration` a Calibration or a YAML path; `cameras` a subset
    (default all); `on_frame(stamp_ns)` after each synchronised frame; `base_frame`
    the rig's (default the calibration's, else the root of /tf)."""
    rec, opened = _open(recording)
    try:
        return _perceive(rec, detector, calibration, cameras, on_frame, config, base_frame).tracks
    finally:
        if opened:
            rec.close()


# ----------------------------------------------------------------------------- scene frames
def _from_base(static, frame: str, base_frame: str, missing: str) -> np.ndarray:
    """T_frame_base through /tf_static; the one-line error `missing` when no chain joins them."""
    from hrcdata.recording.streams import transform_between

    T = transform_between(static, frame, base_frame)
    if T is None:
        raise BadInputError(missing)
    return T


def _own_view_verdicts(world: np.ndarray, rows: list[int], candidates: list[int], blemished, radius_m: float) -> dict:
    """row -> the class (`blemished` per row) of the nearest onion detection among
    `candidates` (another camera's rows of the same frame, world frame) within
    `radius_m`; None where that camera does not see the onion."""
    if not candidates:
        return {i: None for i in rows}
    out = {}
    others = world[candidates]
    for i in rows:
        d = np.linalg.norm(others - world[i], axis=1)
        k = int(np.argmin(d))
        out[i] = blemished[candidates[k]] if d[k] <= radius_m else None
    return out


def scene_from_tracks(perceived: PerceivedRecording, facing: dict[str, str], T_world_base: np.ndarray,
                      robot_hands: dict[int, np.ndarray | None], verdict: dict[str, str] | None = None,
                      verdict_radius_m: float = 0.08, gripping: np.ndarray | None = None,
                      hand_radius_m: float = 0.06, hand_labels: dict[str, str] | None = None,
                      gripper_agent: str = "robot") -> list[SceneFrame]:
    """SceneFrames (module docstring) of a perception pass: per synchronised frame, the
    hands of the agents with a /tf hand (`robot_hands`, stamp -> agent -> world point
    or None) and the gripper of `gripper_agent` (`gripping`, per synchronised frame:
    `proprioception.robot_gripping`, or None), the hand of each agent found by a
    detector class (`hand_labels`, agent -> label; default the human's glove) from its
    facing camera's most confident localised detection of that class, each agent's
    onions from its camera, and the classes every camera gives the onions within
    `hand_radius_m` of each agent's hand (`SceneFrame.at_hand`), and every camera's
    localised onions (`SceneFrame.onion_points`).
    `verdict` (agent -> camera, the rig's): an agent's verdict on an onion is
    that camera's class of the same onion (its nearest localised onion detection within
    `verdict_radius_m`; unknown in a frame where it does not see it); None: the facing
    camera's class."""
    tracks = perceived.tracks
    verdict = verdict or {}
    hand_labels = {"human": GLOVE_LABEL} if hand_labels is None else hand_labels
    rows_by_frame: dict[tuple[int, str], list[int]] = defaultdict(list)
    for i, (sync, camera) in enumerate(zip(perceived.row_synced_stamp, tracks["camera"])):
        rows_by_frame[(int(sync), camera)].append(i)
    labels, detected = tracks["label"].to_numpy(), tracks["detected_label"].to_numpy()
    ids, scores = tracks["track_id"].to_numpy(), tracks["score"].to_numpy()
    world = transform_points(T_world_base, tracks[["x", "y", "z"]].to_numpy(float)) if len(tracks) else np.empty((0, 3))
    finite = np.isfinite(world).all(axis=1)
    onion_rows = np.isin(labels, list(ONION_LABELS)) & finite
    # Each row's class in its own frame: blemished or not, None where the detector's box is no onion.
    blemished = [(d == "onion_blemished") if d in ONION_LABELS else None for d in detected]
    cameras = sorted(set(facing.values()) | set(verdict.values()))
    frames = []
    for k, stamp in enumerate(perceived.synced_stamps):
        hands: dict[str, np.ndarray | None] = dict(robot_hands.get(stamp, {}))
        onions: dict[str, tuple[SeenOnion, ...]] = {}
        for agent, camera in facing.items():
            rows = rows_by_frame.get((stamp, camera), [])
            mine = [i for i in rows if onion_rows[i]]
            own = verdict.get(agent, camera)
            if own == camera:
                verdicts = {i: blemished[i] for i in mine}
            else:
                others = [j for j in rows_by_frame.get((stamp, own), []) if onion_rows[j] and blemished[j] is not None]
                verdicts = _own_view_verdicts(world, mine, others, blemished, verdict_radius_m)
            onions[agent] = tuple(SeenOnion(int(ids[i]), blemished[i], world[i], {agent: verdicts[i]}) for i in mine)
            if agent in hand_labels:
                found = [i for i in rows if labels[i] == hand_labels[agent] and finite[i]]
                hands[agent] = world[max(found, key=lambda i: scores[i])] if found else None
        localised = [i for camera in cameras for i in rows_by_frame.get((stamp, camera), []) if onion_rows[i]]
        classified = [i for i in localised if blemished[i] is not None]
        at_hand = {}
        for agent, hand in hands.items():
            if hand is not None and classified:
                near = np.linalg.norm(world[classified] - hand, axis=1) <= hand_radius_m
                at_hand[agent] = tuple(blemished[i] for i, n in zip(classified, near) if n)
        frames.append(SceneFrame(int(stamp), hands, onions, gripping_entry(gripping, k, gripper_agent), at_hand,
                                 world[localised].reshape(-1, 3)))
    return frames


class DetectorPerception:
    """Perception for `hrcdata extract` (module docstring): a detector and optionally a
    calibration; the rig (`RigSpec`) each recording is read with says which camera
    faces which agent, which camera judges each agent's blemish verdicts, each agent's
    hand (a /tf frame or a detector class), the robot's gripper joints, the base and
    world frames and the workspace."""

    def __init__(self, detector: Detector, calibration=None, config: PerceptionConfig = PerceptionConfig()):
        self.detector = detector
        self.calibration = _read_calibration(calibration)
        self.config = config
        self.name = f"detector:{getattr(detector, 'name', type(detector).__name__)}"

    @staticmethod
    def cameras(rig: RigSpec) -> list[str]:
        return sorted(set(rig.facing().values()) | set(rig.verdict().values()))

    def perceive(self, recording, rig: RigSpec) -> PerceivedRecording:
        return _perceive(recording, self.detector, self.calibration, self.cameras(rig),
                         config=replace(self.config, workspace=rig.workspace), base_frame=rig.base_frame)

    def scene_frames(self, recording, rig: RigSpec) -> list[SceneFrame]:
        missing = [c for c in self.cameras(rig) if c not in recording.camera_names]
        if missing:
            raise BadInputError(f"{recording.path}: no camera {missing[0]!r} (cameras: {', '.join(recording.camera_names)}); "
                                f"perception needs the camera facing each agent ({rig.facing()}) and the one judging "
                                f"its blemish verdicts ({rig.verdict()})")
        perceived = self.perceive(recording, rig)
        return self.scene_of(recording.path, perceived, rig, self.gripping(recording, perceived, rig))

    @staticmethod
    def gripper_agent(rig: RigSpec) -> str | None:
        """The agent whose gripper the rig names (None: no gripper evidence)."""
        return next((a for a, r in rig.agents.items() if r.gripper_joints), None)

    def gripping(self, recording, perceived: PerceivedRecording, rig: RigSpec) -> np.ndarray | None:
        """The robot's gripper per synchronised frame of a perception pass (None without)."""
        agent = self.gripper_agent(rig)
        if agent is None:
            return None
        return robot_gripping(recording, perceived.synced_stamps, GripperJoints(rig.gripper_joints(agent)))

    def scene_of(self, where, perceived: PerceivedRecording, rig: RigSpec,
                 gripping: np.ndarray | None = None) -> list[SceneFrame]:
        """The scene frames of a perception pass (`perceive`'s result) and the robot's
        gripper in its synchronised frames (`gripping`)."""
        T_world_base = _from_base(perceived.static, rig.world_frame, perceived.base_frame,
                                  f"{where}: /tf_static does not place the robot base {perceived.base_frame!r} in "
                                  f"the {rig.world_frame!r} frame the task's regions are given in (the rig's "
                                  "world_frame)")
        tf_hands = {a: r.hand_frame for a, r in rig.agents.items() if r.hand_frame}
        if tf_hands and perceived.timeline is None:
            raise BadInputError(f"{where}: no /tf topic; the robot's hand comes from its own /tf")
        hands: dict[int, dict] = {}
        for stamp in perceived.synced_stamps:
            hands[stamp] = {agent: transform_points(T_world_base, perceived.timeline.lookup(
                perceived.base_frame, frame, stamp)[:3, 3]) for agent, frame in tf_hands.items()}
        hand_labels = {a: r.hand_label for a, r in rig.agents.items() if r.hand_label}
        return scene_from_tracks(perceived, rig.facing(), T_world_base, hands, rig.verdict(), gripping=gripping,
                                 hand_labels=hand_labels, gripper_agent=self.gripper_agent(rig) or "robot")


def make_perception(detector_weights=None, calibration=None, detector=None,
                    config: PerceptionConfig = PerceptionConfig(), blemish=True) -> DetectorPerception:
    """The perception `hrcdata extract` runs: `detector` a kind (`hrcdata.detectors.loading.KINDS`; default
    classical, or centernet when `detector_weights` are given) loaded with `detector_weights` (default the
    shipped ones) and `blemish` (`load_detector`'s), or a Detector object;
    `calibration` a YAML path or Calibration (default /tf_static). The rig of each
    recording (`hrcdata.rigs.resolve_rig`) gives the rest."""
    if detector is None or isinstance(detector, str):
        detector = load_detector(resolve_kind(detector, detector_weights), detector_weights, blemish)
    return DetectorPerception(detector, calibration, config=config)


# ----------------------------------------------------------------------------- batches
@dataclass(frozen=True)
class PerceiveJob:
    """One recording of a `hrcdata perceive` batch, by name (picklable: each worker
    loads its own detector)."""

    path: str
    detector: str = "classical"
    detector_weights: str | None = None
    calibration: str | None = None
    cameras: tuple[str, ...] | None = None
    blemish: bool | str = True      # `load_detector`'s: True the shipped classifier, a path, False none
    rig: RigChoice = RigChoice()    # which rig (its base frame, its workspace unless overridden)


def perceive_job(job: PerceiveJob):
    """The tracks table of one recording with a `recording` column and the rig's note
    (None, or the line saying a default rig was used), or the one-line error that makes
    it a bad recording (the batch goes on); a bug raises."""
    from hrcdata.errors import HrcdataError
    from hrcdata.parallel import report_progress
    from hrcdata.recording import Recording
    from hrcdata.rigs import resolve_rig

    try:
        detector = loaded_detector(job.detector, job.detector_weights, job.blemish)
        with Recording(Path(job.path)) as recording:
            rig = resolve_rig(recording, job.rig)
            tracks = perceive_recording(recording, detector, job.calibration, job.cameras,
                                        on_frame=lambda _: report_progress(1),
                                        config=PerceptionConfig(workspace=rig.spec.workspace),
                                        base_frame=rig.spec.base_frame)
    except HrcdataError as err:
        message = str(err)
        return message if job.path in message else f"{job.path}: {message}"
    tracks.insert(0, "recording", job.path)
    tracks["recording"] = tracks["recording"].astype(str)
    return tracks, rig.note, rig.provenance()


def frames_in(path) -> int:
    """Synchronised frames a recording will give (its reference camera's colour
    messages), for a progress bar; 0 when it cannot be opened (the work says why)."""
    from hrcdata.errors import HrcdataError
    from hrcdata.recording import Recording

    try:
        with Recording(path) as rec:
            reference = rec.default_reference()
            topic = next(c.color for c in rec.cameras if c.camera == reference)
            return int(rec.message_count(topic) or 0)
    except (HrcdataError, OSError):
        return 0
