"""What perception tracks, as one typed, columnar structure (after `supervision.
Detections`): one row per tracked detection in a camera frame, arrays side by side,
filtered by boolean masks and concatenated, never edited in place."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, fields

import numpy as np

from hrcdata.detectors.base import ONION_LABELS, label_group
from hrcdata.detectors.tracklets import StitchConfig, stitch_tracks


@dataclass(frozen=True)
class TrackedDetections:
    stamp_ns: np.ndarray     # [n] int64, the image stamp
    camera: np.ndarray       # [n] object, the camera's name
    track_id: np.ndarray     # [n] int64, unique per camera
    label: np.ndarray        # [n] object, the detector's class in that frame
    score: np.ndarray        # [n] float64, the class score
    presence: np.ndarray     # [n] float64, how sure the detector is an object is there
    boxes: np.ndarray        # [n, 4] float64, u0, v0, u1, v1 pixels
    points: np.ndarray       # [n, 3] float64, base frame metres (NaN without depth)
    sync: np.ndarray         # [n] int64, the stamp of the synchronised frame the row is in
    embedding: tuple = ()    # per row the appearance embedding (for the linking), or () when not kept

    def __post_init__(self):
        n = len(self.stamp_ns)
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "embedding" and len(value) != n or f.name == "embedding" and len(value) not in (0, n):
                raise ValueError(f"TrackedDetections.{f.name} has {len(value)} rows, stamp_ns {n}")

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @classmethod
    def empty(cls) -> "TrackedDetections":
        return cls(np.empty(0, np.int64), np.empty(0, object), np.empty(0, np.int64), np.empty(0, object),
                   np.empty(0), np.empty(0), np.empty((0, 4)), np.empty((0, 3)), np.empty(0, np.int64))

    @classmethod
    def of_frame(cls, tracked, detections, points, camera: str, stamp_ns: int, sync_ns: int,
                 keep_embeddings: bool) -> "TrackedDetections":
        """The rows of one camera frame: the tracker's `tracked` boxes, each with its
        detection's presence and localised point (`points[t.detection_index]`)."""
        if not tracked:
            return cls.empty()
        n = len(tracked)
        index = [t.detection_index for t in tracked]
        return cls(np.full(n, stamp_ns, np.int64), np.array([camera] * n, object),
                   np.array([t.track_id for t in tracked], np.int64), np.array([t.label for t in tracked], object),
                   np.array([t.score for t in tracked], np.float64),
                   np.array([detections[i].presence for i in index], np.float64),
                   np.array([t.box for t in tracked], np.float64).reshape(n, 4),
                   np.asarray(points, np.float64)[index].reshape(n, 3), np.full(n, sync_ns, np.int64),
                   tuple(t.embedding for t in tracked) if keep_embeddings else ())

    @classmethod
    def concat(cls, parts: list["TrackedDetections"]) -> "TrackedDetections":
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty()
        keep = all(p.embedding for p in parts)
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls) if f.name != "embedding"),
                   embedding=tuple(e for p in parts for e in p.embedding) if keep else ())

    def __getitem__(self, mask: np.ndarray) -> "TrackedDetections":
        """The rows where the boolean `mask` holds."""
        mask = np.asarray(mask, bool)
        return TrackedDetections(*(getattr(self, f.name)[mask] for f in fields(self) if f.name != "embedding"),
                                 embedding=tuple(e for e, k in zip(self.embedding, mask) if k))

    def with_track_ids(self, ids: np.ndarray) -> "TrackedDetections":
        from dataclasses import replace
        return replace(self, track_id=np.asarray(ids, np.int64))


def resolve_tentative(rows: TrackedDetections, trackers: dict) -> TrackedDetections:
    """Rows of tentative tracks take the id their track was confirmed under; those of
    tracks that died tentative go."""
    ids = [trackers[c].resolve(int(t)) for c, t in zip(rows.camera, rows.track_id)]
    keep = np.array([i is not None for i in ids], bool)
    return rows.with_track_ids(np.array([-1 if i is None else i for i in ids], np.int64))[keep]


def drop_weak_tracks(rows: TrackedDetections, min_presence: float) -> TrackedDetections:
    """Without the rows of onion tracks whose mean presence (over the whole track, linked
    fragments together) is below `min_presence`; the detector sets it
    (`Detector.min_track_presence`), other labels are kept."""
    if min_presence <= 0 or not len(rows):
        return rows
    keys = list(zip(rows.camera, rows.track_id.tolist()))
    total: dict = defaultdict(float)
    count: dict = defaultdict(int)
    onion: dict = defaultdict(int)
    for key, p, label in zip(keys, rows.presence.tolist(), rows.label):
        total[key] += p
        count[key] += 1
        onion[key] += label in ONION_LABELS
    weak = {k for k in total if 2 * onion[k] > count[k] and total[k] / count[k] < min_presence}
    return rows[np.array([k not in weak for k in keys], bool)] if weak else rows


def stitch(rows: TrackedDetections, config: StitchConfig) -> TrackedDetections:
    """Each camera's track fragments linked, within a label group (`label_group`: an
    onion of either class continues as an onion, never as a glove)."""
    ids = rows.track_id.copy()
    stamps = rows.stamp_ns * 1e-9
    groups = np.array([label_group(label) for label in rows.label], object)
    for name in dict.fromkeys(rows.camera):
        r = np.flatnonzero(rows.camera == name)
        ids[r] = stitch_tracks(stamps[r], ids[r], rows.boxes[r], groups[r], [rows.embedding[i] for i in r], config)
    return rows.with_track_ids(ids)
