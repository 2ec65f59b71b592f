"""One perception pass over a recording: detect, localise, track, stitch (module
`hrcdata.perception`'s docstring says what and why).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from hrcdata.detectors.base import Detector, track_presence
from hrcdata.detectors.tracking import MultiObjectTracker
from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics
from hrcdata.perception.camera_poses import CameraPoses, T_from_base, base_frame_of, read_calibration_arg
from hrcdata.perception.config import GLOVE_LABEL, PerceptionConfig
from hrcdata.perception.detections import TrackedDetections, drop_weak_tracks, resolve_tentative, stitch
from hrcdata.perception.localisation import localise_boxes
from hrcdata.recording.tf_timeline import TfTimeline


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

    def frames(self) -> set[str]:
        """Every frame /tf_static and /tf name."""
        known = {f for tf in self.static for f in (tf.parent, tf.child)}
        return known | (self.timeline.frames() if self.timeline is not None else set())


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


def perceive_pass(recording, detector: Detector, calibration=None, cameras: Iterable[str] | None = None,
                  on_frame: Callable[[int], None] | None = None,
                  config: PerceptionConfig = PerceptionConfig(), base_frame: str | None = None,
                  on_synced: Callable | None = None) -> PerceivedRecording:
    """One pass over an open recording (`hrcdata.perception`'s docstring): the tracks
    table and what the scene frames need of the pass (stamps, frames, /tf);
    `on_synced(synced)` sees every synchronised frame as it is read (a labeler's inputs
    gathered in the same pass)."""
    import pandas as pd

    names = recording.camera_names
    chosen = tuple(cameras) if cameras is not None else names
    unknown = [c for c in chosen if c not in names]
    if unknown:
        raise BadInputError(f"{recording.path}: no camera {unknown[0]!r} (cameras: {', '.join(names)})")
    calibration = read_calibration_arg(calibration)
    static = tuple(recording.static_transforms())
    timeline = TfTimeline.read(recording, static) if "/tf" in recording.topic_types() else None
    base_frame = base_frame_of(recording, calibration, timeline, static, base_frame)
    poses = CameraPoses(recording, calibration, base_frame, static, timeline)
    trackers = {c: MultiObjectTracker(config.tracker, report_tentative=config.report_tentative) for c in chosen}
    T_workspace_base = None if config.workspace is None else T_from_base(
        static, config.workspace.frame, base_frame,
        f"{recording.path}: /tf_static does not place the workspace's frame {config.workspace.frame!r} "
        f"beside the robot base {base_frame!r}")
    intrinsics: dict[str, CameraIntrinsics] = {}
    parts: list[TrackedDetections] = []
    synced_stamps: list[int] = []
    for synced in recording.frames():
        synced_stamps.append(synced.stamp_ns)
        if on_synced is not None:
            on_synced(synced)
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
            # appearance is kept for the linking only
            parts.append(TrackedDetections.of_frame(tracked, detections, points, camera, frame.stamp_ns,
                                                    synced.stamp_ns, keep_embeddings=config.stitch is not None))
        if on_frame is not None:
            on_frame(synced.stamp_ns)
    rows = resolve_tentative(TrackedDetections.concat(parts), trackers)
    if config.stitch is not None:
        rows = stitch(rows, config.stitch)
    rows = drop_weak_tracks(rows, track_presence(detector))
    table = pd.DataFrame({
        "stamp_ns": rows.stamp_ns,
        "camera": pd.Series(rows.camera.tolist(), dtype=str),
        "track_id": rows.track_id,
        "label": pd.Series(rows.label.tolist(), dtype=str),
        "score": rows.score,
        **{c: rows.boxes[:, k] for k, c in enumerate(("u0", "v0", "u1", "v1"))},
        **{c: rows.points[:, k] for k, c in enumerate("xyz")},
        "frame": pd.Series([base_frame] * len(rows), dtype=str),
        "detected_label": pd.Series(rows.label.tolist(), dtype=str),
    })
    if len(table):
        table["label"] = pd.Series(majority_labels(table), dtype=str)
    return PerceivedRecording(table, synced_stamps, rows.sync, base_frame, static, timeline)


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
        return perceive_pass(rec, detector, calibration, cameras, on_frame, config, base_frame).tracks
    finally:
        if opened:
            rec.close()
