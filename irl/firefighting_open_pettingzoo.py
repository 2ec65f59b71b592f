"""The open firefighting team as a PettingZoo ``ParallelEnv`` whose agents enter
(pettingzoo 1.27+, gymnasium 1.x).

Same rules, local state, team id and reward as ``firefighting_open`` (its docstring
documents them and the choices the thesis leaves open); this class steps one team with
the scalar rule functions (``team_step``, ``TeamState.local``), so the tests can hold the
vectorised ``firefighting_open_env`` against it.

- ``possible_agents``: ``agent_0`` … ``agent_{N-1}`` (N = ``max_agents``, 2 or 3), fixed;
  ``agents``: the current team. A reset starts with ``agent_0`` alone; an agent called in
  appears in ``agents`` (and in the dicts ``step`` returns) from the step after the call.
  An agent outside the team is absent: it gets no observation and gives no action.
- observation: the agent's flat local state, ``Discrete(7560)``; action ``Discrete(6)`` in
  ``firefighting_open.ACTIONS`` order;
- rewards: the common team reward, the same for every present agent;
- termination of every present agent when every fire is out; truncation after
  ``max_steps`` steps; ``agents`` is empty after either;
- ``reset(seed=, options={"start_cell": c})``: the start cell is drawn from the seed
  (as ``firefighting_open_env.start_cell_for_seed``), or given;
- ``state()``: the global state ``[team id, cell of each possible agent (-1 absent),
  large, medium, small]``;
- infos: ``team`` (the team id c) and ``global_state``; after a step ``removed`` (tenths
  put out in the step) and ``called`` (the agent that entered, or None).

A never-called agent is neither terminated nor truncated at the episode's end (it never
was in the episode), so pettingzoo's API test warns that not every possible agent
finished; that is what an open team is.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from hrcdata.irl import firefighting_open as F
from hrcdata.irl.firefighting_open_env import start_cell_for_seed


class FirefightingOpenParallelEnv(ParallelEnv):
    metadata = {"name": "hrcdata_firefighting_open_v0", "render_modes": []}

    def __init__(self, max_agents: int = 3, max_steps: int = F.MAX_STEPS, start_cell: int | None = None):
        self.possible_agents = list(F.agents(max_agents))
        self.max_agents = int(max_agents)
        self.max_steps = int(max_steps)
        self.start_cell = start_cell
        self.agents: list[str] = []
        self.np_random = np.random.default_rng()
        self._state = F.start_state(self.max_agents, 0)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return spaces.Discrete(F.N_STATES)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(F.N_ACTIONS)

    @property
    def team(self) -> int:
        return self._state.team

    def state(self) -> np.ndarray:
        cells = [-1 if c is None else c for c in self._state.cells]
        return np.array([self._state.team, *cells, *self._state.levels], dtype=np.int64)

    def _observe(self):
        index = {a: i for i, a in enumerate(self.possible_agents)}
        obs = {a: int(self._state.local(index[a])) for a in self.agents}
        infos = {a: {"team": self._state.team, "global_state": self.state()} for a in self.agents}
        return obs, infos

    def reset(self, seed=None, options=None):
        if seed is not None:
            for i, a in enumerate(self.possible_agents):
                self.action_space(a).seed(int(seed) + i)
            start = start_cell_for_seed(int(seed))
            self.np_random = np.random.default_rng(seed)
            self.np_random.integers(F.N_CELLS)  # the draw start_cell_for_seed made
        else:
            start = int(self.np_random.integers(F.N_CELLS))
        if self.start_cell is not None:
            start = self.start_cell
        if options and options.get("start_cell") is not None:
            start = int(options["start_cell"])  # e.g. the cell a batch env drew
        self._state = F.start_state(self.max_agents, start)
        self.agents = [self.possible_agents[0]]
        return self._observe()

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() after the episode ended; call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for present agents {missing}")
        joint = [int(actions[a]) if a in self.agents else 0 for a in self.possible_agents]
        out = F.team_step(self._state, joint, self.max_agents)
        self._state = out.state
        self.agents = [a for a, c in zip(self.possible_agents, out.state.cells) if c is not None]
        obs, infos = self._observe()
        called = self.possible_agents[out.called] if out.called >= 0 else None
        for a in self.agents:
            infos[a].update(removed=out.removed, called=called)
        done = out.state.done
        truncated = not done and out.state.t >= self.max_steps
        rewards = {a: out.reward for a in self.agents}
        terminations = {a: done for a in self.agents}
        truncations = {a: truncated for a in self.agents}
        if done or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos
