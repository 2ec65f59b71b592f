"""Things that get between a camera and the work: a person walking past.

`Passerby` plans, from its own seeded stream, walks across the view of the cameras it
may cross (Poisson arrivals at `rate_per_min`; speed 0.9-1.4 m/s; 0.45-1.2 m in front
of the camera, across the whole view at that distance) and places its bodies for any
time; between walks it waits far out of every view. A camera can be crossed only if
it looks at least partly sideways (a camera looking straight down has no "across").
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from hrcdata.sim.camera import CameraSpec

_PARKED = np.array([30.0, 30.0, -10.0])


def can_be_crossed(spec: CameraSpec) -> bool:
    """Whether a person can walk across this camera's view (it looks partly sideways)."""
    forward = np.subtract(spec.target, spec.eye)
    return bool(np.linalg.norm(forward[:2]) > 1e-6)


class Passerby:
    """A person (body and head) that walks across camera views at seeded times.

    cameras: the specs of the cameras it may cross (`can_be_crossed`), in the order its
    walks draw from (a camera listed twice is crossed twice as often).
    `uids`: its bodies (for segmentation truth); `place(t)` moves it for time t.
    """

    def __init__(self, pb, rng: np.random.Generator, rate_per_min: float, cameras: Sequence[CameraSpec],
                 horizon_s: float = 3600.0):
        self.pb = pb
        self.cameras = {spec.name: spec for spec in cameras}
        shirt = [*rng.uniform(0.1, 0.9, size=3), 1.0]
        body_vis = pb.createVisualShape(pb.GEOM_CAPSULE, radius=0.19, length=1.2, rgbaColor=shirt)
        head_vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.11, rgbaColor=[0.8, 0.65, 0.5, 1])
        self.body_uid = pb.createMultiBody(0, -1, body_vis, _PARKED.tolist())
        self.head_uid = pb.createMultiBody(0, -1, head_vis, _PARKED.tolist())
        self.uids = (self.body_uid, self.head_uid)
        self.walks: list[dict] = []
        rate = rate_per_min / 60.0
        t = 0.0
        names = tuple(spec.name for spec in cameras)
        while rate > 0 and names:
            t += rng.exponential(1.0 / rate)
            if t > horizon_s:
                break
            speed = rng.uniform(0.9, 1.4)
            distance = rng.uniform(0.45, 1.2)
            # Walk across the whole view at that distance (half the view is ~0.8 m per metre).
            walk = dict(camera=names[rng.integers(len(names))], start=t, speed=speed, distance=distance,
                        direction=float(rng.choice([-1.0, 1.0])), half_length=0.8 * distance + 0.45)
            walk["end"] = t + 2 * walk["half_length"] / speed
            self.walks.append(walk)
            t = walk["end"]
        self.position = _PARKED.copy()

    def place(self, t: float) -> None:
        pos = _PARKED.copy()
        for walk in self.walks:
            if walk["start"] <= t <= walk["end"]:
                spec = self.cameras[walk["camera"]]
                eye, target = np.array(spec.eye), np.array(spec.target)
                f = (target - eye) * [1, 1, 0]
                f /= np.linalg.norm(f)
                lateral = np.array([-f[1], f[0], 0.0])
                along = walk["direction"] * (-walk["half_length"] + walk["speed"] * (t - walk["start"]))
                pos = eye * [1, 1, 0] + f * walk["distance"] + lateral * along + [0, 0, 0.79]
                break
            if walk["start"] > t:
                break
        self.pb.resetBasePositionAndOrientation(self.body_uid, pos.tolist(), [0, 0, 0, 1])
        self.pb.resetBasePositionAndOrientation(self.head_uid, (pos + [0, 0, 0.92]).tolist(), [0, 0, 0, 1])
        self.position = pos
