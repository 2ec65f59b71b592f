"""The robot's gripper from /joint_states (labelers.proprioception)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.labelers.proprioception import GripperJoints, robot_gripping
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


def test_a_hand_held_still_in_mid_air_is_found_and_one_at_its_poses_or_passing_through_is_not():
    from hrcdata.labelers.proprioception import HoldStill, held_still

    home, front = (0.0, -0.36, 1.1), (0.05, -0.4, 1.28)
    path = ([(0.0, -0.36 + 0.02 * k, 1.1) for k in range(10)]        # leaves home, 0.2 m/s
            + [(0.0, -0.18, 1.1)] * 8                                  # held still 0.8 s in mid-air
            + [(0.0, -0.18 + 0.02 * k, 1.1) for k in range(1, 6)]
            + [(0.0, -0.08, 1.1)] * 3                                  # still 0.3 s: a release, not a wait
            + [(0.0, -0.08 - 0.04 * k, 1.1) for k in range(1, 8)]
            + [home] * 20 + [front] * 10)                              # at rest at its poses
    stamps = [k * 10**8 for k in range(len(path))]
    hands = [np.asarray(p) for p in path]
    assert held_still(hands, stamps, [home, front]) == [(10, 17)]
    assert held_still(hands, stamps, [front]) == [(10, 17), (33, 52)]  # home is no pose then: 2 s there
    assert held_still(hands, stamps, [home, front], HoldStill(min_s=1.0)) == []
    hands[14] = None   # not known: the stretch breaks there
    assert held_still(hands, stamps, [home, front]) == []
