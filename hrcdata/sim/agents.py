"""The two sorters' bodies, moved kinematically: the Franka Panda and a human proxy.

Both expose the same small interface the cell drives:
- `set_pose(pose)` with a pose vector [x, y, z, twist, tilt, lean] (hand position in
  the world, a turn about the hand axis, a tilt of the hand, and, for the human, the
  forward lean of the torso); the robot solves IK and moves its joints towards the
  solution within the Panda's joint velocity limits, the human a two-link arm.
- grasping: `preshape_grasp(...)` opens the fingers for an object, `close_on(uid)`
  closes them until they touch it, `release()` opens them; fingers move at their own
  speed every `step_fingers()`.
- `hand_transform()` (4x4, world) for carrying an onion, `tcp_position()`,
  `body_ids` (for segmentation masks) and `keypoints()` (world points on the body, for
  occlusion ground truth).
Kinematic control (resetJointState / resetBasePositionAndOrientation) keeps the cost
of a tick far below one rendered frame.
"""

from __future__ import annotations

import os

import numpy as np
import pybullet_data

from hrcdata.geometry import quat_to_matrix, transform_from_pose
from hrcdata.sim.hand import Hand


POSE_SIZE = 6  # x, y, z, twist, tilt, lean


def quat_multiply(q1, q2) -> np.ndarray:
    """Hamilton product of (x, y, z, w) quaternions (q1 then q2 in the body frame)."""
    x1, y1, z1, w1 = q1
    x2, y2, z2, w2 = q2
    return np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                     w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])


def quat_about(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[axis] = np.sin(angle / 2)
    q[3] = np.cos(angle / 2)
    return q


class PandaArm:
    """Franka Panda from pybullet_data on a pedestal; TCP = panda_grasptarget.

    dt: the control period (the cell's tick); every joint moves at most
    VELOCITY_LIMITS (panda.urdf, Franka's datasheet) times dt per tick, so the
    published joint velocities stay within them; the hand lags the commanded pose when
    the IK asks for more.
    """

    ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
    FINGER_JOINTS = (9, 10)
    FINGER_LINKS = (9, 10)
    HAND_LINK = 8
    TCP_LINK = 11
    JOINT_NAMES = ("panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4", "panda_joint5",
                   "panda_joint6", "panda_joint7", "panda_finger_joint1", "panda_finger_joint2")
    LINK_NAMES = {0: "panda_link1", 1: "panda_link2", 2: "panda_link3", 3: "panda_link4", 4: "panda_link5",
                  5: "panda_link6", 6: "panda_link7", 7: "panda_link8", 8: "panda_hand", 11: "panda_grasptarget"}
    BASE_FRAME = "panda_link0"
    REST = (0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.785)
    LOWER = (-2.9, -1.76, -2.9, -3.07, -2.9, -0.0175, -2.9)
    UPPER = (2.9, 1.76, 2.9, -0.07, 2.9, 3.75, 2.9)
    # rad/s for the seven arm joints, m/s for each finger (panda.urdf <limit velocity>).
    VELOCITY_LIMITS = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61, 0.2, 0.2)
    FINGER_SPEED = 0.05   # m/s per finger while grasping (the Franka Hand's speed)
    FINGER_OPEN = 0.04    # each finger's travel; the gap is twice this
    PAD_CLEARANCE = 0.012  # pre-grasp: each pad this far outside the object

    def __init__(self, pb, client: int, base_position, base_yaw: float, workdir: str, dt: float = 0.1):
        self.pb, self.client, self.dt = pb, client, float(dt)
        self.base_position = np.asarray(base_position, float)
        self.base_orientation = tuple(pb.getQuaternionFromEuler([0, 0, base_yaw]))
        self.uid = pb.loadURDF(low_poly_panda_urdf(workdir), self.base_position.tolist(), self.base_orientation,
                               useFixedBase=True, physicsClientId=client)
        self.base_yaw = base_yaw
        self.body_ids = (self.uid,)
        self.q = np.array(list(self.REST) + [self.FINGER_OPEN] * 2)
        self.finger_target = self.FINGER_OPEN
        self._max_step = np.array(self.VELOCITY_LIMITS[:7]) * self.dt * 0.995
        self.limited_ticks = 0  # ticks on which a joint was held back by its velocity limit
        self.limited_last = False
        self.grasp_offset = np.zeros(3)  # see close_on
        self._apply_joints()
        self.T_world_base = transform_from_pose(self.base_position, self.base_orientation)

    def _apply_joints(self):
        for j, q in zip(self.ARM_JOINTS + self.FINGER_JOINTS, self.q):
            self.pb.resetJointState(self.uid, j, float(q), physicsClientId=self.client)

    def set_joints(self, q_arm) -> None:
        """Put the seven arm joints at `q_arm` (radians) at once; the caller keeps within
        the velocity limits (the calibration cell plans its moves in joint space)."""
        self.q[:7] = np.asarray(q_arm, float)
        self._apply_joints()

    def orientation(self, twist: float, tilt: float) -> tuple:
        """Gripper pointing down, turned by `twist` about its axis, tilted by `tilt` about world x."""
        down = self.pb.getQuaternionFromEuler([np.pi, 0.0, self.base_yaw + np.pi / 4])
        return tuple(quat_multiply(quat_about(0, tilt), quat_multiply(down, quat_about(2, twist))))

    def closing_axis(self, twist: float) -> np.ndarray:
        """World direction the fingers close along (the hand's y axis) at this twist, untilted."""
        return quat_to_matrix(self.orientation(twist, 0.0))[:, 1]

    def set_pose(self, pose: np.ndarray):
        pb = self.pb
        q = pb.calculateInverseKinematics(
            self.uid, self.TCP_LINK, list(map(float, pose[:3])), self.orientation(pose[3], pose[4]),
            lowerLimits=list(self.LOWER) + [0, 0], upperLimits=list(self.UPPER) + [0.04, 0.04],
            jointRanges=[5.8, 3.5, 5.8, 3.0, 5.8, 3.8, 5.8, 0.04, 0.04], restPoses=list(self.REST) + [0.04, 0.04],
            maxNumIterations=40, residualThreshold=1e-4, physicsClientId=self.client)
        step = np.asarray(q[:7]) - self.q[:7]
        limited = np.clip(step, -self._max_step, self._max_step)
        self.limited_last = bool(np.any(limited != step))
        self.limited_ticks += int(self.limited_last)
        self.q[:7] += limited
        self._apply_joints()

    # -- fingers
    def step_fingers(self):
        """Move the fingers one tick towards their target (at FINGER_SPEED)."""
        if np.allclose(self.q[7:], self.finger_target):
            return
        limit = self.FINGER_SPEED * self.dt
        self.q[7:] += np.clip(self.finger_target - self.q[7:], -limit, limit)
        for j, q in zip(self.FINGER_JOINTS, self.q[7:]):
            self.pb.resetJointState(self.uid, j, float(q), physicsClientId=self.client)

    def preshape_grasp(self, half_width: float):
        """Open the fingers to clear an object `half_width` wide on each side of the TCP."""
        self.finger_target = float(min(self.FINGER_OPEN, half_width + self.PAD_CLEARANCE))

    def close_on(self, uid: int, clearance: float = -0.0012) -> float:
        """Target finger travel at which the pads touch body `uid`, found per finger
        (bisection on the closest-point query; Bullet's collision margins make two
        convex hulls read ~2 mm closer than they are, so the default `clearance` leaves
        ~1 mm); the fingers then close at FINGER_SPEED.
        The two fingers move together: `grasp_offset` (world, metres) is where the TCP
        goes, off the object's centre along the closing axis, so that both pads touch at
        the same travel."""
        saved = self.q[7:].copy()

        def contact(joint: int, link: int) -> float:
            def touches(q: float) -> bool:
                self.pb.resetJointState(self.uid, joint, q, physicsClientId=self.client)
                return bool(self.pb.getClosestPoints(self.uid, uid, clearance, linkIndexA=link,
                                                     physicsClientId=self.client))

            lo, hi = 0.0, self.FINGER_OPEN  # closed (touching, if anything is there), open
            if touches(hi) or not touches(lo):
                return hi if touches(hi) else lo
            for _ in range(14):  # to ~2.5 µm
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if touches(mid) else (lo, mid)
            return hi  # the widest travel that just does not touch

        for j in self.FINGER_JOINTS:  # the other finger out of the way while one is measured
            self.pb.resetJointState(self.uid, j, 0.0, physicsClientId=self.client)
        left = contact(self.FINGER_JOINTS[0], self.FINGER_LINKS[0])
        self.pb.resetJointState(self.uid, self.FINGER_JOINTS[0], 0.0, physicsClientId=self.client)
        right = contact(self.FINGER_JOINTS[1], self.FINGER_LINKS[1])
        for j, q in zip(self.FINGER_JOINTS, saved):
            self.pb.resetJointState(self.uid, j, float(q), physicsClientId=self.client)
        self.finger_target = 0.5 * (left + right)
        # The left finger moves along +y of the hand: if the object reaches further that way
        # (left > right), the hand moves that way by half the difference.
        axis = quat_to_matrix(self.hand_pose()[1])[:, 1]
        self.grasp_offset = axis * 0.5 * (left - right)
        return self.finger_target

    def release(self):
        self.finger_target = self.FINGER_OPEN

    @property
    def fingers_settled(self) -> bool:
        return bool(np.allclose(self.q[7:], self.finger_target))

    def hand_transform(self) -> np.ndarray:
        s = self.pb.getLinkState(self.uid, self.TCP_LINK, computeForwardKinematics=True, physicsClientId=self.client)
        return transform_from_pose(s[4], s[5])

    def hand_pose(self) -> tuple:
        s = self.pb.getLinkState(self.uid, self.TCP_LINK, computeForwardKinematics=True, physicsClientId=self.client)
        return s[4], s[5]

    def tcp_position(self) -> np.ndarray:
        return np.asarray(self.hand_pose()[0])

    def link_transforms(self) -> dict[str, np.ndarray]:
        """World transforms of the named links (for /tf and occlusion keypoints)."""
        links = list(self.LINK_NAMES)
        states = self.pb.getLinkStates(self.uid, links, computeForwardKinematics=True, physicsClientId=self.client)
        return {self.LINK_NAMES[j]: transform_from_pose(s[4], s[5]) for j, s in zip(links, states)}

    def keypoints(self) -> np.ndarray:
        return np.array([T[:3, 3] for T in self.link_transforms().values()])


def low_poly_panda_urdf(workdir: str) -> str:
    """pybullet_data's panda.urdf with its collision meshes (~3.5k triangles) as visuals.

    The visual meshes have ~100k triangles, and TinyRenderer's cost grows with the
    triangle count, not the image size: the full meshes would make one 64x48 frame cost
    ~45 ms. Kinematics and link names are unchanged.
    """
    root = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    with open(os.path.join(root, "panda.urdf")) as f:
        text = f.read()
    text = text.replace("package://meshes/visual/", "package://meshes/collision/")
    text = text.replace("package://meshes/", os.path.join(root, "meshes") + "/")
    path = os.path.join(workdir, "panda_low_poly.urdf")
    with open(path, "w") as f:
        f.write(text)
    return path


def _capsule_orientation(a: np.ndarray, b: np.ndarray) -> tuple:
    """Quaternion turning +z onto the direction a -> b."""
    d = b - a
    d = d / max(np.linalg.norm(d), 1e-9)
    z = np.array([0.0, 0.0, 1.0])
    axis = _cross(z, d)
    s = np.linalg.norm(axis)
    if s < 1e-9:
        return (0.0, 0.0, 0.0, 1.0) if d[2] > 0 else (1.0, 0.0, 0.0, 0.0)
    angle = np.arctan2(s, d @ z)
    return tuple(np.r_[axis / s * np.sin(angle / 2), np.cos(angle / 2)])


class HumanProxy:
    """A kinematic human from primitives: legs, torso, head, two arms, a gloved right hand.

    Stands at `position` facing `facing_yaw` (radians; 0 faces +x). The right hand
    (`hrcdata.sim.hand.Hand`, a glove with fingers) is placed at the commanded palm
    pose: palm down, fingers pointing the way the person faces, rolled by `twist` about
    that direction and pitched up by `tilt`; the arm is a two-link chain from the
    shoulder to the wrist (behind the palm) solved analytically with the elbow down and
    out; the left arm hangs. `lean` pitches the torso forward about the hip so the
    hand reaches across the belt.
    """

    UPPER_ARM, FOREARM = 0.32, 0.30
    WRIST_TO_PALM = 0.055  # wrist joint behind the palm centre, along the hand
    HIP_HEIGHT = 0.92
    GLOVE_COLOR = (0.10, 0.35, 0.95, 1.0)
    SKIN_COLOR = (0.87, 0.68, 0.55, 1.0)
    SHIRT_COLOR = (0.55, 0.12, 0.12, 1.0)
    TROUSER_COLOR = (0.15, 0.17, 0.25, 1.0)
    PALM_ABOVE_TOP = 0.003  # grasp: the palm this far above the object's top

    def __init__(self, pb, client: int, position, facing_yaw: float, shirt_color=None, dt: float = 0.1):
        self.pb, self.client = pb, client
        self.position = np.asarray(position, float)  # feet, between them
        self.facing_yaw = facing_yaw
        self._yaw = quat_to_matrix(quat_about(2, facing_yaw))
        shirt = shirt_color or self.SHIRT_COLOR

        def body(shape, color, **kw):
            vis = pb.createVisualShape(shape, rgbaColor=color, specularColor=[0.05] * 3, physicsClientId=client, **kw)
            return pb.createMultiBody(0, -1, vis, [0, 0, -5], physicsClientId=client)

        self.legs = [body(pb.GEOM_CAPSULE, self.TROUSER_COLOR, radius=0.07, length=0.78) for _ in range(2)]
        self.torso = body(pb.GEOM_BOX, shirt, halfExtents=[0.19, 0.11, 0.27])
        self.head = body(pb.GEOM_SPHERE, self.SKIN_COLOR, radius=0.10)
        self.upper_arm = body(pb.GEOM_CAPSULE, shirt, radius=0.045, length=self.UPPER_ARM - 0.04)
        self.forearm = body(pb.GEOM_CAPSULE, self.SKIN_COLOR, radius=0.038, length=self.FOREARM - 0.04)
        self.hand = Hand(pb, client, self.GLOVE_COLOR, dt)
        self.glove = self.hand.uid
        self.left_upper = body(pb.GEOM_CAPSULE, shirt, radius=0.045, length=self.UPPER_ARM - 0.04)
        self.left_fore = body(pb.GEOM_CAPSULE, self.SKIN_COLOR, radius=0.038, length=self.FOREARM - 0.04)
        self.left_hand = body(pb.GEOM_SPHERE, self.SKIN_COLOR, radius=0.045)
        self.body_ids = (*self.legs, self.torso, self.head, self.upper_arm, self.forearm, self.glove,
                         self.left_upper, self.left_fore, self.left_hand)
        self.glove_ids = (self.glove,)
        for k, leg in enumerate(self.legs):
            foot = self.position + self._yaw @ [0.0, 0.1 * (1 - 2 * k), 0.0]
            pb.resetBasePositionAndOrientation(leg, (foot + [0, 0, 0.46]).tolist(), [0, 0, 0, 1], physicsClientId=client)
        self._hand_T = np.eye(4)
        self._points: dict[str, np.ndarray] = {}
        self.set_pose(np.array([*self.home_guess(), 0.0, 0.0, 0.0]))

    def home_guess(self) -> np.ndarray:
        return self.position + self._yaw @ [0.3, -0.15, 1.05]

    def _torso_frame(self, lean: float) -> tuple[np.ndarray, np.ndarray]:
        # Torso frame: the person faces its local +x, local +y is its left, z is up;
        # leaning pitches local +z towards local +x.
        q = quat_multiply(quat_about(2, self.facing_yaw), quat_about(1, lean))
        hip = self.position + np.array([0.0, 0.0, self.HIP_HEIGHT])
        return q, hip

    def hand_orientation(self, twist: float, tilt: float) -> np.ndarray:
        """Palm down, fingers along the facing direction; rolled by twist, pitched up by tilt."""
        return quat_multiply(quat_about(2, self.facing_yaw), quat_multiply(quat_about(1, -tilt), quat_about(0, twist)))

    def set_pose(self, pose: np.ndarray):
        pb, c = self.pb, self.client
        palm = np.asarray(pose[:3], float)
        twist, tilt, lean = float(pose[3]), float(pose[4]), float(pose[5])
        torso_q, hip = self._torso_frame(lean)
        Rm = quat_to_matrix(torso_q)
        torso_centre = hip + Rm @ [0, 0, 0.27]
        shoulder = hip + Rm @ [0.0, -0.2, 0.48]
        left_shoulder = hip + Rm @ [0.0, 0.2, 0.48]
        head = hip + Rm @ [0, 0, 0.68]
        torso_q = tuple(torso_q)
        pb.resetBasePositionAndOrientation(self.torso, torso_centre.tolist(), torso_q, physicsClientId=c)
        pb.resetBasePositionAndOrientation(self.head, head.tolist(), torso_q, physicsClientId=c)

        # The hand at the commanded palm pose; the arm reaches for the wrist behind it.
        hand_q = self.hand_orientation(twist, tilt)
        R_hand = quat_to_matrix(hand_q)
        wrist_target = palm - R_hand[:, 0] * self.WRIST_TO_PALM + R_hand[:, 2] * 0.01
        pole = Rm @ [0.2, -0.6, -1.0]  # elbow down and out to the right
        elbow, wrist = two_link(shoulder, wrist_target, self.UPPER_ARM, self.FOREARM, pole)
        for uid, a, b in ((self.upper_arm, shoulder, elbow), (self.forearm, elbow, wrist)):
            pb.resetBasePositionAndOrientation(uid, ((a + b) / 2).tolist(), _capsule_orientation(a, b), physicsClientId=c)
        # Out of reach the wrist falls short: the hand goes with it, so arm and hand stay joined.
        palm = palm + (wrist - wrist_target)
        self.hand.place(palm, hand_q)
        self._hand_T = transform_from_pose(palm, hand_q)
        self._hand_pose = (tuple(palm), tuple(hand_q))

        # Left arm hangs along the torso.
        l_elbow = left_shoulder + Rm @ [0.04, 0.03, -self.UPPER_ARM]
        l_wrist = l_elbow + Rm @ [0.12, 0.0, -self.FOREARM + 0.03]
        for uid, a, b in ((self.left_upper, left_shoulder, l_elbow), (self.left_fore, l_elbow, l_wrist)):
            pb.resetBasePositionAndOrientation(uid, ((a + b) / 2).tolist(), _capsule_orientation(a, b), physicsClientId=c)
        pb.resetBasePositionAndOrientation(self.left_hand, (l_wrist + Rm @ [0.02, 0, -0.04]).tolist(), [0, 0, 0, 1],
                                           physicsClientId=c)
        self._points = {"hip": hip, "torso": torso_centre, "chest": hip + Rm @ [0, 0, 0.42], "head": head,
                        "right_shoulder": shoulder, "right_elbow": elbow, "right_wrist": wrist, "right_hand": palm,
                        "left_shoulder": left_shoulder, "left_elbow": l_elbow, "left_hand": l_wrist,
                        "knee_r": self.position + self._yaw @ [0, -0.1, 0.48],
                        "knee_l": self.position + self._yaw @ [0, 0.1, 0.48]}

    # -- fingers
    def preshape_grasp(self, half_width: float):
        self.hand.preshape()

    grasp_offset = np.zeros(3)  # the hand closes where it is

    def close_on(self, uid: int):
        return self.hand.close_on(uid)

    def release(self):
        self.hand.open()

    def step_fingers(self):
        self.hand.step()

    @property
    def fingers_settled(self) -> bool:
        return self.hand.settled

    def hand_transform(self) -> np.ndarray:
        return self._hand_T.copy()

    def hand_pose(self) -> tuple:
        return self._hand_pose

    def tcp_position(self) -> np.ndarray:
        return self._hand_T[:3, 3].copy()

    def keypoints(self) -> np.ndarray:
        return np.array(list(self._points.values()))


def _cross(a, b) -> np.ndarray:
    # np.cross costs ~20 µs on 3-vectors; this is a tick's hot path.
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-9)


def two_link(root: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray):
    """Elbow and end points of a two-link chain reaching for `target` (clamped to reach)."""
    to_target = target - root
    d = float(np.linalg.norm(to_target))
    n = _unit(to_target)
    d_clamped = min(max(d, abs(l1 - l2) + 1e-4), l1 + l2 - 1e-4)
    cos_a = (l1 * l1 + d_clamped * d_clamped - l2 * l2) / (2 * l1 * d_clamped)
    sin_a = np.sqrt(max(0.0, 1.0 - cos_a * cos_a))
    b = pole - (pole @ n) * n
    b = _unit(b) if np.linalg.norm(b) > 1e-6 else _unit(_cross(n, [1.0, 0.0, 0.0]))
    elbow = root + l1 * (cos_a * n + sin_a * b)
    end = root + d_clamped * n
    return elbow, end
