"""``sorting-team``: one agent's local view of the sorting cell's team Dec-MDP, as a
tabular MDP the single-agent learners (MMAP-BIRL and its baselines) can learn in.

The team Dec-MDP (``hrcdata.tasks.sorting``, thesis chapter 6.2.2) gives each agent a
local state (onion, eef, prediction, interaction), 96 in all, flat index
``onion + 4·(eef + 4·(prediction + 3·interaction))``, and six actions. This module
folds the other agent into the interaction factor:

- Transitions. A valid action moves the local state by ``tasks.sorting.transition``
  (Detect: Bad 0.4 / Good 0.6; Inspect: Bad stays Bad 0.9, Good turns Bad 0.3). An
  invalid action leaves the local state as it is (the agent's hand goes nowhere).
  The next state's interaction flag is 1 only if the agent then contends for the belt
  (``contends_for_belt``) and the other agent does too; the second event has
  probability ``q_other``, the share of the steps in which the agent contends that
  the other agent contends as well, under both agents' experts in the team Dec-MDP
  (exact: the long-run average of the joint Markov chain from the start, 2304 joint
  states; ``interaction_probabilities``).
- Yielding (the robot only; ``tasks.sorting.protocol.robot_yields``, the cell's rule):
  the human has priority, so when the robot's Pick or PlaceOnConveyor (the actions
  that take its hand into the belt, ``protocol.contends``) is chosen outside an
  interaction and the human then contends (probability ``q_other``), the robot cuts it
  short: its local state stays as it was, with the interaction flag set. The cell's
  ground truth shows it in ~5 % of the robot's steps (a Pick or PlaceOnConveyor
  followed by the same state in interaction); without this rule those steps had
  probability 0 and MMAP-BIRL refused the robot's trajectories. The joint chain of
  ``interaction_probabilities`` does not model the cut (it only delays the robot).
- Start: any consistent state, uniformly. A recording (and so an extracted trajectory)
  begins wherever the team is in its task, not only with nothing in focus and the hand
  at home (state 12, where the cell's episodes begin); a point mass there would give
  every trajectory that starts elsewhere probability 0.
- γ = 0.95 (the thesis's Dec-AIRL discount).
- Features on (s, a), Boolean, each only for a valid action:
  0 ``good_on_conveyor``: PlaceOnConveyor of an inspected onion predicted Good
  (onion in front);
  1 ``bad_on_conveyor``: PlaceOnConveyor of an onion predicted Bad;
  2 ``good_in_bin``: PlaceInBin of an onion predicted Good;
  3 ``bad_in_bin``: PlaceInBin of an onion predicted Bad;
  4 ``uninspected_good_on_conveyor``: PlaceOnConveyor of an onion predicted Good at
  home, from the first look only;
  5 ``acts_in_interaction``: any action but Noop in an interaction state.
- True weights: the thesis's evaluation reward (+1 a correct placement, −1 a wrong
  one, −3 when the robot acts in an interaction state) on the predictions, with an
  uninspected Good placement worth 0: one look cannot be trusted (an inspection shows
  a blemish on 30 % of them), which is why both experts inspect first. The robot gets
  ``[1, −1, −1, 1, 0, −3]``; the human, who has priority at the belt, ``[1, −1, −1, 1,
  0, 0]``. Under these weights each agent's scripted expert
  (``expert_policy_table``) is optimal in every consistent state (tested).
- Observation model at a noise level: a known prediction is seen flipped (Bad ↔ Good)
  with that probability, as for ``sorting-single``; datasets extracted from recordings
  carry their own estimated model instead.

``Domain.for_agent(agent)`` gives the agent's MDP (its own ``q_other`` and true
weights); ``get_domain("sorting-team")`` is the human's view, the agent whose
trajectories the thesis learns from.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
from scipy import sparse

from hrcdata.datasets.observation_models import state_noise_model
from hrcdata.datasets.trajectories import StateFactor
from hrcdata.irl.domains import Domain, state_names
from hrcdata.irl.mdp import TabularMDP
from hrcdata.tasks import sorting as S

NAME = "sorting-team"
FEATURES = ("good_on_conveyor", "bad_on_conveyor", "good_in_bin", "bad_in_bin", "uninspected_good_on_conveyor",
            "acts_in_interaction")
TRUE_WEIGHTS = {"robot": (1.0, -1.0, -1.0, 1.0, 0.0, -3.0), "human": (1.0, -1.0, -1.0, 1.0, 0.0, 0.0)}
DEFAULT_AGENT = "human"
GAMMA = 0.95
DEFAULT_NOISE = 0.3
START_STATE = S.LocalState(S.Onion.Unknown, S.Eef.AtHome, S.Prediction.Unknown, 0).index
# Steps of the joint chain averaged for the interaction probabilities (its mixing
# time is tens of steps; the average changes by < 1e-3 past a few hundred).
_AVERAGE_STEPS = 2000


def state_factors() -> tuple[StateFactor, ...]:
    return tuple(StateFactor(name, values) for name, values in S.STATE_FACTORS)


@functools.lru_cache(maxsize=None)
def interaction_probabilities() -> dict[str, float]:
    """agent -> P(the other agent contends for the belt | this agent contends), the
    long-run average under both experts in the team Dec-MDP (module docstring)."""
    base = [s for s in range(S.N_LOCAL_STATES) if s < S.N_LOCAL_STATES // 2]  # interaction 0
    index = {s: i for i, s in enumerate(base)}
    n = len(base)
    policies = {agent: S.expert_policy_table(agent) for agent in S.AGENTS}
    # Joint transition matrix over (robot, human) local states without the flag.
    rows, cols, probs = [], [], []
    contends = np.array([S.contends_for_belt(S.decode_state(s)) for s in base])
    for r, h in itertools.product(range(n), range(n)):
        robot, human = S.with_interaction(S.decode_state(base[r]), S.decode_state(base[h]))
        outcomes = []
        for agent, state in (("robot", robot), ("human", human)):
            action = policies[agent][state.index]
            outcomes.append(S.transition(state, action) if S.is_valid_action(state, action)
                            else ((state.with_interaction(0), 1.0),))
        for (r2, pr), (h2, ph) in itertools.product(*outcomes):
            rows.append(r * n + h)
            cols.append(index[r2.index] * n + index[h2.index])
            probs.append(pr * ph)
    P_T = sparse.csr_matrix((probs, (cols, rows)), shape=(n * n, n * n))  # transposed: dist_next = P_T @ dist
    dist = np.zeros(n * n)
    dist[index[START_STATE] * n + index[START_STATE]] = 1.0
    average = np.zeros(n * n)
    for _ in range(_AVERAGE_STEPS):
        dist = P_T @ dist
        average += dist
    joint = (average / _AVERAGE_STEPS).reshape(n, n)  # [robot, human]
    both = float(joint[np.ix_(contends, contends)].sum())
    return {"robot": both / float(joint[contends, :].sum()), "human": both / float(joint[:, contends].sum())}


def cut_short_by_the_other(state: S.LocalState, action: int) -> bool:
    """Whether a yielding agent's `action` in `state` is cut short when the other agent
    contends: a valid belt action (Pick, PlaceOnConveyor) chosen outside an interaction."""
    from hrcdata.tasks.sorting.protocol import contends, robot_yields

    if state.interaction or action == S.Action.Noop or not S.is_valid_action(state, action):
        return False
    held = state.onion in (S.Onion.InFront, S.Onion.AtHome)
    return contends(action, state, held, hand_over_belt=False) and robot_yields(state.with_interaction(1), action)


def transitions(q_other: float, yields: bool = False) -> np.ndarray:
    """T [96, 6, 96] with the other agent contending with probability ``q_other``;
    ``yields``: the agent cuts its belt actions short then (the robot; module docstring)."""
    T = np.zeros((S.N_LOCAL_STATES, S.N_ACTIONS, S.N_LOCAL_STATES))
    for s, a in itertools.product(range(S.N_LOCAL_STATES), range(S.N_ACTIONS)):
        state = S.decode_state(s)
        outcomes = S.transition(state, a) if S.is_valid_action(state, a) else ((state.with_interaction(0), 1.0),)
        if yields and cut_short_by_the_other(state, a):
            T[s, a, state.with_interaction(1).index] += q_other
            outcomes = tuple((nxt, p * (1.0 - q_other)) for nxt, p in outcomes)
        for nxt, p in outcomes:
            if S.contends_for_belt(nxt):
                T[s, a, nxt.with_interaction(1).index] += p * q_other
                T[s, a, nxt.index] += p * (1.0 - q_other)
            else:
                T[s, a, nxt.index] += p
    return T


def features() -> np.ndarray:
    phi = np.zeros((S.N_LOCAL_STATES, S.N_ACTIONS, len(FEATURES)))
    for s, a in itertools.product(range(S.N_LOCAL_STATES), range(S.N_ACTIONS)):
        state = S.decode_state(s)
        if not S.is_valid_action(state, a):
            continue
        good = state.prediction == S.Prediction.Good
        if a == S.Action.PlaceOnConveyor:
            if not good:
                phi[s, a, 1] = 1.0
            elif state.onion == S.Onion.InFront:
                phi[s, a, 0] = 1.0
            else:
                phi[s, a, 4] = 1.0
        elif a == S.Action.PlaceInBin:
            phi[s, a, 2 if good else 3] = 1.0
        if state.interaction and a != S.Action.Noop:
            phi[s, a, 5] = 1.0
    return phi


def observation_model(noise: float = DEFAULT_NOISE) -> np.ndarray:
    """A known prediction seen flipped with probability ``noise``; the rest as it is."""
    confusions = {}
    for s in range(S.N_LOCAL_STATES):
        state = S.decode_state(s)
        if state.prediction != S.Prediction.Unknown:
            other = S.Prediction.Good if state.prediction == S.Prediction.Bad else S.Prediction.Bad
            seen = S.LocalState(state.onion, state.eef, other, state.interaction)
            confusions[s] = {seen.index: float(noise)}
    return state_noise_model(S.N_LOCAL_STATES, S.N_ACTIONS, confusions)


def consistent_states() -> tuple[int, ...]:
    """Local states that can occur (``LocalState.is_consistent``; an interaction only
    where the agent contends for the belt)."""
    out = []
    for s in range(S.N_LOCAL_STATES):
        state = S.decode_state(s)
        if state.is_consistent() and (not state.interaction or S.contends_for_belt(state)):
            out.append(s)
    return tuple(out)


def make_mdp(agent: str) -> TabularMDP:
    if agent not in S.AGENTS:
        raise ValueError(f"agent must be one of {S.AGENTS}, got {agent!r}")
    start = np.zeros(S.N_LOCAL_STATES)
    start[list(consistent_states())] = 1.0
    start /= start.sum()
    return TabularMDP(T=transitions(interaction_probabilities()[agent], yields=agent == "robot"), features=features(),
                      gamma=GAMMA,
                      start=start, true_weights=np.array(TRUE_WEIGHTS[agent]),
                      state_names=state_names(state_factors()), action_names=S.ACTIONS, name=f"{NAME}:{agent}",
                      feature_names=FEATURES)


def make(agent: str = DEFAULT_AGENT) -> Domain:
    return Domain(NAME, make_mdp(agent), state_factors(), observation_model, DEFAULT_NOISE,
                  agents=S.AGENTS, agent=agent, make_for_agent=make)
