"""``assembly-open``: the table-assembly open team (thesis 7.3.2; the task's oDec-MDP,
``hrcdata.tasks.assembly``), as a domain for trajectory datasets.

Agents ``robot`` and ``human``; each agent's local state TaskName × TaskStatus × Collab,
flat index ``name + 11·(status + 7·collab)``, 231 states; eight actions (ChooseTask,
Pick, Place, HoldInPlace, ScrewIn, CallAgent, ResetTask, NoOp). Datasets are format
version 2: every row carries the team id c (1 the robot alone, 3 with the human) and
whether the agent is absent (the human before it is called in and after it leaves:
absent, which is not occluded).

As for ``firefighting-open`` (its module says it at length), there is no tabular MDP of
one agent's view: the other agent and the episode's order move what it sees, so a local
T is not a Markov chain. ``Domain.mdp`` is a ``TablelessView`` (``hrcdata.irl.domains``) (names, sizes, discount), and
a tabular learner that asks it for T, features or a start distribution is refused in one
line; the team learners step ``hrcdata.irl.assembly_open_env``. No true weights on local
features (the reward is the team's, on (c, s, a): ``hrcdata.tasks.assembly.
REWARD_WEIGHTS``), and no observation model at a noise level (datasets are exact,
occluded with ``--occlusion``, or come with their own model).
"""

from __future__ import annotations


import numpy as np

from hrcdata.datasets.trajectories import StateFactor
from hrcdata.errors import BadInputError
from hrcdata.irl.domains import Domain, TablelessView
from hrcdata.tasks import assembly as A

NAME = "assembly-open"
GAMMA = 0.99  # episodes of 20-30 steps: the team's return is nearly undiscounted


def state_factors() -> tuple[StateFactor, ...]:
    return tuple(StateFactor(name, values) for name, values in A.STATE_FACTORS)


def _view(agent: str) -> TablelessView:
    return TablelessView(f"{NAME}:{agent}", NAME, A.N_LOCAL_STATES, A.N_ACTIONS, A.ACTIONS, GAMMA,
                         "one agent's view of the open team is not a Markov chain; learn it with `hrcdata train "
                         "odec-airl` (hrcdata.irl.assembly_open_env)")


def observation_model(noise: float) -> np.ndarray:
    raise BadInputError(f"domain {NAME!r} has no observation model at a noise level; degrade its datasets with "
                        f"--occlusion, or give a model file")


def make(agent: str = "robot") -> Domain:
    if agent not in A.AGENTS:
        raise BadInputError(f"domain {NAME!r} has agents {', '.join(A.AGENTS)}, not {agent!r}")
    return Domain(NAME, _view(agent), state_factors(), observation_model, 0.0,
                  agents=A.AGENTS, agent=agent, make_for_agent=make)
