"""Things that get between a camera and the work: a person walking past.

`Walker` is a person from primitives (torso, head, neck, two-segment arms and legs)
with a walking gait: legs swing from the hip with the knee bending in the swing
phase, arms swing opposite. `Passerby` plans, from its own seeded stream, walks along
corridors across the views of the cameras it may cross (Poisson arrivals at
`rate_per_min`, speed 0.9-1.4 m/s), and places the walker for any time; between
walks it waits far out of every view. `guarantee_crossings(t0, t1, n)` adds walks so
that at least n pass the middle of a camera's view within [t0, t1].

A corridor is a straight line on the floor (y = const, from x0 to x1) that keeps a
walker clear of the cell's furniture; each crossable camera has one, given by the
cell. A camera can be crossed only if it looks at least partly sideways.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from hrcdata.sim.camera import CameraSpec

_PARKED = np.array([30.0, 30.0, -10.0])


def can_be_crossed(spec: CameraSpec) -> bool:
    """Whether a person can walk across this camera's view (it looks partly sideways)."""
    forward = np.subtract(spec.target, spec.eye)
    return bool(np.linalg.norm(forward[:2]) > 1e-6)


@dataclass(frozen=True)
class Corridor:
    """Where a passer-by may walk: along x from x_range[0] to x_range[1], at a y in y_range."""

    x_range: tuple[float, float]
    y_range: tuple[float, float]


def _capsule_between(a: np.ndarray, b: np.ndarray) -> tuple[list, tuple]:
    """Centre and quaternion of a z-axis capsule from a to b."""
    d = b - a
    n = np.linalg.norm(d)
    d = d / max(n, 1e-9)
    axis = np.array([-d[1], d[0], 0.0])  # z x d
    s = np.linalg.norm(axis)
    if s < 1e-9:
        q = (0.0, 0.0, 0.0, 1.0) if d[2] > 0 else (1.0, 0.0, 0.0, 0.0)
    else:
        angle = np.arctan2(s, d[2])
        q = tuple(np.r_[axis / s * np.sin(angle / 2), np.cos(angle / 2)])
    return ((a + b) / 2).tolist(), q


class Walker:
    """A person-shaped body from primitives; `place(position, yaw, phase)` poses it."""

    THIGH, SHIN, UPPER_ARM, FOREARM = 0.44, 0.44, 0.30, 0.28
    HIP_HEIGHT = 0.90

    def __init__(self, pb, rng: np.random.Generator):
        self.pb = pb
        shirt = [*rng.uniform(0.1, 0.9, size=3), 1.0]
        trousers = [*rng.uniform(0.05, 0.45, size=3), 1.0]
        skin = [*(np.array([0.85, 0.66, 0.52]) * rng.uniform(0.55, 1.05)), 1.0]
        self.height_scale = float(rng.uniform(0.92, 1.08))

        def body(shape, color, **kw):
            vis = pb.createVisualShape(shape, rgbaColor=color, specularColor=[0.05] * 3, **kw)
            return pb.createMultiBody(0, -1, vis, _PARKED.tolist())

        k = self.height_scale
        self.torso = body(pb.GEOM_BOX, shirt, halfExtents=[0.11 * k, 0.19 * k, 0.28 * k])
        self.neck = body(pb.GEOM_CAPSULE, skin, radius=0.05 * k, length=0.06 * k)
        self.head = body(pb.GEOM_SPHERE, skin, radius=0.105 * k)
        self.thighs = [body(pb.GEOM_CAPSULE, trousers, radius=0.07 * k, length=self.THIGH * k - 0.1) for _ in range(2)]
        self.shins = [body(pb.GEOM_CAPSULE, trousers, radius=0.055 * k, length=self.SHIN * k - 0.08) for _ in range(2)]
        self.upper_arms = [body(pb.GEOM_CAPSULE, shirt, radius=0.045 * k, length=self.UPPER_ARM * k - 0.06)
                           for _ in range(2)]
        self.forearms = [body(pb.GEOM_CAPSULE, skin, radius=0.037 * k, length=self.FOREARM * k - 0.05) for _ in range(2)]
        self.uids = (self.torso, self.neck, self.head, *self.thighs, *self.shins, *self.upper_arms, *self.forearms)
        self.points: dict[str, np.ndarray] = {}  # where its joints are (world), as last placed

    def park(self) -> None:
        for uid in self.uids:
            self.pb.resetBasePositionAndOrientation(uid, _PARKED.tolist(), [0, 0, 0, 1])

    def place(self, position, yaw: float, phase: float) -> None:
        """Feet centre at `position` (z = 0 on the floor), facing `yaw`, gait `phase` (rad)."""
        pb, k = self.pb, self.height_scale
        c, s = np.cos(yaw), np.sin(yaw)
        fwd, left, up = np.array([c, s, 0.0]), np.array([-s, c, 0.0]), np.array([0.0, 0.0, 1.0])
        base = np.asarray(position, float)
        hip = base + up * (self.HIP_HEIGHT * k + 0.015 * np.cos(2 * phase))  # bobbing twice a stride
        yaw_q = (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
        chest = hip + up * 0.28 * k
        pb.resetBasePositionAndOrientation(self.torso, (chest + up * 0.0).tolist(), yaw_q)
        neck_base = hip + up * 0.56 * k
        pb.resetBasePositionAndOrientation(self.neck, (neck_base + up * 0.04 * k).tolist(), yaw_q)
        pb.resetBasePositionAndOrientation(self.head, (neck_base + up * 0.17 * k).tolist(), yaw_q)
        self.points = {"hip": hip, "neck": neck_base, "head_top": neck_base + up * (0.17 + 0.105) * k}
        for side, sign in ((0, 1.0), (1, -1.0)):
            swing = 0.42 * np.sin(phase + side * np.pi)         # hip flexion
            knee = 0.55 * max(0.0, np.sin(phase + side * np.pi + 0.9))  # bends while the leg swings forward
            h = hip + left * sign * 0.1 * k
            thigh_dir = -up * np.cos(swing) + fwd * np.sin(swing)
            knee_p = h + thigh_dir * self.THIGH * k
            shin_dir = -up * np.cos(swing - knee) + fwd * np.sin(swing - knee)
            ankle = knee_p + shin_dir * self.SHIN * k
            self.points.update({f"knee_{side}": knee_p, f"ankle_{side}": ankle})
            for uid, a, b in ((self.thighs[side], h, knee_p), (self.shins[side], knee_p, ankle)):
                centre, q = _capsule_between(a, b)
                pb.resetBasePositionAndOrientation(uid, centre, q)
            arm_swing = -0.35 * np.sin(phase + side * np.pi)
            shoulder = hip + up * 0.5 * k + left * sign * 0.23 * k
            arm_dir = -up * np.cos(arm_swing) + fwd * np.sin(arm_swing)
            elbow = shoulder + arm_dir * self.UPPER_ARM * k
            fore_dir = -up * np.cos(arm_swing + 0.25) + fwd * np.sin(arm_swing + 0.25)
            wrist = elbow + fore_dir * self.FOREARM * k
            self.points.update({f"elbow_{side}": elbow, f"wrist_{side}": wrist})
            for uid, a, b in ((self.upper_arms[side], shoulder, elbow), (self.forearms[side], elbow, wrist)):
                centre, q = _capsule_between(a, b)
                pb.resetBasePositionAndOrientation(uid, centre, q)


class Passerby:
    """A person that walks across camera views at seeded times (module docstring).

    cameras: the specs of the cameras it may cross, in the order its walks draw from;
    corridors: per camera name, where it walks across that camera's view.
    `uids`: its bodies (for segmentation truth); `place(t)` moves it for time t.
    """

    STRIDE_M = 1.4  # one gait cycle (two steps)

    def __init__(self, pb, rng: np.random.Generator, rate_per_min: float, cameras: Sequence[CameraSpec],
                 corridors: dict[str, Corridor], horizon_s: float = 3600.0):
        self.pb = pb
        self.cameras = {spec.name: spec for spec in cameras}
        self.corridors = {name: corridors[name] for name in self.cameras}
        self.walker = Walker(pb, rng)
        self.uids = self.walker.uids
        self._rng = rng
        self.walks: list[dict] = []
        rate = rate_per_min / 60.0
        t = 0.0
        names = tuple(self.cameras)
        while rate > 0 and names:
            t += rng.exponential(1.0 / rate)
            if t > horizon_s:
                break
            walk = self._walk(names[rng.integers(len(names))], start=t)
            self.walks.append(walk)
            t = walk["end"]
        self._guarantee_rng = np.random.default_rng(rng.integers(2**63))
        self.position = _PARKED.copy()
        self.walker.park()

    def _walk(self, camera: str, start: float | None = None, mid_time: float | None = None,
              rng: np.random.Generator | None = None) -> dict:
        rng = rng or self._rng
        corridor = self.corridors[camera]
        speed = float(rng.uniform(0.9, 1.4))
        y = float(rng.uniform(*corridor.y_range))
        direction = float(rng.choice([-1.0, 1.0]))
        x0, x1 = corridor.x_range if direction > 0 else corridor.x_range[::-1]
        length = abs(x1 - x0)
        if start is None:
            # Cross the camera's line of sight (its forward direction meets the corridor) at mid_time.
            x_mid = self.line_of_sight_x(camera, y)
            start = mid_time - abs(x_mid - x0) / speed
        return dict(camera=camera, start=float(start), end=float(start + length / speed), speed=speed, y=y,
                    x0=float(x0), direction=direction)

    def line_of_sight_x(self, camera: str, y: float) -> float:
        spec = self.cameras[camera]
        eye, target = np.asarray(spec.eye), np.asarray(spec.target)
        f = target - eye
        lo, hi = sorted(self.corridors[camera].x_range)
        if abs(f[1]) < 1e-9:
            return float(np.clip(eye[0], lo, hi))
        return float(np.clip(eye[0] + f[0] * (y - eye[1]) / f[1], lo, hi))

    def guarantee_crossings(self, t0: float, t1: float, n: int) -> None:
        """Make sure at least n walks pass a camera's line of sight within the middle
        80 % of [t0, t1]; walks that would overlap an added one are dropped."""
        if n <= 0 or t1 <= t0 or not self.cameras:
            return
        names = tuple(self.cameras)

        def sight_time(walk) -> float:
            x_mid = self.line_of_sight_x(walk["camera"], walk["y"])
            return walk["start"] + abs(x_mid - walk["x0"]) / walk["speed"]

        lo, hi = t0 + 0.1 * (t1 - t0), t0 + 0.9 * (t1 - t0)
        have = sum(lo <= sight_time(w) <= hi for w in self.walks)
        rng = self._guarantee_rng
        slots = np.sort(rng.uniform(lo, hi, size=max(0, n - have)))
        for k, mid in enumerate(slots):
            walk = self._walk(names[int(rng.integers(len(names)))], mid_time=float(mid), rng=rng)
            self.walks = [w for w in self.walks if w["end"] < walk["start"] or w["start"] > walk["end"]]
            self.walks.append(walk)
            self.walks.sort(key=lambda w: w["start"])

    def place(self, t: float) -> None:
        for walk in self.walks:
            if walk["start"] <= t <= walk["end"]:
                travelled = walk["speed"] * (t - walk["start"])
                pos = np.array([walk["x0"] + walk["direction"] * travelled, walk["y"], 0.0])
                yaw = 0.0 if walk["direction"] > 0 else np.pi
                self.walker.place(pos, yaw, 2 * np.pi * travelled / self.STRIDE_M)
                self.position = pos
                return
            if walk["start"] > t:
                break
        if self.position is not _PARKED:
            self.walker.park()
            self.position = _PARKED
