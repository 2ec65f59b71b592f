"""Frame labels -> MDP steps, the way a human annotator collapses a video.

An abstract action (Pick, Inspect, ...) spans many frames; the dataset has one row per
decision. `collapse` turns one agent's per-frame labels into steps:

1. A step is a run of frames with the same action label. Runs shorter than
   `min_frames` (a label flickering for a frame or two) are not decisions: each is
   absorbed by the run before it (or the one after, at the start).
2. Frames whose action is unknown (the agent or its onion out of view, or confidence
   below the labeler's threshold: label -1) between two runs of the same action are
   part of that action if the stretch is shorter than the agent's median step (it
   went on unseen). Any other stretch of unknown frames of at least `min_frames`
   becomes occluded steps: as many as the stretch lasts in this agent's median step
   duration (at least one), because an annotator who cannot see the agent still knows
   roughly how long an action takes. Shorter unknown stretches are split between
   their neighbours.
Open teams and known decisions (both optional, for labelers that know them):
- a frame labelled `ABSENT` (state and action) has its agent outside the team: absent
  runs are steps of their own, never occluded ones and never absorbed into an action;
- where frames carry a `decision` (>= 0: the labeler segmented them into decisions,
  e.g. by a rig's motion timing), each decision's frames are one step as they are (rules
  1 and 2 do not apply: two decisions of one action in a row stay two steps); an unseen
  decision is an occluded step.

3. A step's state is the decision state: the most frequent known state label among
   its first `state_frames` frames (-1 when none is known there); its stamp is the
   stamp of its middle frame (the frame the step's ground truth is read at); its
   confidence the mean of its frames'. An occluded step has state and action -1.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Sequence

import numpy as np

UNKNOWN = -1
ABSENT = -2   # the agent is outside the team (open teams): not occluded, not a decision


@dataclass(frozen=True)
class FrameLabel:
    """One agent's label of one frame: flat local state and action (-1 unknown)."""

    stamp_ns: int
    state: int
    action: int
    confidence: float = 1.0
    decision: int = -1   # the decision the frame belongs to (-1: not known, runs cut where the action changes)
    team: int = -1       # the team id at the frame (open teams; -1: not known)


@dataclass(frozen=True)
class Step:
    first: int          # index of its first frame
    last: int           # index of its last frame (inclusive)
    stamp_ns: int       # stamp of its middle frame
    state: int          # decision state, -1 unknown
    action: int         # -1 for an occluded step
    confidence: float

    @property
    def occluded(self) -> bool:
        return self.state < 0


def _runs(actions: np.ndarray, decisions: np.ndarray | None = None) -> list[list[int]]:
    """[action, first, last] of each maximal run of equal labels (and, given, equal decisions)."""
    runs = []
    for i, a in enumerate(actions):
        if runs and runs[-1][0] == a and (decisions is None or decisions[i] == decisions[i - 1]):
            runs[-1][2] = i
        else:
            runs.append([int(a), i, i])
    return runs


def _absorb_short(runs: list[list[int]], min_frames: int, n: int) -> list[list[int]]:
    """Known runs shorter than min_frames join the run before them (at the start: the
    run after); equal neighbours then merge."""
    out: list[list[int]] = []
    carry = None  # first frame of short runs at the start, waiting for a run to join
    for action, first, last in runs:
        if carry is not None:
            first, carry = carry, None
        if action != UNKNOWN and last - first + 1 < min_frames:
            if out:
                out[-1][2] = last
            else:
                carry = first
            continue
        if out and out[-1][0] == action:
            out[-1][2] = last
        else:
            out.append([action, first, last])
    if carry is not None:  # nothing but flicker: one step of the most frequent label
        labels = [a for a, f, l in runs for _ in range(f, l + 1) if a != UNKNOWN]
        out.append([Counter(labels).most_common(1)[0][0] if labels else UNKNOWN, carry, n - 1])
    return out


def collapse(labels: Sequence[FrameLabel], min_frames: int = 3, state_frames: int = 3) -> list[Step]:
    """Steps of one agent's frame labels (module docstring)."""
    if min_frames < 1 or state_frames < 1:
        raise ValueError("min_frames and state_frames must be at least 1")
    if not labels:
        return []
    actions = np.array([f.action for f in labels], dtype=np.int64)
    decisions = np.array([f.decision for f in labels], dtype=np.int64)
    if (decisions >= 0).any():  # the labeler's own decisions: each is a run, however short
        return [_step(labels, first, last, action, state_frames) if action != ABSENT else
                Step(first, last, labels[(first + last) // 2].stamp_ns, ABSENT, ABSENT, 1.0)
                for action, first, last in _runs(actions, decisions)]
    merged = _absorb_short(_runs(actions), min_frames, len(labels))
    # 2. Unknown stretches: inside one action, between actions, or occluded steps.
    visible = [r[2] - r[1] + 1 for r in merged if r[0] != UNKNOWN]
    typical = float(np.median(visible)) if visible else float(min_frames)
    joined: list[list[int]] = []
    for k, run in enumerate(merged):
        if run[0] != UNKNOWN:
            if joined and joined[-1][0] == run[0]:
                joined[-1][2] = run[2]
            else:
                joined.append(run)
            continue
        before = joined[-1] if joined else None
        after = merged[k + 1] if k + 1 < len(merged) else None
        length = run[2] - run[1] + 1
        if before is not None and after is not None and before[0] == after[0] and length < typical:
            before[2] = run[2]  # the same action on both sides, briefly unseen: it went on
        elif length >= min_frames:
            joined.append(run)
        elif before is not None and after is not None:
            half = run[1] + length // 2
            before[2] = half - 1
            after[1] = half  # the short gap is split between its neighbours
        elif before is not None:
            before[2] = run[2]
        elif after is not None:
            after[1] = run[1]
        else:
            joined.append(run)
    steps = []
    for action, first, last in joined:
        if action == UNKNOWN:
            count = max(1, int(round((last - first + 1) / typical)))
            edges = np.linspace(first, last + 1, count + 1).round().astype(int)
            for a, b in zip(edges[:-1], edges[1:]):
                steps.append(_step(labels, int(a), int(b) - 1, UNKNOWN, state_frames))
        else:
            steps.append(_step(labels, first, last, action, state_frames))
    return steps


def _step(labels: Sequence[FrameLabel], first: int, last: int, action: int, state_frames: int) -> Step:
    middle = (first + last) // 2
    confidence = float(np.mean([labels[i].confidence for i in range(first, last + 1)]))
    if action == UNKNOWN:
        return Step(first, last, labels[middle].stamp_ns, UNKNOWN, UNKNOWN, 0.0)
    head = [labels[i].state for i in range(first, min(last + 1, first + state_frames)) if labels[i].state >= 0]
    state = Counter(head).most_common(1)[0][0] if head else UNKNOWN
    return Step(first, last, labels[middle].stamp_ns, state, action, confidence)
