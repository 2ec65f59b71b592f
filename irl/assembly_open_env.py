"""The open assembly team (``hrcdata.tasks.assembly``, thesis 7.3.2) as a vectorised numpy
batch: ``n_envs`` teams stepped together, auto-reset when an episode ends.

The rules, the local state, the team id and the reward are the task's (``hrcdata.tasks.
assembly.mdp``'s docstring documents them and the choices the thesis leaves open); this
module applies them to arrays, with the validity of every (agent, local state, action)
tabulated from the task's own ``is_valid_action``. The PettingZoo form
(``assembly_open_pettingzoo``) steps one team with the task's scalar ``team_step``; the
tests hold the two against each other step for step.

Arrays (n = ``n_envs``; agents robot = 0, human = 1):
- ``order`` [n, 8]: each episode's subtask order; ``done`` [n, 8]: subtasks done;
- ``local`` [n, 2]: each agent's flat local state, -1 while the human is absent;
- ``team`` [n]: the team id c (1 the robot alone, 3 both).

``closed=True`` is the closed team (Dec-AIRL's): both agents present from t = 0, nobody
leaves (the task's choice 8).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from hrcdata.tasks import assembly as A

NAME = "assembly-open"
AGENTS = A.AGENTS
MAX_AGENTS = len(AGENTS)
N_STATES, N_ACTIONS = A.N_LOCAL_STATES, A.N_ACTIONS
FACTOR_SIZES = (A.N_NAMES, A.N_STATUSES, A.N_COLLABS)
RADIX = np.array([1, A.N_NAMES, A.N_NAMES * A.N_STATUSES], dtype=np.int64)
ORDERS = np.array(A.valid_orders(), dtype=np.int64)
# [2, 231, 8]: does action a do anything for agent i in local state s (the task's rule)
VALID = np.array([[[A.is_valid_action(A.decode_state(s), a, i) for a in range(N_ACTIONS)]
                   for s in range(N_STATES)] for i in range(MAX_AGENTS)])
# Precondition of each subtask, 8 (a column that is always done) where it has none.
PRE = np.array([8 if p is None else int(p) for p in A.PRECONDITION], dtype=np.int64)
PLACING = np.array([A.is_placing(k) for k in range(A.N_SUBTASKS)] + [False])
SCREWING = np.array([A.is_screwing(k) for k in range(A.N_SUBTASKS)] + [False])


def _own_table() -> np.ndarray:
    """[2, 231, 8] an agent's next local state after its own Pick, Place or plain
    ResetTask (the task's choice 5); every other entry (ChooseTask, an interrupted reset,
    the joint screwing, the call, an invalid action) is the state itself, and
    ``batch_step`` applies those rules."""
    table = np.tile(np.arange(N_STATES)[None, :, None], (MAX_AGENTS, 1, N_ACTIONS))
    for i in range(MAX_AGENTS):
        for s in range(N_STATES):
            x = A.decode_state(s)
            if A.is_valid_action(x, A.Action.Pick, i):
                table[i, s, A.Action.Pick] = A.encode_state(x.name, A.Status.Picked, x.collab)
            if A.is_valid_action(x, A.Action.Place, i):
                table[i, s, A.Action.Place] = A.encode_state(x.name, A.Status.Placed, x.collab)
            if A.is_valid_action(x, A.Action.ResetTask, i) and x.status != A.Status.Interrupted:
                table[i, s, A.Action.ResetTask] = A.encode_state(A.Name.None_, A.Status.NotStarted, x.collab)
    return table


OWN = _own_table()
# The enums' values as plain ints (an IntEnum's attribute lookup costs a Python call a
# time, and a batch step makes hundreds of them).
St, Nm, Co, Ac = (SimpleNamespace(**{m.name: int(m.value) for m in enum})
                  for enum in (A.Status, A.Name, A.Collab, A.Action))


def decode(local: np.ndarray):
    """(name, status, collab) arrays of flat local states (-1 rows decode as state 0)."""
    s = np.maximum(local, 0)
    return s % A.N_NAMES, (s // A.N_NAMES) % A.N_STATUSES, s // (A.N_NAMES * A.N_STATUSES)


def encode(name, status, collab) -> np.ndarray:
    return name + A.N_NAMES * (status + A.N_STATUSES * collab)


def _subtask(name: np.ndarray) -> np.ndarray:
    """The subtask of a TaskName (8 for None, Wait, Finished)."""
    return np.where((name >= 1) & (name <= A.N_SUBTASKS), name - 1, 8)


def _holds(name, status, present) -> np.ndarray:
    k = _subtask(name)
    return np.where(present & (k < 8) & (status != St.Placed) & (status != St.Screwed), k, 8)


def _choose(order, done9, taken, human: bool) -> np.ndarray:
    """[n] the first subtask of each order available to the agent (8: none; the task's
    ``available``). ``done9`` / ``taken`` are [n, 9] with column 8 for 'none'."""
    rows = np.arange(len(order))[:, None]
    ok = ~done9[rows, order] & ~taken[rows, order] & done9[rows, PRE[order]]
    if human:
        ok &= PLACING[order]
    first = ok.argmax(axis=1)
    return np.where(ok.any(axis=1), order[np.arange(len(order)), first], 8)


def batch_step(order, done, local, actions, closed: bool = False):
    """One joint step of n teams (the task's ``team_step`` on arrays): (next done [n, 8],
    next local [n, 2], reward [n], completed [n], entered [n], left [n])."""
    n = len(local)
    rows = np.arange(n)
    hp = local[:, 1] >= 0
    a_r = np.asarray(actions[:, 0], dtype=np.int64)
    a_h = np.where(hp, actions[:, 1], Ac.NoOp).astype(np.int64)
    if ((a_r < 0) | (a_r >= N_ACTIONS) | (a_h < 0) | (a_h >= N_ACTIONS)).any():
        raise ValueError(f"actions must be in [0, {N_ACTIONS})")
    rn, rs, _ = decode(local[:, 0])
    hn, hs, hc = decode(local[:, 1])
    valid_r = VALID[0, local[:, 0], a_r]
    valid_h = hp & VALID[1, np.maximum(local[:, 1], 0), a_h]
    done9 = np.concatenate([done, np.ones((n, 1), dtype=bool)], axis=1)
    before = done9.copy()  # ChooseTask sees the state before the step (the task's rule)
    taken = np.zeros((n, 9), dtype=bool)
    taken[rows, _holds(rn, rs, np.ones(n, dtype=bool))] = True
    taken[rows, _holds(hn, hs, hp)] = True
    taken[:, 8] = False
    completed = np.zeros(n, dtype=np.int64)
    new = {}
    for who, (loc, a, valid) in enumerate(((local[:, 0], a_r, valid_r), (np.maximum(local[:, 1], 0), a_h, valid_h))):
        # Pick, Place and a plain ResetTask by table; ChooseTask and an interrupted reset below.
        nm, st, co = decode(OWN[who, loc, a])
        m = valid & (a == Ac.Place)
        if m.any():
            done9[rows[m], _subtask(nm[m])] = True
            completed += m
        m = valid & (a == Ac.ChooseTask)
        if m.any():
            got = _choose(order, before, taken, human=who == 1)
            gm = m & (got < 8)
            nm = np.where(m, np.where(got < 8, got + 1, Nm.Wait), nm)
            st = np.where(m, St.NotStarted, st)
            if who == 1:
                co = np.where(gm, Co.partial, co)
            taken[rows[gm], got[gm]] = True
        inter = valid & (a == Ac.ResetTask) & (decode(loc)[1] == St.Interrupted)
        if inter.any():
            nm, st, co = np.where(inter, rn, nm), np.where(inter, St.Called, st), np.where(inter, Co.full, co)
        new[who] = [nm, st, co]
    (nrn, nrs, nrc), (nhn, nhs, nhc) = new[0], new[1]
    # The screwing: both on it, one holds and the other screws.
    rk = _subtask(rn)
    pair = ((a_r == Ac.HoldInPlace) & (a_h == Ac.ScrewIn)) | ((a_r == Ac.ScrewIn) & (a_h == Ac.HoldInPlace))
    both = hp & SCREWING[rk] & (rk == _subtask(hn)) & (rs == hs) & ((rs == St.Called) | (rs == St.HalfScrewed)) & pair
    half, whole = both & (rs == St.Called), both & (rs == St.HalfScrewed)
    nrs = np.where(half, St.HalfScrewed, np.where(whole, St.Screwed, nrs))
    nhs = np.where(half, St.HalfScrewed, np.where(whole, St.Screwed, nhs))
    nhc = np.where(whole, Co.unavailable, nhc)
    done9[rows[whole], rk[whole]] = True
    completed += whole
    # The call, then a leave.
    calls = valid_r & (a_r == Ac.CallAgent)
    nrs = np.where(calls, St.Called, nrs)
    entered = calls & ~hp
    busy = hp & PLACING[_subtask(nhn)] & ((nhs == St.NotStarted) | (nhs == St.Picked))
    interrupt = calls & busy
    summon = calls & ~busy
    nhn = np.where(summon, nrn, nhn)
    nhs = np.where(interrupt, St.Interrupted, np.where(summon, St.Called, nhs))
    nhc = np.where(calls, Co.full, nhc)
    left = ~calls & hp & (not closed) & (a_h == Ac.NoOp) & (hc == Co.unavailable)
    h_next = (hp | entered) & ~left
    # The robot's Collab follows the team.
    nrc = np.where(~h_next, Co.unavailable,
                   np.where(SCREWING[_subtask(nrn)] & ((nrs == St.Called) | (nrs == St.HalfScrewed)), Co.full,
                            Co.partial))
    new_done = done9[:, :8]
    fin = new_done.all(axis=1)
    nrn = np.where(fin, Nm.Finished, nrn)
    nhn = np.where(fin, Nm.Finished, nhn)
    nxt = np.stack([encode(nrn, nrs, nrc), np.where(h_next, encode(nhn, nhs, nhc), -1)], axis=1).astype(np.int64)
    w_done, w_step, w_human = A.REWARD_WEIGHTS
    reward = w_done * completed + w_step + w_human * hp
    return new_done.copy(), nxt, reward, completed, entered, left


def order_for_seed(seed: int) -> np.ndarray:
    """The order a team reset with ``seed`` draws (``start_state(rng=default_rng(seed))``)."""
    return np.array(A.start_state(rng=np.random.default_rng(seed)).order, dtype=np.int64)


class AssemblyOpenBatchEnv:
    """``n_envs`` open assembly teams stepped together in numpy, auto-reset at the
    episode's end (the table assembled, or ``max_steps``).

    ``reset(seeds=None)`` returns the local states [n, 2] (-1 absent); with ``seeds`` (one
    int per team) team k's order is drawn as ``AssemblyOpenParallelEnv.reset(seed=
    seeds[k])`` draws it. Later resets draw from the batch's own generator (``seed``);
    ``order`` fixes every episode's order (a preset of ``STUDY_ORDERS``).
    ``step(actions [n, 2])`` (an absent human's entry ignored) returns a dict with
    ``local`` and ``team`` (after any reset), ``next_local`` / ``next_team`` (the true
    successor, also at an episode's end), ``reward``, ``completed``, ``entered``, ``left``,
    ``terminated`` and ``truncated`` (each [n])."""

    max_agents = MAX_AGENTS

    def __init__(self, n_envs: int, seed: int | np.random.SeedSequence = 0, max_steps: int = A.MAX_STEPS,
                 closed: bool = False, order=None):
        if n_envs < 1 or max_steps < 1:
            raise ValueError("need at least one environment and one step per episode")
        self.n_envs, self.max_steps, self.closed = int(n_envs), int(max_steps), bool(closed)
        self.fixed_order = None if order is None else np.array(A.check_order(order), dtype=np.int64)
        self.rng = np.random.default_rng(seed)
        self.order = np.tile(ORDERS[0], (self.n_envs, 1))
        self.done = np.zeros((self.n_envs, A.N_SUBTASKS), dtype=bool)
        self.local = np.zeros((self.n_envs, MAX_AGENTS), dtype=np.int64)
        self.t = np.zeros(self.n_envs, dtype=np.int64)

    @property
    def team(self) -> np.ndarray:
        return np.where(self.local[:, 1] >= 0, 3, 1)

    def start_locals(self) -> np.ndarray:
        s = A.start_state(order=ORDERS[0], closed=self.closed)
        return np.array(s.locals(), dtype=np.int64)

    def _start(self, rows: np.ndarray, orders: np.ndarray) -> None:
        self.order[rows] = orders
        self.done[rows] = False
        self.local[rows] = self.start_locals()
        self.t[rows] = 0

    def _draw(self, n: int) -> np.ndarray:
        if self.fixed_order is not None:
            return np.tile(self.fixed_order, (n, 1))
        return ORDERS[self.rng.integers(len(ORDERS), size=n)]

    def reset(self, seeds=None, orders=None) -> np.ndarray:
        """Start every team: orders drawn, drawn as from ``seeds``, or the given ``orders``
        [n, 8] (e.g. every valid order once, an exact mean over the draw)."""
        if orders is not None:
            orders = np.array([A.check_order(o) for o in orders], dtype=np.int64).reshape(self.n_envs, -1)
        elif seeds is None:
            orders = self._draw(self.n_envs)
        else:
            seeds = list(seeds)
            if len(seeds) != self.n_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.n_envs} environments")
            orders = np.stack([order_for_seed(s) if self.fixed_order is None else self.fixed_order for s in seeds])
        self._start(np.arange(self.n_envs), orders)
        return self.local.copy()

    def step(self, actions: np.ndarray) -> dict:
        actions = np.asarray(actions, dtype=np.int64).reshape(self.n_envs, MAX_AGENTS)
        done, local, reward, completed, entered, left = batch_step(self.order, self.done, self.local, actions,
                                                                   self.closed)
        self.done, self.local = done, local
        self.t += 1
        terminated = done.all(axis=1)
        truncated = ~terminated & (self.t >= self.max_steps)
        out = {"next_local": local.copy(), "next_team": self.team, "reward": reward, "completed": completed,
               "entered": entered, "left": left, "terminated": terminated, "truncated": truncated}
        ended = np.flatnonzero(terminated | truncated)
        if ended.size:
            self._start(ended, self._draw(ended.size))
        out["local"], out["team"] = self.local.copy(), self.team
        return out

    # checkpoints (``odec_airl``): everything a resumed run needs
    def get_state(self) -> dict:
        return {"order": self.order.copy(), "done": self.done.copy(), "local": self.local.copy(), "t": self.t.copy()}

    def set_state(self, state: dict) -> None:
        for key in ("order", "done", "local", "t"):
            value = np.asarray(state[key])
            if value.shape != getattr(self, key).shape:
                raise ValueError(f"environment {key} of shape {value.shape}, expected {getattr(self, key).shape}")
            setattr(self, key, value.astype(getattr(self, key).dtype).copy())


def expert_actions(local: np.ndarray, team: np.ndarray) -> np.ndarray:
    """[n, 2] scripted expert actions (``hrcdata.tasks.assembly.expert_action``) of teams
    in local states [n, 2] with team ids [n]; NoOp for an absent human."""
    table = A.expert_table()
    n = len(local)
    acts = table[np.broadcast_to(team[:, None], (n, MAX_AGENTS)), np.broadcast_to(np.arange(MAX_AGENTS), (n, 2)),
                 np.maximum(local, 0)]
    return np.where(local >= 0, acts, int(Ac.NoOp))
