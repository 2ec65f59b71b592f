"""What the robot knows of itself, from its own topics: whether its gripper is closed.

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


def nearest_indices(times: np.ndarray, stamps) -> np.ndarray:
    """[len(stamps)] the index of the time in `times` (sorted) nearest each stamp (the
    earlier of two as near)."""
    stamps = np.asarray(stamps, np.int64)
    right = np.clip(np.searchsorted(times, stamps), 0, len(times) - 1)
    left = np.clip(right - 1, 0, len(times) - 1)
    return np.where(np.abs(times[left] - stamps) <= np.abs(times[right] - stamps), left, right)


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
    nearest = nearest_indices(times, stamps)
    near = np.abs(times[nearest] - stamps) <= gripper.max_gap_s * 1e9
    closed = widths[nearest] < widths.max() - gripper.closed_margin_m
    return np.where(near, closed.astype(np.int64), -1)
