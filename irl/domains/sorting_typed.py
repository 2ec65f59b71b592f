"""``sorting-typed``: the onion-sorting team with agent types, gestures and the robot's two
modes (thesis chapter 8; the rules are ``hrcdata.irl.sorting_typed``'s), as a domain for
trajectory datasets.

Agents ``robot`` and ``human``; each agent's local state onion × eef × prediction ×
interaction × type × indication, flat index ``base + 96·(type + 2·indication)`` with
``base`` the ``sorting-team`` index, 384 states; ten actions (the team's six, ThumbsUp,
ThumbsDown, SpeedUp, SlowDown; each agent has eight of them). Datasets are format version
3: every row also carries the agent's type name (``Unfatigued`` / ``Fatigued``,
``Collaborative`` / ``SuperCollaborative``) and its gesture (``ThumbsUp``, ...; ``none``).

As for the open teams, there is no tabular MDP of one agent's view (the other agent's type
and belief move what it sees): ``Domain.mdp`` is a ``TablelessView`` (``hrcdata.irl.domains``) (names, sizes, discount),
and a tabular learner that asks it for T, features or a start distribution is refused in
one line; the team learners step ``hrcdata.irl.sorting_typed.SortingTypedBatchEnv``. No
observation model at a noise level: datasets are exact or occluded.
"""

from __future__ import annotations


from hrcdata.datasets.trajectories import StateFactor
from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_typed as T
from hrcdata.irl.domains import Domain, TablelessView

NAME = T.NAME
GAMMA = 0.95  # the team Dec-MDP's (thesis 6.2.1)


def state_factors() -> tuple[StateFactor, ...]:
    return tuple(StateFactor(name, values) for name, values in T.STATE_FACTORS)


def _view(agent: str) -> TablelessView:
    return TablelessView(f"{NAME}:{agent}", NAME, T.N_STATES, T.N_ACTIONS, T.ACTIONS, GAMMA,
                         "one agent's view of the typed team is not a Markov chain; learn it with `hrcdata train "
                         "tb-dec-airl` (hrcdata.irl.sorting_typed)")


def observation_model(noise: float):
    raise BadInputError(f"domain {NAME!r} has no observation model at a noise level; its datasets are exact or "
                        f"occluded (--occlusion)")


def make(agent: str = "robot") -> Domain:
    if agent not in T.AGENTS:
        raise BadInputError(f"domain {NAME!r} has agents {', '.join(T.AGENTS)}, not {agent!r}")
    return Domain(NAME, _view(agent), state_factors(), observation_model, 0.0,
                  agents=T.AGENTS, agent=agent, make_for_agent=make)
