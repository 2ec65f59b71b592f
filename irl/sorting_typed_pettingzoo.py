"""The typed sorting team (``sorting_typed``) as a PettingZoo ``ParallelEnv``.

Same rules, start and reward as ``sorting_typed`` (its docstring); one team stepped with
``sorting_typed.step_one`` (the task's own rule functions), each agent's belief kept by
its exact Eq. 8.1 filter (``sorting_typed.FILTERS``) from the other's actions.

- agents ``robot`` and ``human``; observation: ``{"state": Discrete(384), "belief":
  Box(0, 1, (2,))}``: the agent's typed local state and its belief over the other's type
  (TB-Dec-MDP, 8.1.1: "Agent i makes decisions based on s_i and its belief about the
  other agents' joint type"); action ``Discrete(10)`` in ``sorting_typed.ACTIONS`` order;
- rewards: the common reward, the same for both agents;
- no terminations; truncation of both agents after ``max_steps`` steps;
- ``state()``: both typed local indices ``[robot, human]``;
- infos: ``type`` (the agent's type name), and after a step ``adverse``, ``placed``.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from hrcdata.irl import sorting_typed as T


class SortingTypedParallelEnv(ParallelEnv):
    metadata = {"name": "hrcdata_sorting_typed_v0", "render_modes": []}

    def __init__(self, max_steps: int = T.MAX_STEPS):
        self.possible_agents = list(T.AGENTS)
        self.agents: list[str] = []
        self.max_steps = int(max_steps)
        self.np_random = np.random.default_rng()
        self._joint = np.zeros(2, dtype=np.int64)
        self._preds = [f.reset(1) for f in T.FILTERS]
        self._t = 0

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return spaces.Dict({"state": spaces.Discrete(T.N_STATES),
                            "belief": spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float64)})

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(T.N_ACTIONS)

    def state(self) -> np.ndarray:
        return self._joint.copy()

    def beliefs(self) -> np.ndarray:
        """[2, 2]: each agent's belief over the other's type."""
        return np.stack([T.FILTERS[i].type_belief(self._preds[i])[0] for i in range(2)])

    def _observe(self):
        b = np.clip(self.beliefs(), 0.0, 1.0)
        obs = {a: {"state": int(self._joint[i]), "belief": b[i].astype(np.float64)}
               for i, a in enumerate(self.possible_agents) if a in self.agents}
        types = T.decode(self._joint)[1]
        infos = {a: {"type": T.TYPES[a][int(types[i])]} for i, a in enumerate(self.possible_agents)
                 if a in self.agents}
        return obs, infos

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
            for i, a in enumerate(self.possible_agents):
                self.action_space(a).seed(int(seed) + i)
                self.observation_space(a).seed(int(seed) + 10 + i)
        self._joint = T.start_states(1, self.np_random)[0]
        self._preds = [f.reset(1) for f in T.FILTERS]
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._observe()

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() after the episode ended; call reset()")
        a = [int(actions[agent]) for agent in self.possible_agents]
        u = self.np_random.random(4)
        before = self._joint.copy()
        robot, human, out = T.step_one(int(before[0]), int(before[1]), a[0], a[1], u)
        self._joint = np.array([robot, human], dtype=np.int64)
        self._preds = [T.FILTERS[i].update(self._preds[i], np.array([a[1 - i]])) for i in range(2)]
        self._t += 1
        obs, infos = self._observe()
        for agent in self.agents:
            infos[agent].update(adverse=out["adverse"], placed=out["placed"])
        rewards = {agent: float(out["reward"]) for agent in self.agents}
        terminations = {agent: False for agent in self.agents}
        truncations = {agent: self._t >= self.max_steps for agent in self.agents}
        if self._t >= self.max_steps:
            self.agents = []
        return obs, rewards, terminations, truncations, infos
