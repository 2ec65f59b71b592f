"""Offline identity repair: linking the fragments of one object's track.

An online tracker must decide at each frame; an object hidden for longer than its
filter can coast (an onion behind the robot's arm, one carried off and put back), or
whose box jumps too far, comes back under a new id, and every frame of the second
fragment then counts against the identity metrics (IDF1). With the whole sequence at
hand, as `hrcdata perceive` has it, each fragment's end can be compared with every
later fragment's start knowing the motion on BOTH sides of the gap:

- a candidate link A -> B needs B to begin after A ends, within `max_gap_s`, with the
  same label group (an onion never continues as a glove);
- motion: A's end extrapolated forward and B's start backward, each by half the gap at
  its own velocity (least squares over its end's last `velocity_frames` frames), meet
  within `position_gate` box heights, widened by `speed_gate` box heights per second
  of gap (what an object may do while unseen);
- appearance: the mean colour embedding of A's last and B's first frames within
  `appearance_gate` (cosine distance; `detectors.appearance`);
- the links are one optimal assignment (scipy's Hungarian) of ends to starts, cost
  the normalised motion distance plus the appearance distance; each fragment gets at
  most one successor and one predecessor, chains take their first fragment's id.

Only fragments are joined: a track that follows the wrong object is not split here.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

_INFEASIBLE = 1e6


@dataclass(frozen=True)
class StitchConfig:
    max_gap_s: float = 6.0
    position_gate: float = 1.5        # box heights
    speed_gate: float = 2.0           # box heights per second of gap
    appearance_gate: float = 0.35     # cosine distance
    appearance_weight: float = 0.5    # share of the link cost that is appearance
    velocity_frames: int = 5
    end_frames: int = 5               # frames of each end whose embeddings are averaged

    def __post_init__(self):
        if self.max_gap_s <= 0 or self.position_gate <= 0 or self.speed_gate < 0:
            raise ValueError("max_gap_s and position_gate must be > 0, speed_gate >= 0")
        if not 0 <= self.appearance_weight <= 1:
            raise ValueError(f"appearance_weight must be in [0, 1], got {self.appearance_weight}")


@dataclass(frozen=True)
class _End:
    """One end of a fragment: its time, box centre and height, velocity, embedding."""

    t: float
    centre: np.ndarray
    height: float
    velocity: np.ndarray
    embedding: np.ndarray | None


def _end(t: np.ndarray, boxes: np.ndarray, embeddings: list, config: StitchConfig, last: bool) -> _End:
    k = slice(-config.velocity_frames, None) if last else slice(None, config.velocity_frames)
    tk, bk = t[k], boxes[k]
    centres = np.column_stack([(bk[:, 0] + bk[:, 2]) / 2, (bk[:, 1] + bk[:, 3]) / 2])
    if len(tk) >= 2 and np.ptp(tk) > 0:
        velocity = np.polyfit(tk - tk.mean(), centres, 1)[0]
    else:
        velocity = np.zeros(2)
    e = slice(-config.end_frames, None) if last else slice(None, config.end_frames)
    embs = [x for x in embeddings[e] if x is not None]
    emb = None
    if embs:
        mean = np.mean(embs, axis=0)
        emb = mean / max(np.linalg.norm(mean), 1e-12)
    i = -1 if last else 0
    height = max(float(np.median(bk[:, 3] - bk[:, 1])), 1.0)
    return _End(float(t[i]), centres[i], height, velocity, emb)


def _link_cost(end: _End, start: _End, config: StitchConfig) -> float | None:
    """The cost of continuing the fragment that ends at `end` with the one that starts at
    `start` (module docstring), None where the gates refuse it."""
    gap = start.t - end.t
    if gap <= 0 or gap > config.max_gap_s:
        return None
    height = 0.5 * (end.height + start.height)
    meet_a = end.centre + end.velocity * gap / 2
    meet_b = start.centre - start.velocity * gap / 2
    motion = float(np.linalg.norm(meet_a - meet_b)) / (height * (config.position_gate + config.speed_gate * gap))
    if motion > 1:
        return None
    appearance = 0.0
    if end.embedding is not None and start.embedding is not None:
        appearance = (1.0 - float(end.embedding @ start.embedding)) / config.appearance_gate
        if appearance > 1:
            return None
    w = config.appearance_weight
    return (1 - w) * motion + w * appearance


def _assign(links: dict[tuple[int, int], float]) -> dict[int, int]:
    """Fragment -> its successor: the optimal assignment of ends to starts over the
    candidate links, solved apart for each group of ends and starts the links connect
    (the same optimum as one assignment over all: no link joins two groups)."""
    parent: dict = {}

    def root(x):
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b in links:
        parent[root(("end", a))] = root(("start", b))
    groups: dict = {}
    for a, b in links:
        groups.setdefault(root(("end", a)), []).append((a, b))
    successor = {}
    for pairs in groups.values():
        ends = {a: i for i, a in enumerate(dict.fromkeys(a for a, _ in pairs))}
        starts = {b: j for j, b in enumerate(dict.fromkeys(b for _, b in pairs))}
        cost = np.full((len(ends), len(starts)), _INFEASIBLE)
        for a, b in pairs:
            cost[ends[a], starts[b]] = links[(a, b)]
        rows, cols = linear_sum_assignment(cost)
        end_of, start_of = list(ends), list(starts)
        successor.update({end_of[r]: start_of[c] for r, c in zip(rows, cols) if cost[r, c] < _INFEASIBLE})
    return successor


def stitch_tracks(stamps_s, track_ids, boxes, groups, embeddings=None,
                  config: StitchConfig = StitchConfig()) -> np.ndarray:
    """New track ids for one camera's rows (stamps in seconds, track ids, [n, 4] boxes,
    label groups, optional per-row embeddings): linked fragments share the id of the
    chain's first fragment; all other ids are kept."""
    stamps_s = np.asarray(stamps_s, float)
    track_ids = np.asarray(track_ids, np.int64)
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    groups = np.asarray(groups, object)
    embeddings = list(embeddings) if embeddings is not None else [None] * len(track_ids)
    order = np.lexsort((stamps_s, track_ids))          # by track, then by time
    ids_sorted = track_ids[order]
    unique, first = np.unique(ids_sorted, return_index=True)
    bounds = np.append(first, len(order))
    ids = unique.tolist()
    heads, tails, group_of = {}, {}, {}
    for tid, lo, hi in zip(ids, bounds[:-1], bounds[1:]):
        rows = order[lo:hi]
        embs = [embeddings[r] for r in rows]
        heads[tid] = _end(stamps_s[rows], boxes[rows], embs, config, last=False)
        tails[tid] = _end(stamps_s[rows], boxes[rows], embs, config, last=True)
        group_of[tid] = Counter(groups[rows].tolist()).most_common(1)[0][0]   # the track's majority
    # Candidate links: each end against the starts within max_gap_s after it (by time,
    # so an hour of fragments costs what its gaps hold, not the square of its length).
    by_start = sorted(ids, key=lambda tid: heads[tid].t)
    start_times = np.array([heads[tid].t for tid in by_start])
    links: dict[tuple[int, int], float] = {}
    for a in ids:
        end = tails[a]
        lo = int(np.searchsorted(start_times, end.t, side="right"))
        hi = int(np.searchsorted(start_times, end.t + config.max_gap_s, side="right"))
        for b in by_start[lo:hi]:
            if b != a and group_of[a] == group_of[b]:
                cost = _link_cost(end, heads[b], config)
                if cost is not None:
                    links[(a, b)] = cost
    successor = _assign(links)
    predecessor = {b: a for a, b in successor.items()}
    chain_id = {}
    for tid in ids:
        if tid in predecessor:
            continue
        k = tid
        while k is not None:
            chain_id[k] = tid
            k = successor.get(k)
    return np.array([chain_id[t] for t in track_ids.tolist()], np.int64)
