"""Multi-object tracking of detected boxes, one tracker per camera.

Written here (SORT and DeepSort are GPL): each track is a filterpy Kalman filter on
a constant-velocity box state [cx, cy, w, h, ċx, ċy, ẇ, ḣ] (pixels, pixels per
second, so dropped frames are handled by the stamps), with noise proportional to the
box size. A frame is associated in two rounds, each an optimal assignment (scipy's
Hungarian `linear_sum_assignment`) under gates:

1. tracks seen in the previous frame, by Mahalanobis distance of the detection to
   the predicted box (chi-square gate, 4 degrees of freedom), blended with the
   appearance distance;
2. every confirmed track still unmatched (lost for longer: a passer-by, a hand; or
   just now, its box jumping out of the tight gate) against what is left, by
   appearance first (the prediction has grown uncertain, and its gate with it), so an
   object that reappears gets its old identity instead of a new one.

A track is born tentative and confirmed after `min_hits` consecutive matches (so a
single false positive never gets an id); a tentative track that misses a frame
dies, a confirmed one after `max_age_s` without a match. Ids are given at
confirmation, counting from 1, unique within the tracker (per camera).

Online, a track's first `min_hits - 1` detections are never reported: nobody knew yet
that it was an object. Offline (a whole recording, as `hrcdata perceive` has it), they
can be: with `report_tentative`, tentative tracks are reported too, under provisional
negative ids, and `resolve(track_id)` tells afterwards which confirmed id each became
(None: it died tentative, a false positive or a flicker, and its rows are dropped).

Appearance: `hrcdata.detectors.appearance.colour_embedding` of the box crop, or any
embedding the detector supplies; each track keeps a gallery of its latest ones.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from hrcdata.detectors.appearance import colour_embedding, cosine_distance
from hrcdata.detectors.base import Detection  # noqa: F401  (re-exported: trackers take Detections)

CHI2_95_4DOF = 9.4877  # 95 % quantile of chi-square with 4 degrees of freedom
_INFEASIBLE = 1e6


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings (module docstring). Noise standard deviations are shares of the
    box height per second (velocity) or per measurement (position, size)."""

    min_hits: int = 3
    max_age_s: float = 3.0
    gate_chi2: float = CHI2_95_4DOF
    use_appearance: bool = True
    appearance_weight: float = 0.3       # share of the round-1 cost that is appearance
    appearance_gate: float = 0.35        # cosine distance above which two are not the same object
    lost_gate_chi2: float = 4 * CHI2_95_4DOF  # round 2: the predicted box may be well off
    gallery_size: int = 20
    # Box noise, shares of the box height (>= 1 px), of the centre and of width and height.
    # Not the detector's jitter alone: a partly hidden object's box (an arm passing in
    # front of an onion on the belt) shrinks and shifts from one frame to the next, and a
    # gate sized for jitter lost it (IDF1 with truth boxes on 4 development episodes of
    # the sorting cell, seed 300, with the re-acquisition below: 0.05 / 0.05 -> 0.863,
    # 0.15 / 0.3 -> 0.926; BENCHMARKS.md).
    measurement_std: float = 0.15
    size_std: float = 0.3
    velocity_std: float = 5.0            # change of velocity per sqrt(s), box heights/s: hands
                                         # carry onions at ~1 m/s (tools/bench_tracking.py: 0.5 lost them)
    initial_velocity_std: float = 2.0    # box heights per second

    def __post_init__(self):
        if self.min_hits < 1 or self.max_age_s <= 0 or self.gallery_size < 1:
            raise ValueError("min_hits >= 1, max_age_s > 0 and gallery_size >= 1 are required")
        if not 0 <= self.appearance_weight <= 1:
            raise ValueError(f"appearance_weight must be in [0, 1], got {self.appearance_weight}")


def _box_to_z(box) -> np.ndarray:
    u0, v0, u1, v1 = box
    return np.array([0.5 * (u0 + u1), 0.5 * (v0 + v1), u1 - u0, v1 - v0])


def _z_to_box(z) -> tuple[float, float, float, float]:
    cx, cy, w, h = (float(c) for c in z[:4])
    w, h = max(w, 1.0), max(h, 1.0)
    return (cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h)


class Track:
    """One object's Kalman filter, appearance gallery and bookkeeping."""

    def __init__(self, detection: Detection, embedding, stamp_s: float, config: TrackerConfig):
        self.config = config
        kf = KalmanFilter(dim_x=8, dim_z=4)
        kf.H = np.hstack([np.eye(4), np.zeros((4, 4))])
        self.kf = kf
        self._start(detection)
        self.id = 0                      # given at confirmation
        self.provisional = 0             # the negative id reported while tentative (report_tentative)
        self.hits = 1
        self.last_stamp_s = stamp_s      # last matched
        self.predicted_to_s = stamp_s    # the filter's time
        self.labels: Counter = Counter({detection.label: detection.score})
        self.gallery: deque = deque(maxlen=config.gallery_size)
        if embedding is not None:
            self.gallery.append(embedding)

    def _start(self, detection: Detection) -> None:
        """The filter at rest on the detection's box, with the birth uncertainty."""
        z = _box_to_z(detection.box)
        self.kf.x = np.concatenate([z, np.zeros(4)]).reshape(8, 1)
        size = max(z[3], 1.0)
        pos_std = max(self.config.measurement_std * size, 1.0)
        self.kf.P = np.diag([pos_std ** 2] * 4 + [(self.config.initial_velocity_std * size) ** 2] * 4)

    def reacquire(self, detection: Detection, embedding, stamp_s: float) -> None:
        """Matched again after being lost: the box restarts from the detection. The jump
        from where the filter had drifted is no velocity (updating would read one, and
        the next prediction would fly off and lose the object again)."""
        self._start(detection)
        self.hits += 1
        self.last_stamp_s = stamp_s
        self.labels[detection.label] += detection.score
        if embedding is not None:
            self.gallery.append(embedding)

    @property
    def confirmed(self) -> bool:
        return self.id > 0

    @property
    def label(self) -> str:
        """The label with the most detector confidence over the track's life."""
        return self.labels.most_common(1)[0][0]

    def _noise(self) -> tuple[np.ndarray, float]:
        size = max(float(self.kf.x[3, 0]), 1.0)
        r = max(self.config.measurement_std * size, 1.0) ** 2
        r_size = max(self.config.size_std * size, 1.0) ** 2
        return np.diag([r, r, r_size, r_size]), size

    def predict(self, stamp_s: float) -> None:
        dt = max(stamp_s - self.predicted_to_s, 0.0)
        self.predicted_to_s = stamp_s
        F = np.eye(8)
        F[:4, 4:] = np.eye(4) * dt
        _, size = self._noise()
        # Continuous white-noise acceleration: velocity diffuses by velocity_std·size per sqrt(s).
        q = (self.config.velocity_std * size) ** 2
        self.kf.F = F
        self.kf.Q = np.kron(np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]]), np.eye(4)) * q
        self.kf.predict()
        # A box cannot shrink through zero.
        self.kf.x[2:4, 0] = np.maximum(self.kf.x[2:4, 0], 1.0)

    def mahalanobis2(self, z: np.ndarray) -> float:
        R, _ = self._noise()
        S = self.kf.H @ self.kf.P @ self.kf.H.T + R
        d = z - (self.kf.H @ self.kf.x).ravel()
        return float(d @ np.linalg.solve(S, d))

    def update(self, detection: Detection, embedding, stamp_s: float) -> None:
        R, _ = self._noise()
        self.kf.update(_box_to_z(detection.box).reshape(4, 1), R=R)
        self.hits += 1
        self.last_stamp_s = stamp_s
        self.labels[detection.label] += detection.score
        if embedding is not None:
            self.gallery.append(embedding)

    @property
    def box(self) -> tuple[float, float, float, float]:
        return _z_to_box(self.kf.x.ravel())


@dataclass(frozen=True)
class TrackedDetection:
    """A detection of this frame that a confirmed track claimed."""

    track_id: int
    detection_index: int
    box: tuple[float, float, float, float]   # the detection's box
    label: str                               # the detection's label
    track_label: str                         # the track's label (most confident over its life)
    score: float
    confirmed: bool = True                   # False: a tentative track's provisional id (< 0)
    embedding: np.ndarray | None = field(default=None, repr=False, compare=False)  # the detection's appearance


@dataclass
class MultiObjectTracker:
    """Feed it one camera's detections frame by frame: `update(detections, stamp_ns, image)`.
    `report_tentative`: report tentative tracks too, under provisional ids (module docstring)."""

    config: TrackerConfig = field(default_factory=TrackerConfig)
    report_tentative: bool = False

    def __post_init__(self):
        self.tracks: list[Track] = []
        self._next_id = 1
        self._next_provisional = -1
        self._confirmed_as: dict[int, int] = {}   # provisional id -> confirmed id
        self._last_stamp_s: float | None = None

    def resolve(self, track_id: int) -> int | None:
        """The confirmed id a reported id stands for: itself when confirmed, the id its
        tentative track was confirmed under, None when it never was (so far)."""
        return track_id if track_id > 0 else self._confirmed_as.get(track_id)

    def _confirm(self, track: Track) -> None:
        track.id, self._next_id = self._next_id, self._next_id + 1
        if track.provisional:
            self._confirmed_as[track.provisional] = track.id

    def _reported(self, track: Track, j: int, detection: Detection, embedding) -> TrackedDetection | None:
        if not track.confirmed and not self.report_tentative:
            return None
        return TrackedDetection(track.id if track.confirmed else track.provisional, j, detection.box, detection.label,
                                track.label, detection.score, confirmed=track.confirmed, embedding=embedding)

    def _embeddings(self, detections, image):
        if not self.config.use_appearance:
            return [None] * len(detections)
        return [d.embedding if d.embedding is not None else (colour_embedding(image, d.box) if image is not None else None)
                for d in detections]

    def _cost(self, tracks, detections, embeddings, gate: float, appearance_first: bool) -> np.ndarray:
        cost = np.full((len(tracks), len(detections)), _INFEASIBLE)
        for i, track in enumerate(tracks):
            for j, det in enumerate(detections):
                d2 = track.mahalanobis2(_box_to_z(det.box))
                if d2 > gate:
                    continue
                motion = d2 / gate
                emb = embeddings[j]
                if emb is None or not track.gallery:
                    cost[i, j] = motion
                    continue
                appearance = cosine_distance(emb, np.asarray(track.gallery))
                if appearance > self.config.appearance_gate:
                    continue
                w = 0.8 if appearance_first else self.config.appearance_weight
                cost[i, j] = (1 - w) * motion + w * appearance / self.config.appearance_gate
        return cost

    @staticmethod
    def _assign(cost: np.ndarray) -> list[tuple[int, int]]:
        if cost.size == 0:
            return []
        rows, cols = linear_sum_assignment(cost)
        return [(r, c) for r, c in zip(rows, cols) if cost[r, c] < _INFEASIBLE]

    def update(self, detections: list[Detection], stamp_ns: int, image: np.ndarray | None = None) -> list[TrackedDetection]:
        """Associate this frame's detections; returns those claimed by confirmed tracks."""
        stamp_s = stamp_ns * 1e-9
        if self._last_stamp_s is not None and stamp_s <= self._last_stamp_s:
            raise ValueError(f"frame stamps must increase: {stamp_ns} ns after {self._last_stamp_s * 1e9:.0f} ns")
        embeddings = self._embeddings(detections, image)
        for track in self.tracks:
            track.predict(stamp_s)
        # Matched in the previous frame -> round 1; every confirmed track still unmatched
        # (lost for longer, or just now: its box jumped out of the tight gate) -> round 2.
        recent = [t for t in self.tracks if t.last_stamp_s == self._last_stamp_s]
        unmatched = list(range(len(detections)))
        matches: list[tuple[Track, int, bool]] = []
        for round_, gate, appearance_first in ((1, self.config.gate_chi2, False),
                                               (2, self.config.lost_gate_chi2, True)):
            if round_ == 1:
                tracks = recent
            else:
                claimed = {id(t) for t, _, _ in matches}
                tracks = [t for t in self.tracks if t.confirmed and id(t) not in claimed]
            if not tracks or not unmatched:
                continue
            dets = [detections[j] for j in unmatched]
            embs = [embeddings[j] for j in unmatched]
            pairs = self._assign(self._cost(tracks, dets, embs, gate, appearance_first))
            matches += [(tracks[r], unmatched[c], appearance_first) for r, c in pairs]
            taken = {unmatched[c] for _, c in pairs}
            unmatched = [j for j in unmatched if j not in taken]
        out = []
        matched_tracks = set()
        for track, j, was_lost in matches:
            if was_lost:
                track.reacquire(detections[j], embeddings[j], stamp_s)
            else:
                track.update(detections[j], embeddings[j], stamp_s)
            matched_tracks.add(id(track))
            if not track.confirmed and track.hits >= self.config.min_hits:
                self._confirm(track)
            reported = self._reported(track, j, detections[j], embeddings[j])
            if reported is not None:
                out.append(reported)
        # Tentative tracks die on their first miss; confirmed ones after max_age_s.
        self.tracks = [t for t in self.tracks if id(t) in matched_tracks
                       or (t.confirmed and stamp_s - t.last_stamp_s <= self.config.max_age_s)]
        for j in unmatched:
            track = Track(detections[j], embeddings[j], stamp_s, self.config)
            self.tracks.append(track)
            if self.config.min_hits <= 1:
                self._confirm(track)
            elif self.report_tentative:
                track.provisional, self._next_provisional = self._next_provisional, self._next_provisional - 1
            reported = self._reported(track, j, detections[j], embeddings[j])
            if reported is not None:
                out.append(reported)
        self._last_stamp_s = stamp_s
        return sorted(out, key=lambda o: o.detection_index)
