"""What the robot knows of itself, from its own topics: whether its gripper is closed,
and where its hand is held still in mid-air.

A robot publishes its joints on /joint_states; a parallel gripper's finger joints say
how wide it is open. The labelers take the gripper closed as the robot holding what it
grasped: exact where the onion in its fingers is hidden from every camera, and where
setting an onion down on the belt looks like reaching for one (the network's action
head mistook the one for the other; BENCHMARKS.md, issue 7).

`GripperJoints`: which joints add up to the opening (prismatic fingers, the Panda's by
default) and how much narrower than the widest opening in the recording counts as
closed (the Panda opens to 8 cm and stops on the sorting cell's onions at 6.4-7.7 cm:
a share of 95 % of the widest took the largest onions for an open gripper). Joint
states are paired with frames by log time, the nearest within `max_gap_s`: a rig's
driver publishes them as it reads them, and recordings that hrcdata wrote before
2026-12-24 stamped their headers on the simulator's clock from 0.

`held_still`: the stretches where the hand (the robot's from its own /tf) is held
still for `HoldStill.min_s` or longer away from the poses where it rests by design
(home, the inspection pose). No motion of the cell's actions stops in mid-air that
long (a release at the belt takes 0.3 s); a robot that yields to the human part-way
through a pick or a placement does, and waits there (`labelers.decoding.split_waits`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.frames import JOINT_STATES

PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


@dataclass(frozen=True)
class GripperJoints:
    joints: tuple[str, ...] = PANDA_FINGERS
    closed_margin_m: float = 0.002  # closed: this much narrower than the widest opening in the recording
    max_gap_s: float = 0.25         # a frame without a joint state this near in time: not known

    def __post_init__(self):
        if not self.joints:
            raise ValueError("a gripper needs at least one joint")
        if not self.closed_margin_m > 0.0:
            raise ValueError(f"closed_margin_m must be positive, got {self.closed_margin_m}")


@dataclass(frozen=True)
class HoldStill:
    speed_m_s: float = 0.03      # slower than this since the frame before: still (the rule labeler's)
    min_s: float = 0.5           # held still this long, at least
    pose_radius_m: float = 0.07  # this near a pose is at it (`regions.REGION_RADIUS`)


def held_still(hands, stamps_ns, poses, config: HoldStill = HoldStill()) -> list[tuple[int, int]]:
    """(first, last) frame of each stretch where the hand (a position per frame, None
    where not known) is still, away from every one of `poses`, for `config.min_s` or
    longer: from the first frame still since the one before to the last."""
    poses = np.asarray(poses, float).reshape(-1, 3)
    still = np.zeros(len(hands), bool)
    for t in range(1, len(hands)):
        if hands[t] is None or hands[t - 1] is None:
            continue
        hand = np.asarray(hands[t], float)
        dt = max((int(stamps_ns[t]) - int(stamps_ns[t - 1])) * 1e-9, 1e-6)
        away = not len(poses) or float(np.linalg.norm(poses - hand, axis=1).min()) >= config.pose_radius_m
        still[t] = away and float(np.linalg.norm(hand - np.asarray(hands[t - 1], float))) / dt <= config.speed_m_s
    out, t = [], 0
    while t < len(hands):
        if not still[t]:
            t += 1
            continue
        first = t
        while t + 1 < len(hands) and still[t + 1]:
            t += 1
        if (int(stamps_ns[t]) - int(stamps_ns[first - 1])) * 1e-9 >= config.min_s:
            out.append((first, t))
        t += 1
    return out


def robot_gripping(recording, stamps_ns, gripper: GripperJoints = GripperJoints()) -> np.ndarray | None:
    """[len(stamps_ns)] 1 where the gripper is closed, 0 open, -1 no joint state near
    that time; None when the recording has no /joint_states with the gripper's joints."""
    if JOINT_STATES not in recording.topic_types():
        return None
    times, widths = [], []
    for message in recording.joint_states():
        position = dict(zip(message.names, message.positions))
        if all(j in position for j in gripper.joints):
            times.append(message.log_time_ns if message.log_time_ns is not None else message.stamp_ns)
            widths.append(sum(position[j] for j in gripper.joints))
    if not times:
        return None
    order = np.argsort(times, kind="stable")
    times, widths = np.asarray(times, np.int64)[order], np.asarray(widths, float)[order]
    stamps = np.asarray(stamps_ns, np.int64)
    right = np.clip(np.searchsorted(times, stamps), 0, len(times) - 1)
    left = np.clip(right - 1, 0, len(times) - 1)
    nearest = np.where(np.abs(times[left] - stamps) <= np.abs(times[right] - stamps), left, right)
    near = np.abs(times[nearest] - stamps) <= gripper.max_gap_s * 1e9
    closed = widths[nearest] < widths.max() - gripper.closed_margin_m
    return np.where(near, closed.astype(np.int64), -1)
