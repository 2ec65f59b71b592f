"""The robot's gripper from /joint_states (perception.proprioception)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.perception.proprioception import GripperJoints, robot_gripping
from hrcdata.recording.streams import JointStates

START = 1_767_225_600 * 10**9
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


class _Bag:
    """What robot_gripping reads of a recording: its topics and its joint states."""

    def __init__(self, states, topic=True):
        self.states, self.topic = states, topic

    def topic_types(self):
        return {"/joint_states": "sensor_msgs/msg/JointState"} if self.topic else {}

    def joint_states(self):
        return iter(self.states)


def _states(half_widths, names=("panda_joint1",) + FINGERS, header_clock=0):
    """One joint state per 100 ms from START (log time), the header on `header_clock`."""
    return [JointStates(header_clock + k * 10**8, names, (0.3,) + (w, w), (), (), START + k * 10**8)
            for k, w in enumerate(half_widths)]


def test_the_gripper_is_closed_narrower_than_its_widest_opening_paired_by_log_time():
    # open (2 x 4 cm), closed on onions (2 x 3.5 cm, 2 x 3.88 cm), open; headers on a clock from 0
    bag = _Bag(_states([0.04] * 3 + [0.035] * 2 + [0.0388] * 2 + [0.04] * 3))
    stamps = [START + k * 10**8 + 10**7 for k in range(10)]   # frames 10 ms after each state
    assert robot_gripping(bag, stamps).tolist() == [0, 0, 0, 1, 1, 1, 1, 0, 0, 0]
    # a frame with no joint state within max_gap_s is not known
    assert robot_gripping(bag, [START - 10**9, START + 5 * 10**9]).tolist() == [-1, -1]
    # a wider margin takes the largest onion's grasp for open
    assert robot_gripping(bag, stamps, GripperJoints(closed_margin_m=0.005)).tolist() == [0] * 3 + [1] * 2 + [0] * 5


def test_no_gripper_without_its_joints_or_the_topic():
    assert robot_gripping(_Bag([], topic=False), [START]) is None
    assert robot_gripping(_Bag(_states([0.04] * 3, names=("a", "b", "c"))), [START]) is None
    with pytest.raises(ValueError):
        GripperJoints(closed_margin_m=0.0)
    assert np.array_equal(robot_gripping(_Bag(_states([0.04, 0.03])), [START + 10**8]), [1])

