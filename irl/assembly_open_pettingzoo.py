"""The open assembly team as a PettingZoo ``ParallelEnv`` whose human enters and leaves
(pettingzoo 1.27+, gymnasium 1.x).

Same rules, local state, team id and reward as ``hrcdata.tasks.assembly`` (its ``mdp``
docstring documents them and the choices the thesis leaves open); this class steps one
team with the task's scalar ``team_step``, so the tests can hold the vectorised
``assembly_open_env`` against it.

- ``possible_agents``: ``robot``, ``human``; ``agents``: the current team. A reset starts
  with the robot alone (``closed=True``: both); the human appears in ``agents`` (and in
  the dicts ``step`` returns) from the step after the robot's call, and disappears from
  the step after it leaves. An agent outside the team is absent: it gets no observation
  and gives no action.
- observation: the agent's flat local state, ``Discrete(231)``; action ``Discrete(8)`` in
  ``hrcdata.tasks.assembly.ACTIONS`` order;
- rewards: the common team reward, the same for every present agent;
- termination of every present agent when the table is assembled; truncation after
  ``max_steps``; ``agents`` is empty after either; a human that left is neither (it is
  simply no longer in the team);
- ``reset(seed=, options={"order": [...]})``: the order is drawn from the seed (as
  ``assembly_open_env.order_for_seed``), or given (a preset of ``STUDY_ORDERS``);
- ``state()``: ``[team id, robot's local state, human's (-1 absent), done flags of the 8
  subtasks, the order]``;
- infos: ``team`` and ``global_state``; after a step ``completed``, ``entered``, ``left``.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from hrcdata.tasks import assembly as A


class AssemblyOpenParallelEnv(ParallelEnv):
    metadata = {"name": "hrcdata_assembly_open_v0", "render_modes": []}

    def __init__(self, max_steps: int = A.MAX_STEPS, closed: bool = False, order=None):
        self.possible_agents = list(A.AGENTS)
        self.max_steps, self.closed = int(max_steps), bool(closed)
        self.order = None if order is None else A.check_order(order)
        self.agents: list[str] = []
        self.np_random = np.random.default_rng()
        self._state = A.start_state(order=A.valid_orders()[0], closed=self.closed)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return spaces.Discrete(A.N_LOCAL_STATES)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(A.N_ACTIONS)

    @property
    def team(self) -> int:
        return self._state.team

    @property
    def joint_state(self) -> A.JointState:
        return self._state

    def state(self) -> np.ndarray:
        s = self._state
        return np.array([s.team, *s.locals(), *map(int, s.done), *s.order], dtype=np.int64)

    def _present(self) -> list[str]:
        return [a for a, x in zip(self.possible_agents, (self._state.robot, self._state.human)) if x is not None]

    def _observe(self):
        obs = {a: int(self._state.locals()[i]) for i, a in enumerate(self.possible_agents) if a in self.agents}
        infos = {a: {"team": self._state.team, "global_state": self.state()} for a in self.agents}
        return obs, infos

    def reset(self, seed=None, options=None):
        if seed is not None:
            for i, a in enumerate(self.possible_agents):
                self.action_space(a).seed(int(seed) + i)
            self.np_random = np.random.default_rng(seed)
        order = self.order
        if options and options.get("order") is not None:
            order = A.check_order(options["order"])
        self._state = A.start_state(order=order, rng=self.np_random, closed=self.closed)
        self.agents = self._present()
        return self._observe()

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() after the episode ended; call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for present agents {missing}")
        joint = [int(actions[a]) if a in self.agents else int(A.Action.NoOp) for a in self.possible_agents]
        out = A.team_step(self._state, joint)
        self._state = out.state
        self.agents = self._present()
        obs, infos = self._observe()
        for a in self.agents:
            infos[a].update(completed=out.completed, entered=out.entered, left=out.left)
        done = out.state.finished
        truncated = not done and out.state.t >= self.max_steps
        rewards = {a: out.reward for a in self.agents}
        terminations = {a: done for a in self.agents}
        truncations = {a: truncated for a in self.agents}
        if done or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos
