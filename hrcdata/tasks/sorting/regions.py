"""The sorting cell's named regions: where the belt, the bins, home and the inspection
pose are, and which region a hand is in.

The simulator's scripted agents, its ground truth and the rule-based labeler all read
the end-effector location of the Dec-MDP (`Eef`) from a hand position with
`eef_region`, so the three agree by construction. World frame: z up, metres; the belt
runs along +x between the robot (y < 0) and the human (y > 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.tasks.sorting.mdp import Eef

BELT_X = (-1.45, 1.45)
BELT_Y = (-0.2, 0.2)
BELT_TOP = 0.80
# Hoods cover both ends of the belt (x beyond +-HOOD_INNER_X): onions arrive under the
# feed hood at FEED_X and leave under the exit hood at EXIT_X, out of every camera's
# view, so an onion is never seen to appear or vanish; one that comes round again is a
# new onion (a new id).
HOOD_INNER_X = 0.95
HOOD_HEIGHT = 0.115  # opening above the belt: an onion stood on end passes, a camera sees little in
FEED_X, EXIT_X = -1.30, 1.30
REGION_RADIUS = 0.07  # metres around the home / in-front poses


@dataclass(frozen=True)
class AgentRegions:
    """Where one sorter's named regions and working poses are (world frame)."""

    name: str
    home: tuple[float, float, float]
    in_front: tuple[float, float, float]  # the inspection pose, in front of the face / camera
    bin_centre: tuple[float, float]
    bin_half: float
    bin_floor: float
    bin_top: float
    pick_x: tuple[float, float]       # belt window the hand reaches (x)
    zone_y: tuple[float, float]       # belt half this agent sorts from (y)
    place_y: float                    # where good onions go back (y)
    belt_region_height: float         # hand below BELT_TOP + this over the belt = OnConveyor
    bin_region_height: float          # hand below bin_top + this over the bin = InBin
    eye: tuple[float, float, float]   # where the agent looks from when it detects


ROBOT_REGIONS = AgentRegions(
    name="robot", home=(0.0, -0.36, 1.10), in_front=(0.05, -0.40, 1.28), bin_centre=(0.45, -0.62), bin_half=0.13,
    bin_floor=0.55, bin_top=0.70, pick_x=(-0.30, 0.30), zone_y=(-0.14, 0.05), place_y=-0.08,
    belt_region_height=0.07, bin_region_height=0.08, eye=(0.0, -0.55, 1.7))
HUMAN_REGIONS = AgentRegions(
    name="human", home=(-0.22, 0.28, 1.05), in_front=(-0.08, 0.22, 1.40), bin_centre=(-0.50, 0.42), bin_half=0.13,
    bin_floor=0.70, bin_top=0.85, pick_x=(-0.36, 0.20), zone_y=(-0.05, 0.14), place_y=0.08,
    belt_region_height=0.15, bin_region_height=0.12, eye=(0.0, 0.45, 1.6))
REGIONS = {"robot": ROBOT_REGIONS, "human": HUMAN_REGIONS}


def over_belt(p, regions: AgentRegions) -> bool:
    """The hand at `p` is physically in the belt region (low over the belt)."""
    return (BELT_X[0] <= p[0] <= BELT_X[1] and BELT_Y[0] <= p[1] <= BELT_Y[1]
            and p[2] < BELT_TOP + regions.belt_region_height)


def in_bin(p, regions: AgentRegions) -> bool:
    """The hand at `p` is low over (or in) the agent's own bin."""
    bx, by = regions.bin_centre
    return (abs(p[0] - bx) < regions.bin_half + 0.02 and abs(p[1] - by) < regions.bin_half + 0.02
            and p[2] < regions.bin_top + regions.bin_region_height)


# How long an agent may wait at the belt for the other before its chosen onion must still
# be in reach (the protocol's wait for a contending agent).
REACH_WAIT_S = 2.5


def in_reach(p, regions: AgentRegions, belt_speed_m_s: float, reach_s: float, wait_s: float = REACH_WAIT_S) -> bool:
    """An onion on the belt at `p` is one the agent may choose: in its half of the belt,
    and inside its pick window from when its hand gets there (`reach_s` after the
    choice, the belt carrying it on at `belt_speed_m_s`) until it could have waited
    `wait_s` more for the other agent. The simulator's rule for a Detect's end, and
    the labelers' for whether an agent at rest could be waiting on an onion at all."""
    if not regions.zone_y[0] <= p[1] <= regions.zone_y[1]:
        return False
    at_grasp = p[0] + belt_speed_m_s * reach_s
    latest = p[0] + belt_speed_m_s * (reach_s + wait_s)
    return not (at_grasp < regions.pick_x[0] or latest > regions.pick_x[1])


def eef_region(p, regions: AgentRegions, previous: int) -> int:
    """The Dec-MDP end-effector location (`Eef` index) of a hand at `p`.

    The last named region the hand was in: own bin, belt, in front (inspection pose),
    home; a hand in transit between regions keeps `previous`.
    """
    p = np.asarray(p, dtype=float)
    if in_bin(p, regions):
        return int(Eef.InBin)
    if over_belt(p, regions):
        return int(Eef.OnConveyor)
    if np.linalg.norm(p - regions.in_front) < REGION_RADIUS:
        return int(Eef.InFront)
    if np.linalg.norm(p - regions.home) < REGION_RADIUS:
        return int(Eef.AtHome)
    return int(previous)
