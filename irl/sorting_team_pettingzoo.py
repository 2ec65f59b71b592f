"""The sorting team Dec-MDP as a PettingZoo ``ParallelEnv`` (pettingzoo 1.27+, gymnasium 1.x).

Same rules, start distributions and evaluation reward as ``sorting_team_env`` (its
docstring documents them); this class steps one team with the rule functions of
``hrcdata.tasks.sorting`` directly (``LocalState``, ``transition``,
``with_interaction``), so the tests can hold the vectorised tables against it.

- agents ``robot`` and ``human``; observation: the agent's flat local state index,
  ``Discrete(96)`` (a Dec-MDP: each agent sees its own local state only); action
  ``Discrete(6)`` in ``hrcdata.tasks.sorting.ACTIONS`` order;
- rewards: the common evaluation reward, the same for both agents;
- no terminations; truncation of both agents after ``max_steps`` steps;
- ``state()``: the global state, both local indices ``[robot, human]``;
- infos: ``global_state``, and after a step ``adverse`` (an adverse interaction),
  ``correct`` / ``wrong`` (placements by this agent).
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from hrcdata.irl.sorting_team_env import ADVERSE_PENALTY, BELT_ACTIONS, MAX_STEPS, placement_score, start_states
from hrcdata.tasks import sorting as S


class SortingTeamParallelEnv(ParallelEnv):
    metadata = {"name": "hrcdata_sorting_team_v0", "render_modes": []}

    def __init__(self, start: str = "uniform", max_steps: int = MAX_STEPS):
        self.possible_agents = list(S.AGENTS)
        self.agents: list[str] = []
        self.start_pool = [int(s) for s in start_states(start)]
        self.max_steps = int(max_steps)
        self.np_random = np.random.default_rng()
        self._local: dict[str, S.LocalState] = {}
        self._t = 0

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return spaces.Discrete(S.N_LOCAL_STATES)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(S.N_ACTIONS)

    def state(self) -> np.ndarray:
        return np.array([self._local[a].index for a in self.possible_agents], dtype=np.int64)

    def _observe(self):
        obs = {a: int(self._local[a].index) for a in self.agents}
        return obs, {a: {"global_state": self.state()} for a in self.agents}

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
            for i, a in enumerate(self.possible_agents):
                self.action_space(a).seed(int(seed) + i)
        robot, human = (S.decode_state(self.start_pool[int(self.np_random.integers(len(self.start_pool)))])
                        for _ in range(2))
        robot, human = S.with_interaction(robot, human)
        self._local = {"robot": robot, "human": human}
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._observe()

    def _move(self, state: S.LocalState, action: int) -> S.LocalState:
        if not S.is_valid_action(state, action):
            return state.with_interaction(0)
        outcomes = S.transition(state, action)
        if len(outcomes) == 1:
            return outcomes[0][0]
        (first, p_first), (second, _) = outcomes
        return first if self.np_random.random() < p_first else second

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() after the episode ended; call reset()")
        acts = {a: int(actions[a]) for a in self.possible_agents}
        before = dict(self._local)
        belt = [S.is_valid_action(before[a], acts[a]) and acts[a] in BELT_ACTIONS for a in self.possible_agents]
        adverse = all(belt)
        scores = {a: placement_score(before[a], acts[a]) if S.is_valid_action(before[a], acts[a]) else 0.0
                  for a in self.possible_agents}
        robot, human = S.with_interaction(self._move(before["robot"], acts["robot"]),
                                          self._move(before["human"], acts["human"]))
        self._local = {"robot": robot, "human": human}
        self._t += 1
        reward = sum(scores.values()) - ADVERSE_PENALTY * adverse
        obs, infos = self._observe()
        for a in self.agents:
            infos[a].update(adverse=adverse, correct=int(scores[a] > 0), wrong=int(scores[a] < 0))
        rewards = {a: float(reward) for a in self.agents}
        terminations = {a: False for a in self.agents}
        truncations = {a: self._t >= self.max_steps for a in self.agents}
        if self._t >= self.max_steps:
            self.agents = []
        return obs, rewards, terminations, truncations, infos
