"""Pair colour and depth frames of several cameras by their header stamps.

For each frame of the reference camera's colour stream, every other camera's colour
frame and every camera's depth frame are paired by best match: a frame pairs with an
anchor (the reference frame for colour, its own camera's colour frame for depth) only
if each is the other's nearest in stamp (a mutual nearest neighbour, ties going to the
earlier frame) and they lie within the sync tolerance. So each frame is used at most
once, and a frame that lies nearer to the next anchor is kept for that one rather than
taken by whichever anchor comes first. Messages arrive in log-time order and are held
only until every stream has moved past the anchor, so memory stays flat.

The tolerance defaults to half the period of the slowest image stream (a frame can be
at most half a period from its nearest partner); `PairingStats` records every pair's
skew and, when nothing pairs, the smallest skew seen.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np

# A stream that has not caught up this far behind the newest image is taken as
# stalled (a camera that stopped), so the others are not held back for ever.
MAX_STREAM_LAG_NS = 2 * 10**9
# Frame period assumed where no stream has two frames: the slowest rate RGB-D drivers
# offer (6 Hz), so lone frames of one capture still pair.
FALLBACK_PERIOD_NS = 1_000_000_000 // 6


def median_period_ns(stamps: list[int]) -> int | None:
    """Median step of distinct stamps, or None with fewer than two."""
    steps = np.diff(sorted(set(stamps)))
    return int(np.median(steps)) if len(steps) else None


def default_tolerance_ns(periods: list[int | None]) -> int:
    """Half the slowest stream's period (FALLBACK_PERIOD_NS where none is known)."""
    known = [p for p in periods if p]
    return (max(known) if known else FALLBACK_PERIOD_NS) // 2


@dataclass
class PairingStats:
    """Skews of the pairs made (ns): depth stamp - colour stamp per camera, and each
    other camera's colour stamp - the reference stamp."""

    depth_skews_ns: dict[str, list[int]] = field(default_factory=dict)
    camera_skews_ns: dict[str, list[int]] = field(default_factory=dict)
    reference_frames: int = 0
    paired_frames: int = 0
    closest_miss_ns: int | None = None  # smallest skew of a pair that fell outside the tolerance
    closest_miss: str = ""

    @property
    def unmatched_frames(self) -> int:
        return self.reference_frames - self.paired_frames

    def miss(self, skew_ns: int, what: str) -> None:
        if self.closest_miss_ns is None or abs(skew_ns) < self.closest_miss_ns:
            self.closest_miss_ns, self.closest_miss = abs(skew_ns), what


@dataclass(frozen=True)
class _Anchor:
    stamp: int
    previous: int | None
    following: int | None


class FramePairer:
    """Feed image messages with `add`; it yields (reference stamp, {camera: (colour,
    depth)}) for every reference frame all cameras could be paired for."""

    def __init__(self, cameras: list[tuple[str, str, str]], reference: str, tolerance_ns: int):
        self.cameras = cameras  # (name, colour topic, depth topic)
        self.reference = reference
        self.tolerance_ns = int(tolerance_ns)
        self._ref_topic = next(c for name, c, _ in cameras if name == reference)
        self._topics = [t for _, c, d in cameras for t in (c, d)]
        self._queues: dict[str, deque] = {t: deque() for t in self._topics}
        self._last_popped: dict[str, int | None] = dict.fromkeys(self._topics)
        self._newest = -1
        self.stats = PairingStats({n: [] for n, _, _ in cameras}, {n: [] for n, _, _ in cameras if n != reference})

    def add(self, topic: str, stamp: int, message: Any) -> Iterator[tuple[int, dict[str, tuple[Any, Any]]]]:
        queue = self._queues[topic]
        if queue and stamp < queue[-1][0]:  # a stamp out of order within its topic
            keys = [s for s, _ in queue]
            queue.insert(bisect.bisect_right(keys, stamp), (stamp, message))
        else:
            queue.append((stamp, message))
        self._newest = max(self._newest, stamp)
        yield from self._ready(ended=False)

    def finish(self) -> Iterator[tuple[int, dict[str, tuple[Any, Any]]]]:
        yield from self._ready(ended=True)

    # -- pairing
    def _settled(self, topic: str, limit: int, ended: bool) -> bool:
        queue = self._queues[topic]
        return ended or (bool(queue) and queue[-1][0] > limit) or self._newest > limit + MAX_STREAM_LAG_NS

    def _ready(self, ended: bool) -> Iterator[tuple[int, dict[str, tuple[Any, Any]]]]:
        ref_queue, tol = self._queues[self._ref_topic], self.tolerance_ns
        while ref_queue:
            stamp = ref_queue[0][0]
            # Pairing the reference frame needs its neighbours and every stream up to
            # 3 tolerances ahead (colour within 1, its depth within 1 more, and that
            # depth's other nearest colour within 1 more).
            if not all(self._settled(t, stamp + 3 * tol, ended) for t in self._topics):
                return
            if len(ref_queue) < 2 and not (ended or self._newest > stamp + MAX_STREAM_LAG_NS):
                return
            pairs = self._pair_reference()
            if pairs is not None:
                yield stamp, pairs

    def _pair_reference(self) -> dict[str, tuple[Any, Any]] | None:
        ref_queue = self._queues[self._ref_topic]
        ref_stamp, ref_message = ref_queue[0]
        anchor = _Anchor(ref_stamp, self._last_popped[self._ref_topic], ref_queue[1][0] if len(ref_queue) > 1 else None)
        self._pop_through(self._ref_topic, 0)
        self.stats.reference_frames += 1
        pairs: dict[str, tuple[Any, Any]] = {}
        skews: list[tuple[str, int, int | None]] = []
        complete = True
        for name, color_topic, depth_topic in self.cameras:
            if color_topic == self._ref_topic:
                color, color_anchor = ref_message, anchor
            else:
                found = self._match(color_topic, anchor, f"{name} colour")
                if found is None:
                    complete = False
                    continue
                color, color_anchor = found
            found = self._match(depth_topic, color_anchor, f"{name} depth")
            if found is None:
                complete = False
                continue
            depth, depth_anchor = found
            pairs[name] = (color, depth)
            skews.append((name, depth_anchor.stamp - color_anchor.stamp, None if color_topic == self._ref_topic else color_anchor.stamp - ref_stamp))
        self._drop_stale(ref_stamp)
        if not complete:
            return None
        self.stats.paired_frames += 1
        for name, depth_skew, camera_skew in skews:
            self.stats.depth_skews_ns[name].append(depth_skew)
            if camera_skew is not None:
                self.stats.camera_skews_ns[name].append(camera_skew)
        return pairs

    def _match(self, topic: str, anchor: _Anchor, what: str) -> tuple[Any, _Anchor] | None:
        """The frame of `topic` mutually nearest to `anchor` within the tolerance (it and
        the frames before it are then consumed), with its own neighbours."""
        queue = self._queues[topic]
        if not queue:
            return None
        stamps = [s for s, _ in queue]
        i = bisect.bisect_left(stamps, anchor.stamp)
        candidates = [j for j in (i - 1, i) if 0 <= j < len(stamps)]
        best = min(candidates, key=lambda j: (abs(stamps[j] - anchor.stamp), j))
        stamp = stamps[best]
        skew = stamp - anchor.stamp
        distance = abs(skew)
        nearest_to_anchor = (anchor.previous is None or distance < abs(stamp - anchor.previous)) and (
            anchor.following is None or distance <= abs(stamp - anchor.following)
        )
        if distance > self.tolerance_ns or not nearest_to_anchor:
            if nearest_to_anchor:
                self.stats.miss(skew, f"{what} {skew / 1e6:+.1f} ms from its partner")
            return None
        previous = stamps[best - 1] if best > 0 else self._last_popped[topic]
        following = stamps[best + 1] if best + 1 < len(stamps) else None
        message = queue[best][1]
        self._pop_through(topic, best)
        return message, _Anchor(stamp, previous, following)

    def _pop_through(self, topic: str, index: int) -> None:
        queue = self._queues[topic]
        for _ in range(index + 1):
            self._last_popped[topic] = queue.popleft()[0]

    def _drop_stale(self, ref_stamp: int) -> None:
        """Frames too old to pair with any later reference frame (or its colour frames)."""
        limit = ref_stamp - 2 * self.tolerance_ns
        for topic in self._topics:
            queue = self._queues[topic]
            while queue and queue[0][0] < limit:
                self._last_popped[topic] = queue.popleft()[0]


def skew_summary_ms(skews_ns: list[int]) -> dict[str, float] | None:
    """Median and largest absolute skew (ms) of a list of pair skews, None if empty."""
    if not skews_ns:
        return None
    values = np.abs(np.asarray(skews_ns, dtype=float)) / 1e6
    return {"median_ms": float(np.median(values)), "max_ms": float(values.max())}
