"""The sorting task as data (`TaskSpec`): what the pipeline reads of it, and the
parameters a rig gives it.

`SortingParameters` are what a rig's belt and arms set and the labelers need: the belt
speed and, per agent, how long its hand takes from choosing an onion to grasping it at
its slowest (the reach window, `regions.in_reach`, is built from the two). A recording
of the simulated cell carries its own (`record sorting --belt-speed` changes them); a
real rig's YAML gives them (docs/rig.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from hrcdata.tasks.sorting import mdp, protocol, regions, typed
from hrcdata.tasks.sorting.mdp import ACTIONS, AGENTS, N_ACTIONS, N_LOCAL_STATES, STATE_FACTORS, Action, decode_state
from hrcdata.tasks.sorting.regions import REGIONS
from hrcdata.tasks.spec import Grammar, TaskSpec

# The sorting cell's default: the belt at 0.03 m/s; a choice to the grasp (the hand
# above the onion, then down) at its slowest under the cell's 20 % timing jitter:
# robot (0.9 + 0.6) s x 1.2, human (0.8 + 0.5) s x 1.2.
DEFAULT_BELT_SPEED_M_S = 0.03
DEFAULT_REACH_S = {"robot": 1.8, "human": 1.56}


@dataclass(frozen=True)
class ReachWindow:
    """Where an agent can take an onion from (`regions.in_reach`): the belt's speed and
    how long its hand takes from a choice to the grasp."""

    belt_speed_m_s: float
    reach_s: float


@dataclass(frozen=True)
class SortingParameters:
    belt_speed_m_s: float = DEFAULT_BELT_SPEED_M_S
    reach_s: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_REACH_S))

    def __post_init__(self):
        if not isinstance(self.belt_speed_m_s, (int, float)) or not 0.0 <= self.belt_speed_m_s <= 1.0:
            raise ValueError(f"belt_speed_m_s must be a number in [0, 1] m/s, got {self.belt_speed_m_s!r}")
        if not isinstance(self.reach_s, Mapping):
            raise ValueError(f"reach_s must map each agent to seconds, got {self.reach_s!r}")
        object.__setattr__(self, "belt_speed_m_s", float(self.belt_speed_m_s))
        object.__setattr__(self, "reach_s", {str(a): float(s) for a, s in self.reach_s.items()})
        for agent, s in self.reach_s.items():
            if agent not in AGENTS or not s > 0.0:
                raise ValueError(f"reach_s.{agent}: must be positive seconds for one of {', '.join(AGENTS)}, got {s}")

    def check_agents(self, agents: tuple[str, ...]) -> None:
        missing = [a for a in agents if a not in self.reach_s]
        if missing:
            raise ValueError(f"reach_s has no entry for {', '.join(missing)}")

    def reach(self, agent: str) -> ReachWindow:
        return ReachWindow(self.belt_speed_m_s, self.reach_s[agent])


def sorting_grammar() -> Grammar:
    """The sorting task's decisions: each consistent local state with interaction 0 (the
    flat index's first 48) and each action valid in it; the robot yields
    (`protocol.robot_yields`) in a Pick or a PlaceOnConveyor; a frame shows the onion's
    and the end-effector's location."""
    states = (decode_state(i) for i in range(N_LOCAL_STATES // 2))
    decisions = tuple((s, a) for s in states if s.is_consistent() for a in range(N_ACTIONS) if mdp.is_valid_action(s, a))
    return Grammar(decisions=decisions, transition=mdp.transition,
                   cut_short=(int(Action.Pick), int(Action.PlaceOnConveyor)),
                   yields=protocol.robot_yields, observed=("onion", "eef"))


SORTING = TaskSpec(
    name="sorting",
    summary="human-robot onion sorting on a conveyor (thesis 6.2.2)",
    domain="sorting-team",
    agents=AGENTS,
    state_factors=STATE_FACTORS,
    actions=ACTIONS,
    object_labels=("onion_good", "onion_blemished", "glove"),
    regions=REGIONS,
    parameters=SortingParameters,
    default_rig=Path(__file__).resolve().parents[2] / "rigs" / "sorting-cell.yaml",
    decode_state=decode_state,
    grammar=sorting_grammar(),
    protocol=protocol,
    vocabulary=mdp,
    geometry=regions,
    typed=typed,
)
