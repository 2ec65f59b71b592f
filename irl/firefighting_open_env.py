"""The open firefighting team (``firefighting_open``, thesis 7.3.1) as a vectorised numpy
batch: ``n_envs`` teams stepped together, auto-reset when an episode ends.

The rules, the local state, the team id and the reward are ``firefighting_open``'s (its
docstring documents them and the choices the thesis leaves open); this module applies
its tables (``MOVE``, ``FIRE_AT``, ``RADIX``) to arrays, so one step of many teams is a
handful of numpy operations. The PettingZoo form (``firefighting_open_pettingzoo``) steps
one team with the scalar rule functions; the tests hold the two against each other.

Arrays (n = ``n_envs``, N = ``max_agents``):
- ``cells`` [n, N]: each possible agent's cell, -1 where it is absent;
- ``levels`` [n, 3]: the fires' intensities in tenths (large, medium, small);
- ``team`` [n]: the team id c, bit i = agent i present;
- ``local`` [n, N]: each agent's flat local state, -1 where it is absent.

Present agents are always agents 0 … k−1 (agents enter in order), so the agent that
enters on a call is agent ``k``, the number present.
"""

from __future__ import annotations

import numpy as np

from hrcdata.irl import firefighting_open as F


def local_states(cells: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """[n, N] flat local states of the agents at ``cells`` [n, N] (-1 absent) with the
    fires at ``levels`` [n, 3]; -1 for absent agents."""
    present = cells >= 0
    same = (cells[:, :, None] == cells[:, None, :]) & present[:, :, None] & present[:, None, :]
    teammates = np.minimum(same.sum(axis=2) - 1, F.MAX_TEAMMATES)
    fires = levels @ F.RADIX[1:4]
    local = cells * F.RADIX[0] + fires[:, None] + teammates * F.RADIX[4]
    return np.where(present, local, -1)


def batch_step(cells: np.ndarray, levels: np.ndarray, actions: np.ndarray, max_agents: int):
    """One joint step of n teams (``firefighting_open.team_step`` on arrays): (next cells,
    next levels, reward [n], removed tenths [n], the agent that entered [n], -1 none)."""
    n, N = cells.shape
    present = cells >= 0
    acts = np.where(present, actions, 0)
    if ((acts < 0) | (acts >= F.N_ACTIONS)).any():
        raise ValueError(f"actions must be in [0, {F.N_ACTIONS})")
    here = F.FIRE_AT[np.where(present, cells, 0)]  # the fire at each agent's cell, -1 none
    extinguish = present & (acts == F.EXTINGUISH) & (here >= 0)
    crews = np.stack([(extinguish & (here == f)).sum(axis=1) for f in range(len(F.FIRES))], axis=1)
    removed_per_fire = np.minimum(crews, levels)
    new_levels = levels - removed_per_fire
    new_cells = np.where(present, F.MOVE[np.where(present, cells, 0), acts], -1)
    n_present = present.sum(axis=1)
    calls = present & (acts == F.CALL)
    enters = calls.any(axis=1) & (n_present < max_agents)
    called = np.where(enters, n_present, -1)
    rows = np.flatnonzero(enters)
    if rows.size:
        caller = calls[rows].argmax(axis=1)  # the lowest-numbered caller
        new_cells[rows, n_present[rows]] = new_cells[rows, caller]
    removed = removed_per_fire.sum(axis=1)
    w_removed, w_step, w_present = F.REWARD_WEIGHTS
    reward = w_removed * removed + w_step + w_present * n_present
    return new_cells, new_levels, reward, removed, called


class FirefightingOpenBatchEnv:
    """``n_envs`` open firefighting teams stepped together in numpy, auto-reset at the
    episode's end (every fire out, or ``max_steps``).

    ``reset(seeds=None)`` returns the local states [n, N] (-1 absent); with ``seeds`` (one
    int per team) team k's start cell is drawn as ``FirefightingOpenParallelEnv.reset(seed=
    seeds[k])`` draws it, so the two forms can be compared episode for episode. Later
    resets draw from the batch's own generator (``seed``). ``start_cell`` fixes the start.
    ``closed``: the closed team (the Dec-AIRL baseline's, thesis Table 7.1): every possible
    agent present from t = 0, all at the start cell; the rules, reward and start draw are
    the open team's (a CallAgent then changes nothing).
    ``step(actions [n, N])`` (absent agents' entries ignored) returns a dict with
    ``local`` and ``team`` (after any reset), ``next_local`` / ``next_team`` / ``next_levels``
    (the true successor, also at an episode's end), ``reward``, ``removed``, ``called``,
    ``terminated`` and ``truncated`` (each [n])."""

    def __init__(self, n_envs: int, max_agents: int = 3, seed: int | np.random.SeedSequence = 0,
                 max_steps: int = F.MAX_STEPS, start_cell: int | None = None, closed: bool = False):
        F.agents(max_agents)
        if n_envs < 1 or max_steps < 1:
            raise ValueError("need at least one environment and one step per episode")
        if start_cell is not None and not 0 <= start_cell < F.N_CELLS:
            raise ValueError(f"start cell must be in [0, {F.N_CELLS})")
        self.n_envs, self.max_agents, self.max_steps = int(n_envs), int(max_agents), int(max_steps)
        self.start_cell, self.closed = start_cell, bool(closed)
        self.rng = np.random.default_rng(seed)
        self.cells = np.full((self.n_envs, self.max_agents), -1, dtype=np.int64)
        self.levels = np.tile(np.array(F.START_LEVELS, dtype=np.int64), (self.n_envs, 1))
        self.t = np.zeros(self.n_envs, dtype=np.int64)

    @property
    def team(self) -> np.ndarray:
        return ((self.cells >= 0) * (1 << np.arange(self.max_agents))).sum(axis=1)

    @property
    def local(self) -> np.ndarray:
        return local_states(self.cells, self.levels)

    def _start(self, rows: np.ndarray, cells: np.ndarray) -> None:
        if self.closed:
            self.cells[rows] = np.asarray(cells, dtype=np.int64).reshape(-1, 1)
        else:
            self.cells[rows] = -1
            self.cells[rows, 0] = cells
        self.levels[rows] = F.START_LEVELS
        self.t[rows] = 0

    def _draw_cells(self, n: int) -> np.ndarray:
        if self.start_cell is not None:
            return np.full(n, self.start_cell, dtype=np.int64)
        return self.rng.integers(F.N_CELLS, size=n)

    def reset(self, seeds=None) -> np.ndarray:
        if seeds is None:
            cells = self._draw_cells(self.n_envs)
        else:
            seeds = list(seeds)
            if len(seeds) != self.n_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.n_envs} environments")
            cells = np.array([start_cell_for_seed(s) if self.start_cell is None else self.start_cell
                              for s in seeds], dtype=np.int64)
        self._start(np.arange(self.n_envs), cells)
        return self.local

    def step(self, actions: np.ndarray) -> dict:
        actions = np.asarray(actions, dtype=np.int64).reshape(self.n_envs, self.max_agents)
        cells, levels, reward, removed, called = batch_step(self.cells, self.levels, actions, self.max_agents)
        self.cells, self.levels = cells, levels
        self.t += 1
        terminated = levels.sum(axis=1) == 0
        truncated = ~terminated & (self.t >= self.max_steps)
        out = {"next_local": self.local, "next_team": self.team, "next_levels": levels.copy(), "reward": reward,
               "removed": removed, "called": called, "terminated": terminated, "truncated": truncated}
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            self._start(done, self._draw_cells(done.size))
        out["local"], out["team"] = self.local, self.team
        return out


def start_cell_for_seed(seed: int) -> int:
    """The start cell a team reset with ``seed`` draws (the PettingZoo form's rule)."""
    return int(np.random.default_rng(seed).integers(F.N_CELLS))


def expert_actions(local: np.ndarray, team: np.ndarray, max_agents: int, call_rule: str = "pays") -> np.ndarray:
    """[n, N] scripted expert actions (``firefighting_open.expert_action``) of teams in
    local states [n, N] with team ids [n]; 0 for absent agents."""
    table = F.expert_table(max_agents, call_rule)
    n, N = local.shape
    agent = np.broadcast_to(np.arange(N), (n, N))
    acts = table[np.broadcast_to(team[:, None], (n, N)), agent, np.maximum(local, 0)]
    return np.where(local >= 0, acts, 0)


def first_episodes(env, act, max_steps: int, local=None, team=None) -> dict:
    """The first episode of each of ``env``'s teams (reset already) under ``act(local
    [n, N], team [n]) -> actions [n, N]``: arrays [n, max_steps] ``team``, ``reward``,
    ``length`` [n] (its steps), ``done`` [n] (every fire out), and [n, max_steps, N]
    ``local`` (-1 absent) and ``action`` (-1 absent); entries past an episode's length are
    -1 (team 0). The one rollout loop of the expert's datasets and the experiments."""
    n, N = env.n_envs, env.max_agents
    local = env.local if local is None else local
    team = env.team if team is None else team
    out = {"local": np.full((n, max_steps, N), -1, dtype=np.int64),
           "action": np.full((n, max_steps, N), -1, dtype=np.int64),
           "team": np.zeros((n, max_steps), dtype=np.int64), "reward": np.zeros((n, max_steps)),
           "length": np.full(n, max_steps, dtype=np.int64), "done": np.zeros(n, dtype=bool)}
    running = np.ones(n, dtype=bool)
    for t in range(max_steps):
        actions = np.asarray(act(local, team), dtype=np.int64)
        rows = np.flatnonzero(running)
        out["local"][rows, t] = local[rows]
        out["action"][rows, t] = np.where(local[rows] >= 0, actions[rows], -1)
        out["team"][rows, t] = team[rows]
        step = env.step(actions)
        out["reward"][rows, t] = step["reward"][rows]
        ended = running & (step["terminated"] | step["truncated"])
        out["length"][ended] = t + 1
        out["done"][ended & step["terminated"]] = True
        running &= ~ended
        local, team = step["local"], step["team"]
        if not running.any():
            break
    return out
