"""A gloved human hand whose fingers close around what it grasps.

One PyBullet multibody: the palm (base, a box) and five two-phalanx fingers
(revolute joints, capsules with collision shapes). Hand frame: x from the wrist
towards the fingertips, y to the hand's left (thumb side for a right hand held palm
down), z out of the back of the hand; the palm faces -z. Four fingers hinge on the
palm's front edge and curl about +y (tips down, then back under the palm); the thumb
hinges on the rear edge and curls about -y (down, then forward), so a hand above an
object cages it between fingers and thumb.

`close_on(uid)` finds, finger by finger, the smallest curl at which the finger
touches the body (bisection on PyBullet's closest-point query between the finger's
capsules and the body's convex hull), and `step()` moves the fingers towards their
target at a human-like speed; the held object is carried by the cell.
"""

from __future__ import annotations

import numpy as np

PALM_HALF = (0.045, 0.040, 0.012)              # x (length), y (width), z (thickness)
PHALANX = ((0.040, 0.0090), (0.032, 0.0080))    # (length, radius) of proximal, distal
THUMB_PHALANX = ((0.034, 0.0105), (0.028, 0.0095))
FINGER_Y = (-0.030, -0.010, 0.010, 0.030)
DISTAL_RATIO = 1.15      # the distal joint curls this much more than the proximal one
MAX_CURL = 1.7           # rad, proximal
OPEN_CURL = 0.15         # relaxed, slightly bent
PRESHAPE_CURL = 0.55     # approaching a grasp: fingers forward and down, clear of the object
CURL_SPEED = 4.0         # rad/s of the proximal joints (a quick human grasp)


def _capsule_along_x(pb, client, length: float, radius: float, color, sign: float):
    """Visual and collision capsule from the joint along sign·x (its centre half-way)."""
    orientation = pb.getQuaternionFromEuler([0.0, np.pi / 2, 0.0])
    frame = [sign * length / 2, 0.0, 0.0]
    vis = pb.createVisualShape(pb.GEOM_CAPSULE, radius=radius, length=length, rgbaColor=color,
                               specularColor=[0.05] * 3, visualFramePosition=frame,
                               visualFrameOrientation=orientation, physicsClientId=client)
    col = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=radius, height=length, collisionFramePosition=frame,
                                  collisionFrameOrientation=orientation, physicsClientId=client)
    return vis, col


class Hand:
    """The hand's multibody (`uid`), finger curls and their target."""

    def __init__(self, pb, client: int, color, dt: float):
        self.pb, self.client, self.dt = pb, client, float(dt)
        px, py, pz = PALM_HALF
        palm_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=list(PALM_HALF), rgbaColor=color,
                                        specularColor=[0.05] * 3, physicsClientId=client)
        palm_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=list(PALM_HALF), physicsClientId=client)
        visuals, collisions, positions, parents, axes = [], [], [], [], []
        self.chains: list[tuple[int, int]] = []  # (proximal link, distal link) per finger
        digits = [(FINGER_Y[k], +1.0, PHALANX, (px, FINGER_Y[k], -pz * 0.5)) for k in range(4)]
        digits.append((0.0, -1.0, THUMB_PHALANX, (-px, -0.012, -pz * 0.5)))
        for _, sign, phalanges, knuckle in digits:
            proximal = len(visuals)
            for j, (length, radius) in enumerate(phalanges):
                vis, col = _capsule_along_x(pb, client, length, radius, color, sign)
                visuals.append(vis)
                collisions.append(col)
                if j == 0:
                    positions.append(list(knuckle))
                    parents.append(0)
                else:
                    positions.append([sign * phalanges[0][0], 0.0, 0.0])
                    parents.append(proximal + 1)  # parent indices count the base as 0
                axes.append([0.0, sign, 0.0])
            self.chains.append((proximal, proximal + 1))
        n = len(visuals)
        self.uid = pb.createMultiBody(
            0, palm_col, palm_vis, [0, 0, -5], [0, 0, 0, 1],
            linkMasses=[0] * n, linkCollisionShapeIndices=collisions, linkVisualShapeIndices=visuals,
            linkPositions=positions, linkOrientations=[[0, 0, 0, 1]] * n, linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n, linkParentIndices=parents,
            linkJointTypes=[pb.JOINT_REVOLUTE] * n, linkJointAxis=axes, physicsClientId=client)
        self.curl = np.full(len(self.chains), OPEN_CURL)
        self.target = self.curl.copy()
        self._apply()

    # -- pose and fingers
    def place(self, position, orientation_xyzw) -> None:
        self.pb.resetBasePositionAndOrientation(self.uid, list(map(float, position)), list(map(float, orientation_xyzw)),
                                                physicsClientId=self.client)

    def _apply(self, curls=None) -> None:
        curls = self.curl if curls is None else curls
        for (a, b), c in zip(self.chains, curls):
            self.pb.resetJointState(self.uid, a, float(c), physicsClientId=self.client)
            self.pb.resetJointState(self.uid, b, float(c * DISTAL_RATIO), physicsClientId=self.client)

    def open(self) -> None:
        self.target = np.full(len(self.chains), OPEN_CURL)

    def preshape(self) -> None:
        self.target = np.full(len(self.chains), PRESHAPE_CURL)

    def step(self) -> None:
        """Move every finger one tick towards its target (at most CURL_SPEED)."""
        limit = CURL_SPEED * self.dt
        self.curl = self.curl + np.clip(self.target - self.curl, -limit, limit)
        self._apply()

    @property
    def settled(self) -> bool:
        return bool(np.allclose(self.curl, self.target))

    def close_on(self, uid: int, clearance: float = -0.0004) -> np.ndarray:
        """Set the target curls at which each finger first touches body `uid`, the
        others held where they are; returns them (MAX_CURL for a finger that touches
        nothing). A capsule against a convex hull reads ~1 mm closer than it is
        (Bullet's margin on the hull): the default `clearance` leaves ~0.6 mm."""
        start = self.curl.copy()
        targets = np.empty(len(self.chains))
        for k, chain in enumerate(self.chains):
            def touches(curl: float) -> bool:
                trial = start.copy()
                trial[k] = curl
                self._apply(trial)
                return any(self.pb.getClosestPoints(self.uid, uid, clearance, linkIndexA=link, physicsClientId=self.client)
                           for link in chain)
            # Scan for the first touching curl (a finger may pass an object's edge), then bisect.
            lo = float(start[k])
            if touches(lo):
                targets[k] = lo
                continue
            hi = None
            for curl in np.arange(lo + 0.1, MAX_CURL + 1e-9, 0.1):
                if touches(float(curl)):
                    hi = float(curl)
                    break
                lo = float(curl)
            if hi is None:
                targets[k] = MAX_CURL
                continue
            for _ in range(10):  # to ~0.1 mrad
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if touches(mid) else (mid, hi)
            targets[k] = lo
        self._apply()
        self.target = targets
        return targets

    def link_ids(self) -> tuple[int, ...]:
        return tuple(range(2 * len(self.chains)))
