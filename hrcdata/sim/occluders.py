"""Things that get between a camera and the work: a person walking past or stopping
in front of a camera, and a board that hides part of a camera's view.

`Walker` is a person from primitives (torso, head, neck, two-segment arms and legs)
with a walking gait: legs swing from the hip with the knee bending in the swing
phase, arms swing opposite. `Passerby` plans, from its own seeded stream, walks along
corridors across the views of the cameras it may cross (Poisson arrivals at
`rate_per_min`, speed 0.9-1.4 m/s), and places the walker for any time; between
walks it waits far out of every view. `guarantee_crossings(t0, t1, n, stop_s)` adds
walks so that at least n pass the middle of a camera's view within [t0, t1]; with
`stop_s` > 0 the first of them is a stop in front of one of `stop_cameras`: the
person walks in from the side wall along a line through `stop_spot` (the point of
the camera's line of sight at the height of the walker's face, between the camera
and the agent it faces), stands there for `stop_s` seconds, its head on the camera's
line of sight to the agent's work and its body below, and walks back out. (A stop
hides the agent well only where the camera looks down at it at a shallow angle:
cam_robot, 1.9 m from the human; cam_human looks over the human's shoulder steeply
down at the robot, over the head of a person standing beside the human.)

A corridor is a straight line on the floor (y = const, from x0 to x1) that keeps a
walker clear of the cell's furniture; each crossable camera has one, given by the
cell. A camera can be crossed only if it looks at least partly sideways.

`step_box(x, y)`: the step a stopping person stands on. `screen_box(spec, aspect,
side, share)`: a board hung `SCREEN_DISTANCE_M` in front of
a camera that hides the `share` of its image from one edge (a camera whose view of
the agent on that side is partial, as a shelf or a pillar makes it in a real cell).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from hrcdata.sim.camera import CameraSpec

_PARKED = np.array([30.0, 30.0, -10.0])
SCREEN_DISTANCE_M = 0.3
# A person who stops in front of a camera stands this far from its mount (on the floor),
# on a step this high (where one stands to reach a camera mounted at 2 m).
STOP_DISTANCE_M, STEP_HEIGHT_M = 0.6, 0.3
SCREEN_SIDES = ("left", "right", "bottom", "top")


def can_be_crossed(spec: CameraSpec) -> bool:
    """Whether a person can walk across this camera's view (it looks partly sideways)."""
    forward = np.subtract(spec.target, spec.eye)
    return bool(np.linalg.norm(forward[:2]) > 1e-6)


def camera_axes(spec: CameraSpec) -> np.ndarray:
    """[3, 3] the camera's OpenCV axes (columns: right, down, forward) in the world, from
    its spec (the nominal mount)."""
    forward = np.subtract(spec.target, spec.eye).astype(float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, spec.up)
    right /= np.linalg.norm(right)
    return np.column_stack([right, np.cross(forward, right), forward])


def step_box(x: float, y: float) -> tuple[list, list]:
    """(half extents, centre) of the step at (x, y) a person who stops stands on."""
    return [0.2, 0.2, STEP_HEIGHT_M / 2], [x, y, STEP_HEIGHT_M / 2]


def screen_box(spec: CameraSpec, aspect: float, side: str, share: float) -> tuple[list, list, tuple]:
    """(half extents, centre, quaternion xyzw) of a board `SCREEN_DISTANCE_M` in front of
    the camera of `spec` (image width / height `aspect`) that hides the `share` of the
    image from its `side` edge (and reaches well past the other edges)."""
    if side not in SCREEN_SIDES:
        raise ValueError(f"side must be one of {', '.join(SCREEN_SIDES)}, got {side!r}")
    d = SCREEN_DISTANCE_M
    ty = np.tan(np.radians(spec.vertical_fov_deg) / 2) * d
    tx = ty * aspect
    extent = {"left": (-1.6 * tx, -tx + 2 * share * tx), "right": (tx - 2 * share * tx, 1.6 * tx),
              "top": (-1.6 * ty, -ty + 2 * share * ty), "bottom": (ty - 2 * share * ty, 1.6 * ty)}[side]
    xs = extent if side in ("left", "right") else (-1.6 * tx, 1.6 * tx)
    ys = extent if side in ("top", "bottom") else (-1.6 * ty, 1.6 * ty)
    R = camera_axes(spec)
    centre = np.asarray(spec.eye, float) + R @ np.array([np.mean(xs), np.mean(ys), d])
    from scipy.spatial.transform import Rotation

    half = [float(xs[1] - xs[0]) / 2, float(ys[1] - ys[0]) / 2, 0.005]
    return half, centre.tolist(), tuple(Rotation.from_matrix(R).as_quat())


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

    def place(self, position, yaw: float, phase: float, stance: float = 1.0) -> None:
        """Feet centre at `position` (z = 0 on the floor), facing `yaw`, gait `phase` (rad);
        `stance` scales the gait's swing (0: standing, legs straight and arms down)."""
        pb, k = self.pb, self.height_scale
        c, s = np.cos(yaw), np.sin(yaw)
        fwd, left, up = np.array([c, s, 0.0]), np.array([-s, c, 0.0]), np.array([0.0, 0.0, 1.0])
        base = np.asarray(position, float)
        hip = base + up * (self.HIP_HEIGHT * k + 0.015 * stance * np.cos(2 * phase))  # bobbing twice a stride
        yaw_q = (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
        chest = hip + up * 0.28 * k
        pb.resetBasePositionAndOrientation(self.torso, (chest + up * 0.0).tolist(), yaw_q)
        neck_base = hip + up * 0.56 * k
        pb.resetBasePositionAndOrientation(self.neck, (neck_base + up * 0.04 * k).tolist(), yaw_q)
        pb.resetBasePositionAndOrientation(self.head, (neck_base + up * 0.17 * k).tolist(), yaw_q)
        self.points = {"hip": hip, "neck": neck_base, "head_top": neck_base + up * (0.17 + 0.105) * k}
        for side, sign in ((0, 1.0), (1, -1.0)):
            swing = 0.42 * stance * np.sin(phase + side * np.pi)         # hip flexion
            knee = 0.55 * stance * max(0.0, np.sin(phase + side * np.pi + 0.9))  # bends while the leg swings forward
            h = hip + left * sign * 0.1 * k
            thigh_dir = -up * np.cos(swing) + fwd * np.sin(swing)
            knee_p = h + thigh_dir * self.THIGH * k
            shin_dir = -up * np.cos(swing - knee) + fwd * np.sin(swing - knee)
            ankle = knee_p + shin_dir * self.SHIN * k
            self.points.update({f"knee_{side}": knee_p, f"ankle_{side}": ankle})
            for uid, a, b in ((self.thighs[side], h, knee_p), (self.shins[side], knee_p, ankle)):
                centre, q = _capsule_between(a, b)
                pb.resetBasePositionAndOrientation(uid, centre, q)
            arm_swing = -0.35 * stance * np.sin(phase + side * np.pi)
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
                    x0=float(x0), direction=direction, stop_x=None, stop_s=0.0)

    def stop_spot(self, camera: str) -> tuple[float, float]:
        """(x, y) on the floor where a person stops in front of the camera: on its line of
        sight (eye to target, on the floor), `STOP_DISTANCE_M` from its mount."""
        spec = self.cameras[camera]
        eye = np.asarray(spec.eye, float)[:2]
        forward = np.asarray(spec.target, float)[:2] - eye
        x, y = eye + STOP_DISTANCE_M * forward / max(np.linalg.norm(forward), 1e-9)
        return float(x), float(y)

    def _stop(self, camera: str, arrival: float, stop_s: float, rng: np.random.Generator) -> dict:
        """A walk from the side wall nearer the stop spot to it (there at `arrival`),
        `stop_s` seconds standing there, and back."""
        x, y = self.stop_spot(camera)
        lo, hi = sorted(self.corridors[camera].x_range)
        x0 = hi if x > 0 else lo
        speed = float(rng.uniform(0.9, 1.4))
        approach = abs(x - x0) / speed
        start = arrival - approach
        return dict(camera=camera, start=float(start), end=float(start + 2 * approach + stop_s), speed=speed, y=y,
                    x0=float(x0), direction=float(np.sign(x - x0) or 1.0), stop_x=x, stop_s=float(stop_s))

    def line_of_sight_x(self, camera: str, y: float) -> float:
        spec = self.cameras[camera]
        eye, target = np.asarray(spec.eye), np.asarray(spec.target)
        f = target - eye
        lo, hi = sorted(self.corridors[camera].x_range)
        if abs(f[1]) < 1e-9:
            return float(np.clip(eye[0], lo, hi))
        return float(np.clip(eye[0] + f[0] * (y - eye[1]) / f[1], lo, hi))

    def guarantee_crossings(self, t0: float, t1: float, n: int, stop_s: float = 0.0,
                            stop_cameras: Sequence[str] = ()) -> None:
        """Make sure at least n walks pass a camera's line of sight within the middle
        80 % of [t0, t1]; with `stop_s` > 0 the first guaranteed one is a stop of that
        long in front of one of `stop_cameras` (module docstring), added whatever the
        rate's walks; walks that would overlap an added one are dropped."""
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
            self._add(self._walk(names[int(rng.integers(len(names)))], mid_time=float(mid), rng=rng))
        stop_cameras = [c for c in stop_cameras if c in self.cameras]
        if stop_s > 0 and stop_cameras:
            # Drawn from a stream of its own: the crossings above are those of a cell without stops.
            stop_rng = np.random.default_rng(rng.integers(2**63))
            camera = stop_cameras[int(stop_rng.integers(len(stop_cameras)))]
            # It arrives within the middle of the span, and stays its whole time where the span allows.
            walk = self._stop(camera, float(stop_rng.uniform(lo, max(lo, hi - stop_s))), stop_s, stop_rng)
            self._add(walk)  # last: it wins over the crossings it overlaps

    def _add(self, walk: dict) -> None:
        self.walks = [w for w in self.walks if w["end"] < walk["start"] or w["start"] > walk["end"]]
        self.walks.append(walk)
        self.walks.sort(key=lambda w: w["start"])

    def place(self, t: float) -> None:
        for walk in self.walks:
            if walk["start"] <= t <= walk["end"]:
                elapsed, speed, direction = t - walk["start"], walk["speed"], walk["direction"]
                stride, stance = speed * elapsed, 1.0
                offset = direction * stride
                if walk["stop_x"] is not None:  # in, standing, back out the way it came
                    approach_s = abs(walk["stop_x"] - walk["x0"]) / speed
                    if elapsed > approach_s + walk["stop_s"]:
                        stride = speed * (elapsed - approach_s - walk["stop_s"])
                        offset, direction = direction * (speed * approach_s - stride), -direction
                    elif elapsed > approach_s:
                        offset, stance = direction * speed * approach_s, 0.0
                pos = np.array([walk["x0"] + offset, walk["y"], STEP_HEIGHT_M if stance == 0.0 else 0.0])
                yaw = 0.0 if direction > 0 else np.pi
                if stance == 0.0:  # standing: it turns to face the camera, shoulders across its view
                    eye = self.cameras[walk["camera"]].eye
                    yaw = float(np.arctan2(eye[1] - pos[1], eye[0] - pos[0]))
                self.walker.place(pos, yaw, 2 * np.pi * stride / self.STRIDE_M, stance)
                self.position = pos
                return
            if walk["start"] > t:
                break
        if self.position is not _PARKED:
            self.walker.park()
            self.position = _PARKED
