"""Collision-free placement of rigid objects that are moved kinematically.

Nothing in the cells is simulated dynamically, so nothing stops one onion from being
put inside another: every placement asks first. `Placer` answers with PyBullet's
closest-point query (GJK) between the objects' collision shapes (for a mesh, its
convex hull, which contains the mesh: a clearance between hulls is at least the
clearance between the meshes; Bullet's collision margin makes the reported distance
~2 mm smaller than the true one, so a reported 0 still leaves a gap).

- `clearance(body, others)`: the smallest distance from `body` to the others;
- `free_spot(body, candidates, others, clearance)`: the first candidate pose at which
  the body keeps that clearance;
- `drop(body, position, orientation, others, floor_z)`: where a body let go at
  `position` comes to rest falling straight down onto a floor or the others
  (conservative advancement: each step falls by the current clearance, which can
  never close a gap, so the path down is collision-free too).

Bodies are `Placeable`: a uid, a pose to restore, and a bounding radius for a cheap
first test (a pair further apart than the sum of the radii cannot touch).
"""

from __future__ import annotations

from typing import Iterable, Protocol, Sequence

import numpy as np


class Placeable(Protocol):
    uid: int
    position: np.ndarray
    orientation: np.ndarray

    @property
    def bounding_radius(self) -> float: ...


class Placer:
    def __init__(self, pb, client: int, far: float = 0.5):
        self.pb, self.client, self.far = pb, client, float(far)

    def _set(self, body: Placeable, position, orientation) -> None:
        self.pb.resetBasePositionAndOrientation(body.uid, list(map(float, position)), list(map(float, orientation)),
                                                physicsClientId=self.client)

    def clearance_at(self, body: Placeable, position, orientation, others: Iterable[Placeable],
                     limit: float | None = None) -> float:
        """Smallest distance from `body` posed at (position, orientation) to `others`
        (at most `limit`, default the Placer's `far`); the body's pose is restored."""
        limit = self.far if limit is None else float(limit)
        position = np.asarray(position, float)
        best = limit
        near = [o for o in others if o is not body
                and np.linalg.norm(o.position - position) - o.bounding_radius - body.bounding_radius < best]
        if not near:
            return best
        self._set(body, position, orientation)
        try:
            for other in near:
                points = self.pb.getClosestPoints(body.uid, other.uid, best, linkIndexA=-1, linkIndexB=-1,
                                                  physicsClientId=self.client)
                if points:
                    best = min(best, min(p[8] for p in points))
        finally:
            self._set(body, body.position, body.orientation)
        return best

    def free_spot(self, body: Placeable, candidates: Sequence, others: Sequence[Placeable], clearance: float):
        """The first (position, orientation) of `candidates` where `body` keeps
        `clearance` from the others, or None."""
        for position, orientation in candidates:
            if self.clearance_at(body, position, orientation, others, limit=clearance + 1e-3) >= clearance:
                return np.asarray(position, float), np.asarray(orientation, float)
        return None

    def drop(self, body: Placeable, position, orientation, others: Sequence[Placeable], floor_z: float,
             tolerance: float = 5e-4, max_steps: int = 60) -> np.ndarray:
        """Resting position of `body` let go at `position` (orientation kept), falling
        along -z until within `tolerance` of the others or its centre at `floor_z`."""
        p = np.asarray(position, float).copy()
        # Let go inside something (it should not be): lift it out first.
        for _ in range(max_steps):
            gap = self.clearance_at(body, p, orientation, others)
            if gap >= 0.0:
                break
            p[2] += -gap + tolerance
        for _ in range(max_steps):
            gap = self.clearance_at(body, p, orientation, others)
            if p[2] - floor_z <= gap:  # the floor comes first: falling onto it cannot touch the others
                p[2] = floor_z
                break
            if gap <= tolerance:
                break
            p[2] -= gap - tolerance / 2
        return p


def spiral_offsets(step: float, rings: int) -> np.ndarray:
    """(dx, dy) offsets: the origin, then rings of points `step` apart, nearest first."""
    out = [(0.0, 0.0)]
    for r in range(1, rings + 1):
        n = 6 * r
        for k in range(n):
            a = 2 * np.pi * k / n
            out.append((r * step * np.cos(a), r * step * np.sin(a)))
    return np.array(out)
