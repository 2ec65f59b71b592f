"""The sorting cell's moving parts: onions and the two sorters' memory and bodies."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.geometry import quat_to_matrix
from hrcdata.sim.cells.sorting.config import AgentMotion
from hrcdata.sim.onions import OnionShape
from hrcdata.sim.primitives import Primitive
from hrcdata.tasks.sorting import protocol
from hrcdata.tasks.sorting.mdp import Eef, LocalState, Onion, Prediction
from hrcdata.tasks.sorting.regions import AgentRegions, eef_region, over_belt


@dataclass
class OnionBody:
    """One onion body. `index` names the body (its mesh); `id` the onion it is now: a
    body that leaves the belt under the exit hood comes back under the feed hood as a
    new onion, with a new id, so no id is ever seen twice."""

    index: int
    shape: OnionShape
    uid: int
    position: np.ndarray
    orientation: np.ndarray  # xyzw
    status: str = "on_belt"  # on_belt | held_by_<agent> | returned_to_belt | in_<agent>_bin
    fall_velocity: float = 0.0
    fall_floor: float | None = None
    id: str = ""
    present: bool = True     # in the cell (False: between the exit and the feed)

    def __post_init__(self):
        self.id = self.id or onion_id(self.index)
        self.bounding_radius = float(np.linalg.norm(self.shape.vertices, axis=1).max())

    def rest_height(self) -> float:
        """Height of the centre above the surface it lies on, in its current orientation."""
        R = quat_to_matrix(self.orientation)
        return float(-(self.shape.vertices @ R[2]).min())

    def extent_above_centre(self) -> float:
        R = quat_to_matrix(self.orientation)
        return float((self.shape.vertices @ R[2]).max())


def onion_id(number: int) -> str:
    return f"onion_{number:02d}"


BELT_CLEARANCE = 0.035  # between onions put on the belt: room for the fingers beside them
LANE_Y = (0.035, 0.12)  # |y| of an onion laid on the belt


def placed_onions(onions) -> list[OnionBody]:
    """Onions lying somewhere in the cell (not held, not away): what a placement must clear."""
    return [o for o in onions if o.present and not o.status.startswith("held_by_") and o.position[2] > 0]


class Sorter:
    """One agent: body, named regions, motion style, memory (focus, belief, grasp) and
    the primitive under way."""

    def __init__(self, name: str, body, regions: AgentRegions, motion: AgentMotion, rng: np.random.Generator):
        self.name, self.body, self.regions, self.motion, self.rng = name, body, regions, motion, rng
        self.timing = motion.timing
        self.eef_region = int(Eef.AtHome)
        self.focus: OnionBody | None = None
        self.prediction = int(Prediction.Unknown)
        self.held = False
        self.hand_to_onion = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))  # onion pose in the hand frame
        self.pose = np.array([*regions.home, 0.0, 0.0, 0.0])
        self.primitive: Primitive | None = None
        self.decisions = 0
        self.invalid_actions = 0  # decisions of a robot_policy not valid in their state (run as Noop)
        # The local state at the start of the current action (the MDP's decision state).
        self.decision_state = LocalState(int(Onion.Unknown), self.eef_region, int(Prediction.Unknown), 0)
        self.decided_this_tick = False
        self.interrupted_this_tick = False

    # -- ground truth from the simulator state
    def local_state(self) -> LocalState:
        return protocol.observed_state(self.focus is not None, self.held, self.eef_region, self.prediction)

    def hand_over_belt(self) -> bool:
        """The hand is physically in the belt region now (not the last-region memory)."""
        return over_belt(self.body.tcp_position(), self.regions)

    def update_region(self) -> None:
        self.eef_region = eef_region(self.body.tcp_position(), self.regions, self.eef_region)

    def action_under_way(self) -> int | None:
        prim = self.primitive
        return None if prim is None or prim.done else prim.action

    def contends(self) -> bool:
        """Whether the agent is headed into the belt (`protocol.contends`)."""
        return protocol.contends(self.action_under_way(), self.local_state(), self.held, self.hand_over_belt())

    def move_to(self, pose: np.ndarray) -> None:
        self.pose = pose
        self.body.set_pose(pose)
        self.update_region()

    def ticks(self, key: str, fps: float, jitter: float) -> int:
        factor = self.rng.uniform(1.0 - jitter, 1.0 + jitter) if jitter > 0 else 1.0
        return max(1, int(round(self.timing[key] * factor * fps)))
