"""Typed labels of a sorting recording from its pixels and joints: the human's thumbs
gestures from the glove in the camera facing it, the robot's mode from its joint speeds.

The gestures (`GloveShapes`, `gesture_frames`). In each frame of the camera facing the
human (the rig's `faces: human`, the sorting cell's cam_robot) the glove's colour mask
(the classical detector's, `ClassicalDetector.glove_mask`) gives its largest blob; a
gesture is a fist with the thumb out, up or down (`thumb_direction`): of the blob's
rows, those at most `THUMB_WIDTH_SHARE` of the fist's width (its 80th-percentile row)
are the thumb's, and a thumb is a run of at least `THUMB_ROWS` such rows at the top of
the blob (up) or at its bottom (down) and a shorter one at the other end (at 320x240 in
the sorting cell the thumb is 2-3 px wide and 4-6 rows long, the fist 14-15 px wide, its
edge rows 5-8: development recording 9800). A frame shows a
gesture when that shape is seen and the glove (perception's hand position, the scene
frame's) lies in the gesture region the recording names (its `hrcdata.typed` record:
where the protocol has the human show it); a gesture is a run of at least `min_frames`
such frames, its direction the majority of theirs (short breaks of up to `max_gap`
frames, a frame the fist's shape was not resolved in, are bridged).

The robot's mode (`robot_speeds`, `step_modes`). A super-collaborative Panda's
motions take half as long as a collaborative one's; at its joint velocity limits the
fast segments are capped, so it spends much of its motion there. Per robot step, its
moving frames (arm joint speed norm over `MOVING_RAD_S`) are scored by the share whose
fastest joint is at `FAST_RAD_S` or more; a step with at least `min_moving` moving
frames is fast evidence when that share is at least `FAST_SHARE` (development run_task
episodes, seeds 20-31, 499 moving steps with the truth's segmentation: 0.968 of steps
right by this alone). The mode of every step is the most probable sequence of a two-state
chain (Viterbi) with switch probability `SWITCH` a step and evidence error `EVIDENCE_ERROR`
(a mode changes only by the robot's signal, so one step's evidence rarely overturns its
neighbours'); a step without motion takes its neighbours' mode.

Written against the rig and the recording only (no simulator, no ground truth): the
labels are 0/1 and ±1, the domain's names are the extraction's (`hrcdata.extraction.typed`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.rigs.spec import TYPED_RECORD

THUMB_WIDTH_SHARE = 0.3
THUMB_ROWS = 3
MOVING_RAD_S = 0.1
FAST_RAD_S = 2.1        # the Panda's slowest joint limit is 2.175 rad/s (panda.urdf)
FAST_SHARE = 0.3
SWITCH = 0.05
EVIDENCE_ERROR = 0.05
UP, DOWN, NONE = 1, -1, 0


@dataclass(frozen=True)
class GestureRegion:
    """Where the human shows its gestures: a sphere in the world frame."""

    centre: np.ndarray
    radius_m: float

    def contains(self, point) -> bool:
        return point is not None and float(np.linalg.norm(np.asarray(point, float) - self.centre)) <= self.radius_m


def typed_record(recording, where) -> dict:
    """The recording's `hrcdata.typed` record (its domain, types, gesture region), or one
    line: an untyped recording has no typed labels to give."""
    record = recording.metadata.get(TYPED_RECORD)
    if not record:
        raise BadInputError(f"{where}: not a typed recording (no {TYPED_RECORD} metadata record), so it has no "
                            f"gestures or robot modes to label; record one with `hrcdata record sorting --typed`, "
                            f"or extract without --typed")
    return record


def gesture_region(record: dict, where) -> GestureRegion:
    try:
        region = json.loads(record["gesture_region"])
        if region.get("frame", "world") != "world":
            raise ValueError(f"frame {region['frame']!r} (only world is read)")
        return GestureRegion(np.asarray(region["centre"], float).reshape(3), float(region["radius_m"]))
    except (KeyError, ValueError, TypeError) as err:
        raise BadInputError(f"{where}: the {TYPED_RECORD} record's gesture_region is unusable ({err})") from None


def thumb_direction(blob: np.ndarray) -> int:
    """UP, DOWN or NONE of one blob's mask (bool [h, w], cropped to it): module docstring."""
    widths = blob.sum(axis=1)
    widths = widths[widths > 0]
    if len(widths) < 2 * THUMB_ROWS + 2:
        return NONE
    fist = np.percentile(widths, 80)
    narrow = widths <= THUMB_WIDTH_SHARE * fist

    def run(flags):
        n = 0
        for f in flags:
            if not f:
                break
            n += 1
        return n

    top, bottom = run(narrow), run(narrow[::-1])
    if top >= THUMB_ROWS and bottom < THUMB_ROWS:
        return UP
    if bottom >= THUMB_ROWS and top < THUMB_ROWS:
        return DOWN
    return NONE


class GloveShapes:
    """Perception's per-frame hook: the thumb direction of the glove's largest blob in the
    camera facing the human, per synchronised frame (`direction`, by stamp)."""

    def __init__(self, camera: str, min_area_px: int = 12):
        from hrcdata.detectors.classical import ClassicalDetector

        self.camera, self.min_area_px = camera, min_area_px
        self._detector = ClassicalDetector()
        self.direction: dict[int, int] = {}

    def __call__(self, synced) -> None:
        import cv2

        frame = synced.frames.get(self.camera)
        if frame is None:
            return
        mask = self._detector.glove_mask(frame.color)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n < 2:
            self.direction[synced.stamp_ns] = NONE
            return
        k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        x, y, w, h, area = stats[k]
        if area < self.min_area_px:
            self.direction[synced.stamp_ns] = NONE
            return
        self.direction[synced.stamp_ns] = thumb_direction(labels[y:y + h, x:x + w] == k)


def gesture_frames(stamps, hands, directions: dict, region: GestureRegion, min_frames: int = 3,
                   max_gap: int = 2) -> np.ndarray:
    """[len(stamps)] UP / DOWN / NONE per frame: runs of frames whose glove is in the
    region with a thumb seen (module docstring). `hands`: the human's hand per frame
    (world frame, None unseen)."""
    n = len(stamps)
    inside = np.array([region.contains(h) for h in hands], bool)
    seen = np.array([directions.get(int(s), NONE) for s in stamps], np.int64) * inside
    out = np.zeros(n, np.int64)
    k = 0
    while k < n:
        if seen[k] == NONE:
            k += 1
            continue
        end, gap = k, 0
        j = k + 1
        while j < n and inside[j] and (seen[j] != NONE or gap < max_gap):
            gap = gap + 1 if seen[j] == NONE else 0
            if seen[j] != NONE:
                end = j
            j += 1
        votes = seen[k:end + 1]
        if end - k + 1 >= min_frames:
            out[k:end + 1] = UP if (votes == UP).sum() >= (votes == DOWN).sum() else DOWN
        k = end + 1
    return out


def robot_speeds(recording, stamps, rig) -> np.ndarray | None:
    """[len(stamps), 2] (speed norm, fastest joint speed) of the robot's arm joints (its
    /joint_states velocities without the gripper's) nearest each stamp; None without
    joint states."""
    gripper = set(rig.gripper_joints("robot"))
    times, rows = [], []
    for message in recording.joint_states():
        if not message.velocities:
            continue
        v = np.abs([vel for name, vel in zip(message.names, message.velocities) if name not in gripper])
        times.append(message.stamp_ns)
        rows.append((float(np.linalg.norm(v)), float(v.max()) if len(v) else 0.0))
    if not rows:
        return None
    times, rows = np.asarray(times, np.int64), np.asarray(rows, float)
    order = np.argsort(times)
    times, rows = times[order], rows[order]
    idx = np.clip(np.searchsorted(times, np.asarray(stamps, np.int64)), 0, len(times) - 1)
    prev = np.clip(idx - 1, 0, len(times) - 1)
    nearer = np.abs(times[prev] - stamps) < np.abs(times[idx] - stamps)
    return rows[np.where(nearer, prev, idx)]


def step_evidence(speeds: np.ndarray, spans, min_moving: int = 3) -> np.ndarray:
    """Per step (spans of frame indices, inclusive) 1 fast, 0 not fast, -1 no evidence."""
    out = np.full(len(spans), -1, np.int64)
    for i, (first, last) in enumerate(spans):
        s = speeds[first:last + 1]
        moving = s[s[:, 0] > MOVING_RAD_S]
        if len(moving) >= min_moving:
            out[i] = int(np.mean(moving[:, 1] >= FAST_RAD_S) >= FAST_SHARE)
    return out


def step_modes(evidence: np.ndarray, start_mode: int = 0) -> np.ndarray:
    """Viterbi over the two modes (module docstring): [len(evidence)] 0 / 1."""
    n = len(evidence)
    if n == 0:
        return np.zeros(0, np.int64)
    log_t = np.log(np.array([[1 - SWITCH, SWITCH], [SWITCH, 1 - SWITCH]]))
    def emit(e):
        if e < 0:
            return np.zeros(2)
        return np.log(np.where(np.arange(2) == e, 1 - EVIDENCE_ERROR, EVIDENCE_ERROR))
    score = np.log(np.where(np.arange(2) == start_mode, 1 - SWITCH, SWITCH)) + emit(evidence[0])
    back = np.zeros((n, 2), np.int64)
    for t in range(1, n):
        cand = score[:, None] + log_t
        back[t] = np.argmax(cand, axis=0)
        score = cand[back[t], np.arange(2)] + emit(evidence[t])
    path = np.zeros(n, np.int64)
    path[-1] = int(np.argmax(score))
    for t in range(n - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path
