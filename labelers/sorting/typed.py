"""Typed labels of a sorting recording from its pixels and joints: the human's thumbs
gestures from the glove in the camera facing it, the robot's mode from its joint speeds.

The frame classes (a thumb up or down, a wrist signal) come from the learned classifiers
of `labelers.sorting.typed_nets` (extract's default) or from the rules below
(`thumb_direction`, `signal_frames`; `extract --typed-labeler rules`), which need no
training and are the networks' reference; the rest (a gesture's stay, the modes) is the
same for both.

The gestures (`GloveShapes`, `gesture_frames`). In each frame of the camera facing the
human (the rig's `faces: human`, the sorting cell's cam_robot) the glove's colour mask
(the classical detector's, `ClassicalDetector.glove_mask`) gives its largest blob; a
gesture is a fist with the thumb out, up or down (`thumb_direction`): of the blob's
rows, those at most `THUMB_WIDTH_SHARE` of the fist's width (its 80th-percentile row)
are the thumb's, and a thumb is a run of at least `THUMB_ROWS` such rows at the top of
the blob (up) or at its bottom (down) and a shorter one at the other end (at 320x240 in
the sorting cell the thumb is 2-3 px wide and 4-6 rows long, the fist 14-15 px wide, its
edge rows 5-8: development recording 9800). A gesture is a stay of the glove
(perception's hand position, the scene frame's) in the gesture region the recording names
(its `hrcdata.typed` record: where the protocol has the human show it, away from every
work pose) of at least `DWELL_FRAMES` frames; its direction is the thumb's majority where
the thumb is seen in at least `min_frames` of its frames, else the one that says
something new, the opposite of the gesture before (the domain's expert signals each
change of its type once, and its types alternate): a hand that gestures round a held
onion keeps its fingers round it, which hide the thumb from the camera (held-out seeds
9910: 5 of the 6 gestures made holding an onion had no thumb seen; all 8 made with an
empty hand did).

The robot's signals and mode (`robot_velocities`, `signal_frames`, `step_modes`). The
robot signals SpeedUp / SlowDown with a gesture of its own: the arm still, the gripper
turned about its own axis and back, one way or the other (the typed cell's). In the arm's
/joint_states velocities a signal is a motion between still frames (every joint under
`STILL_RAD_S`) of `SIGNAL_FRAMES` frames in which the last arm joint (the wrist's turn)
is `WRIST_DOMINANCE` times faster than any other on most frames and turns out by
`SIGNAL_TURN_RAD` and back; its direction says which (development run_task episodes,
seeds 40-51: 57 of 62 signals found, none in the wrong direction, none where there was
none; an Inspect also turns the wrist, but further and with the arm). A
super-collaborative Panda's motions take half as long as a collaborative one's; at its
joint velocity limits the fast segments are capped, so it spends much of its motion
there. Per robot step, its moving frames (speed norm over `MOVING_RAD_S`) are scored by
the share whose fastest joint is at `FAST_RAD_S` or more; a step with at least
`min_moving` moving frames is fast evidence when that share is at least `FAST_SHARE`
(development run_task episodes, seeds 20-31, 499 moving steps with the truth's
segmentation: 0.968 of steps right by this alone). The mode of every step is the most
probable sequence of a two-state chain (Viterbi): a signal step is taken in the mode it
leaves and switches it; without one the mode changes with probability `SWITCH` a step (a
signal missed), and the speed evidence errs with `EVIDENCE_ERROR`; a step without motion
takes its neighbours' mode.

Written against the rig and the recording only (no simulator, no ground truth): the
labels are 0/1 and ±1, the domain's names are the extraction's (`hrcdata.extraction.typed`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.labelers.steps import _runs
from hrcdata.rigs.spec import TYPED_RECORD

THUMB_WIDTH_SHARE = 0.3
THUMB_ROWS = 3
MOVING_RAD_S = 0.1
FAST_RAD_S = 2.1        # the Panda's slowest joint limit is 2.175 rad/s (panda.urdf)
FAST_SHARE = 0.3
SWITCH = 0.01         # a change of mode without a signal seen (a missed one)
EVIDENCE_ERROR = 0.05
UP, DOWN, NONE = 1, -1, 0
STILL_RAD_S = 0.15            # every arm joint slower than this: the arm holds still
SIGNAL_FRAMES = (3, 12)       # a signal's motion, still frame to still frame
WRIST_DOMINANCE = 1.5         # the wrist's turn this many times any other joint's speed
SIGNAL_TURN_RAD = (0.25, 1.0)  # how far the gripper turns out before it turns back
DWELL_FRAMES = 5              # a stay in the gesture region this long is a gesture (a hold lasts 10-19)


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


def largest_blob(mask: np.ndarray, min_area_px: int) -> tuple[np.ndarray, tuple[int, int, int, int]] | None:
    """(bool mask of the largest 8-connected component of `mask`, its box (x, y, w, h)),
    or None where it has none of at least `min_area_px` pixels: the glove's blob."""
    import cv2

    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h, area = (int(v) for v in stats[k])
    return (labels == k, (x, y, w, h)) if area >= min_area_px else None


class GloveShapes:
    """Perception's per-frame hook: the thumb direction of the glove's largest blob in the
    camera facing the human, per synchronised frame (`directions()`, by stamp), from the
    learned gesture classifier `nets` (`labelers.sorting.typed_nets.TypedNets`: its crop
    of the blob, classified in batches) or, without one, from the shape rule
    (`thumb_direction`)."""

    BATCH = 256  # crops classified together (a long recording's crops are not all kept)

    def __init__(self, camera: str, min_area_px: int = 12, nets=None):
        from hrcdata.detectors.classical import ClassicalDetector

        self.camera, self.min_area_px, self.nets = camera, min_area_px, nets
        self._detector = ClassicalDetector()
        self._direction: dict[int, int] = {}
        self._crops: list[np.ndarray] = []
        self._crop_stamps: list[int] = []

    def __call__(self, synced) -> None:
        frame = synced.frames.get(self.camera)
        if frame is None:
            return
        found = largest_blob(self._detector.glove_mask(frame.color), self.min_area_px)
        if found is None:
            self._direction[synced.stamp_ns] = NONE
        elif self.nets is None:
            blob, (x, y, w, h) = found
            self._direction[synced.stamp_ns] = thumb_direction(blob[y:y + h, x:x + w])
        else:
            from hrcdata.labelers.sorting.typed_nets import glove_crop
            self._crops.append(glove_crop(frame.color, *found))
            self._crop_stamps.append(synced.stamp_ns)
            if len(self._crops) >= self.BATCH:
                self._classify()

    def directions(self) -> dict[int, int]:
        """UP / DOWN / NONE by stamp of every frame seen so far."""
        self._classify()
        return self._direction

    def _classify(self) -> None:
        if self._crops:
            self._direction.update(zip(self._crop_stamps, (int(v) for v in self.nets.gestures(np.stack(self._crops)))))
            self._crops, self._crop_stamps = [], []


def gesture_frames(stamps, hands, directions: dict, region: GestureRegion, min_frames: int = 3,
                   max_gap: int = 2, dwell_frames: int = DWELL_FRAMES) -> np.ndarray:
    """[len(stamps)] UP / DOWN / NONE per frame (module docstring): each stay of the
    glove in the gesture region of at least `dwell_frames` frames (breaks of up to
    `max_gap` frames, the glove unseen or localised outside, bridged) is a gesture, its
    direction the thumb's where at least `min_frames` of its frames show one (their
    majority), else the opposite of the gesture before it (the first: DOWN). `hands`: the
    human's hand per frame (world frame, None unseen)."""
    n = len(stamps)
    inside = np.array([region.contains(h) for h in hands], bool)
    thumb = np.array([directions.get(int(s), NONE) for s in stamps], np.int64) * inside
    out = np.zeros(n, np.int64)
    previous = UP  # the human starts unfatigued: its first gesture says it has tired
    k = 0
    while k < n:
        if not inside[k]:
            k += 1
            continue
        end, gap, j = k, 0, k + 1
        while j < n and (inside[j] or gap < max_gap):
            gap = 0 if inside[j] else gap + 1
            end = j if inside[j] else end
            j += 1
        if end - k + 1 >= dwell_frames:
            ups, downs = int((thumb[k:end + 1] == UP).sum()), int((thumb[k:end + 1] == DOWN).sum())
            if max(ups, downs) >= min_frames:
                previous = UP if ups >= downs else DOWN
            else:  # the thumb not resolved (fingers round a held onion hide it): what says something new
                previous = -previous
            out[k:end + 1] = previous
        k = end + 1
    return out


def arm_velocities(message, gripper: set) -> list[float]:
    """One /joint_states message's arm joint velocities: the gripper's joints left out, in
    their order there (the last the wrist's turn)."""
    return [vel for name, vel in zip(message.names, message.velocities) if name not in gripper]


def robot_velocities(recording, stamps, rig) -> np.ndarray | None:
    """[len(stamps), J] the robot's arm joint velocities (`arm_velocities`) nearest each
    stamp; None without joint states."""
    from hrcdata.perception.proprioception import nearest_indices

    gripper = set(rig.gripper_joints("robot"))
    times, rows = [], []
    for message in recording.joint_states():
        if not message.velocities:
            continue
        times.append(message.stamp_ns)
        rows.append(arm_velocities(message, gripper))
    if not rows or len({len(r) for r in rows}) != 1:
        return None
    times, rows = np.asarray(times, np.int64), np.asarray(rows, float)
    order = np.argsort(times)
    return rows[order][nearest_indices(times[order], stamps)]


def speeds(velocities: np.ndarray) -> np.ndarray:
    """[n, 2] (speed norm, fastest joint speed) of arm joint velocities [n, J]."""
    v = np.abs(velocities)
    return np.stack([np.linalg.norm(v, axis=1), v.max(axis=1)], axis=1)


def signal_frames(velocities: np.ndarray, fps: float) -> np.ndarray:
    """[n] UP (SpeedUp), DOWN (SlowDown) or NONE per frame: the robot's signals in its
    arm joint velocities [n, J] (module docstring)."""
    n = len(velocities)
    out = np.zeros(n, np.int64)
    moving = np.abs(velocities).max(axis=1) >= STILL_RAD_S
    wrist, others = np.abs(velocities[:, -1]), np.abs(velocities[:, :-1]).max(axis=1)
    for is_moving, k, end in _runs(moving.astype(np.int64)):
        if not is_moving:
            continue
        turned = np.cumsum(velocities[k:end + 1, -1]) / fps
        peak = turned[int(np.argmax(np.abs(turned)))]
        if (SIGNAL_FRAMES[0] <= end - k + 1 <= SIGNAL_FRAMES[1]
                and np.mean(wrist[k:end + 1] >= WRIST_DOMINANCE * others[k:end + 1]) >= 0.7
                and SIGNAL_TURN_RAD[0] <= abs(peak) <= SIGNAL_TURN_RAD[1] and abs(turned[-1]) <= 0.3 * abs(peak)):
            out[k:end + 1] = UP if peak > 0 else DOWN
    return out


def step_evidence(speeds: np.ndarray, spans, min_moving: int = 3) -> np.ndarray:
    """Per step (spans of frame indices, inclusive) 1 fast, 0 not fast, -1 no evidence."""
    out = np.full(len(spans), -1, np.int64)
    for i, (first, last) in enumerate(spans):
        s = speeds[first:last + 1]
        moving = s[s[:, 0] > MOVING_RAD_S]
        if len(moving) >= min_moving:
            out[i] = int(np.mean(moving[:, 1] >= FAST_RAD_S) >= FAST_SHARE)
    return out


def step_modes(evidence: np.ndarray, signals: np.ndarray | None = None, start_mode: int = 0) -> np.ndarray:
    """[len(evidence)] 0 / 1: the most probable mode per step (Viterbi, module docstring)
    from each step's speed evidence (1 fast, 0 not, -1 none) and its signal (UP: a
    SpeedUp, taken in mode 0, after which the mode is 1; DOWN: a SlowDown; NONE)."""
    n = len(evidence)
    if n == 0:
        return np.zeros(0, np.int64)
    signals = np.zeros(n, np.int64) if signals is None else np.asarray(signals, np.int64)
    never = -1e9
    sticky = np.log(np.array([[1 - SWITCH, SWITCH], [SWITCH, 1 - SWITCH]]))
    forced = {UP: np.array([[never, 0.0], [never, 0.0]]), DOWN: np.array([[0.0, never], [0.0, never]])}

    def emit(t):
        e = evidence[t]
        out = np.zeros(2) if e < 0 else np.log(np.where(np.arange(2) == e, 1 - EVIDENCE_ERROR, EVIDENCE_ERROR))
        if signals[t] == UP:
            out[1] = never
        elif signals[t] == DOWN:
            out[0] = never
        return out

    score = np.log(np.where(np.arange(2) == start_mode, 1 - SWITCH, SWITCH)) + emit(0)
    back = np.zeros((n, 2), np.int64)
    for t in range(1, n):
        cand = score[:, None] + forced.get(int(signals[t - 1]), sticky)
        back[t] = np.argmax(cand, axis=0)
        score = cand[back[t], np.arange(2)] + emit(t)
    path = np.zeros(n, np.int64)
    path[-1] = int(np.argmax(score))
    for t in range(n - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path
