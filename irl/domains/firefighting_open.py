"""``firefighting-open``: the thesis's urban firefighting open team (7.3.1), as a domain
for trajectory datasets.

The rules, the local state and its index, the team id and the reward are
``hrcdata.irl.firefighting_open``'s (its docstring): agents ``agent_0`` … ``agent_2``
(a dataset lists the first 2 or 3: its ``--max-agents``), each agent's local state
``location + 9·(large + 10·(medium + 7·(small + 4·teammates)))``, 7560 states, six
actions (North, South, West, East, CallAgent, Extinguish). Datasets are format version 2:
every row carries the team id (bit i = ``agents[i]``) and whether the agent is absent.

What a tabular domain has and this one has not, and why:
- No tabular MDP. One agent's local view is not a Markov chain (the other agents put
  out the fires it sees), and a dense T over 7560 local states would hold 7560·6·7560
  (343 million) entries. ``Domain.mdp`` is a ``TablelessView`` (``hrcdata.irl.domains``): names and sizes, which is what
  datasets need; a tabular learner that asks it for T, features or a start distribution
  is refused with one line. The team learners step ``firefighting_open_env`` instead.
- No true weights on local (s, a) features: the reward is the team's, on (c, s, a)
  (``firefighting_open.REWARD_WEIGHTS`` on removed tenths, the step, present agents).
- No observation model at a noise level: a dense [S·A, S·A] model would be 45360²
  entries; datasets are exact or occluded (``hrcdata degrade --occlusion``), and any
  other noise comes with its own model (``--model``).
"""

from __future__ import annotations


import numpy as np

from hrcdata.datasets.trajectories import StateFactor
from hrcdata.errors import BadInputError
from hrcdata.irl import firefighting_open as F
from hrcdata.irl.domains import Domain, TablelessView

NAME = F.NAME
DEFAULT_AGENT = F.ALL_AGENTS[0]
GAMMA = 0.99  # episodes of 10-30 steps: the team's return is nearly undiscounted


def state_factors() -> tuple[StateFactor, ...]:
    return tuple(StateFactor(name, values) for name, values in F.FACTORS)


def _view(agent: str) -> TablelessView:
    return TablelessView(f"{NAME}:{agent}", NAME, F.N_STATES, F.N_ACTIONS, F.ACTIONS, GAMMA,
                         f"one agent's view of the open team is not a Markov chain and a dense one would be "
                         f"{F.N_STATES}×{F.N_ACTIONS}×{F.N_STATES}; learn it with a team learner on "
                         f"hrcdata.irl.firefighting_open_env")


def observation_model(noise: float) -> np.ndarray:
    raise BadInputError(f"domain {NAME!r} has no observation model at a noise level (a dense one would be "
                        f"{F.N_STATES * F.N_ACTIONS}² entries); degrade its datasets with --occlusion, or give "
                        f"a model file")


def make(agent: str = DEFAULT_AGENT) -> Domain:
    if agent not in F.ALL_AGENTS:
        raise BadInputError(f"domain {NAME!r} has agents {', '.join(F.ALL_AGENTS)}, not {agent!r}")
    return Domain(NAME, _view(agent), state_factors(), observation_model, 0.0,
                  agents=F.ALL_AGENTS, agent=agent, make_for_agent=make)
