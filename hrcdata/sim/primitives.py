"""Motion primitives: an abstract action played as a list of timed hand segments.

A `Segment` moves the hand from where it is when the segment starts to a target pose
(fixed, or a function of the scene re-evaluated every tick, so a hand can follow an
onion on the belt) over `n_ticks`, with a smoothstep profile. A segment may wait
before it starts (`hold_while`), act on every tick (`on_tick`, e.g. release an onion
on entering a region) and on its end (`on_end`, e.g. close the gripper). A `Primitive`
plays its segments in order; a cell gives it the hand's pose and a function that moves
the body there. Any cell with a kinematic hand uses this engine.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


def smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass
class Segment:
    """Move the hand to a pose (a fixed vector or a function of the cell) in n ticks."""

    n_ticks: int
    target: Callable[[], np.ndarray] | np.ndarray
    on_end: Callable[[], None] | None = None
    on_tick: Callable[[], None] | None = None   # after the hand has moved, every tick
    hold_while: Callable[[], bool] | None = None  # not started while this holds (the hand waits)
    start: np.ndarray | None = None
    tick: int = 0

    def pose_now(self) -> np.ndarray:
        return np.asarray(self.target() if callable(self.target) else self.target, float)


@dataclass
class Primitive:
    """The segments of one abstract action, played in order."""

    action: int
    segments: list[Segment]
    decision_id: int
    segment: int = 0

    @property
    def done(self) -> bool:
        return self.segment >= len(self.segments)

    def append(self, segment: Segment) -> None:
        self.segments.append(segment)

    def advance(self, pose: np.ndarray, move_to: Callable[[np.ndarray], None]) -> None:
        """One tick: the current segment's next pose goes to `move_to` (which moves the
        body and records the pose); nothing happens while the segment is held."""
        if self.done:
            return
        seg = self.segments[self.segment]
        if seg.start is None:
            if seg.hold_while is not None and seg.hold_while():
                return
            seg.start = pose.copy()
        seg.tick += 1
        w = smoothstep(seg.tick / seg.n_ticks)
        move_to(seg.start + (seg.pose_now() - seg.start) * w)
        if seg.on_tick is not None:
            seg.on_tick()
        if seg.tick >= seg.n_ticks:
            self.segment += 1
            if seg.on_end is not None:
                seg.on_end()
