"""``sorting-typed``: the onion-sorting team with agent types, gestures and the robot's two
modes, as a TB-Dec-MDP (thesis chapter 8, 8.1.1 and 8.2), for the learners: the batch
dynamics, the start draw, a one-team reference step and the vectorised environment.

The task's rules and every choice the thesis leaves open (the local state with its type
and indication flag, the ten actions, the human's type dynamics, the robot's modes, the
interaction and reward rules, the exact belief update of Eq. 8.1 and the scripted
experts) are the task's, in the core: ``hrcdata.tasks.sorting.typed``'s docstring (rules
1-6), which the typed cell and `extract --typed` read too; its names are re-exported
here, so ``sorting_typed`` is the domain's one namespace.

Pure numpy: the rule tables come from ``hrcdata.tasks.sorting`` and ``sorting_team_env``;
``step_one`` applies the same rules to one team with the task's own functions (the
PettingZoo env and the tests hold the tables against it).
"""

from __future__ import annotations

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_team_env as E
from hrcdata.tasks import sorting as S

# The task's typed rules (types, signals, the type dynamics' constants, Eq. 8.1's filters,
# the experts' choice) live in the core (`hrcdata.tasks.sorting.typed`, what the typed
# cell and `extract --typed` read); this module adds the batch dynamics and environments.
from hrcdata.tasks.sorting.typed import (  # noqa: E402,F401  (re-exported: the domain's one namespace)
    ACTIONS, AGENTS, COLLABORATIVE_COMPLETION, FATIGUE_HAZARD, FILTERS, HUMAN, HUMAN_FILTER, N_ACTIONS, N_BASE,
    N_STATES, N_TASK_ACTIONS, NAME, PLACEMENTS, RECOVERY, ROBOT, ROBOT_FILTER, SIGNALS, SLOW_DOWN, SPEED_UP,
    STATE_FACTORS, THUMBS_DOWN, THUMBS_UP, TYPE_NAMES, TYPES, WORK_ACTIONS, TypeFilter, _HUMAN_PLAIN, _ROBOT_PLAIN,
    decode, encode, exact_beliefs, expert_actions)

FACTOR_SIZES = tuple(len(v) for _, v in STATE_FACTORS)
LOCAL_FEATURES = sum(FACTOR_SIZES)  # 17 one-hot numbers per local state
MAX_STEPS = E.MAX_STEPS
ADVERSE_PENALTY = E.ADVERSE_PENALTY


def _onehot_table() -> np.ndarray:
    table = np.zeros((N_STATES, LOCAL_FEATURES), dtype=np.float32)
    s = np.arange(N_STATES)
    offset, radix = 0, 1
    for size in FACTOR_SIZES:
        table[s, offset + (s // radix) % size] = 1.0
        offset += size
        radix *= size
    return table


ONEHOT = _onehot_table()
# Detect-pick (rule 4): the base state a Detect's outcome lands in, picked: (AtHome, AtHome, pred).
_PICKED = np.array([S.LocalState(S.Onion.AtHome, S.Eef.AtHome, S.decode_state(b).prediction).index
                    if S.decode_state(b).onion == S.Onion.OnConveyor else b for b in range(N_BASE)], dtype=np.int64)


# ---------------------------------------------------------------------------- dynamics
def batch_step(joint: np.ndarray, actions: np.ndarray, uniforms: np.ndarray) -> dict:
    """One step of n teams (module docstring, rules 1-6): joint typed states [n, 2],
    actions [n, 2], uniforms [n, 4] (robot outcome, robot completion, human outcome,
    human type change). Returns next states [n, 2] and per-team ``reward``, ``adverse``,
    ``correct``, ``wrong``, ``placed`` [n]."""
    joint = np.asarray(joint, dtype=np.int64)
    a = np.asarray(actions, dtype=np.int64)
    uniforms = np.asarray(uniforms, dtype=np.float64)
    base, typ, ind = decode(joint)
    task = a < N_TASK_ACTIONS
    a_task = np.where(task, a, 0)
    valid = E.VALID[base, a_task] & task
    human_works = valid[:, HUMAN] & (typ[:, HUMAN] == 0) & (a[:, HUMAN] != S.Action.Noop)
    super_robot = typ[:, ROBOT] == 1
    effect = valid.copy()
    effect[:, HUMAN] &= typ[:, HUMAN] == 0
    effect[:, ROBOT] &= np.where(super_robot, ~human_works, uniforms[:, 1] < COLLABORATIVE_COMPLETION)
    nxt_base = base.copy()
    for i, u in ((ROBOT, uniforms[:, 0]), (HUMAN, uniforms[:, 2])):
        s, act = base[:, i], a_task[:, i]
        out = E.OUTCOME[s, act, (u >= E.FIRST_P[s, act]).astype(np.int64)]
        nxt_base[:, i] = np.where(effect[:, i], out, base[:, i] % E.N_BASE)  # outcomes have the flag cleared
    detect_pick = effect[:, ROBOT] & super_robot & (a[:, ROBOT] == S.Action.Detect)
    nxt_base[:, ROBOT] = np.where(detect_pick, _PICKED[nxt_base[:, ROBOT]], nxt_base[:, ROBOT])
    # Signals: the robot's switch its mode; the human's set its flag when they say something new.
    ntyp, nind = typ.copy(), ind.copy()
    ntyp[:, ROBOT] = np.where((a[:, ROBOT] == SPEED_UP) & (typ[:, ROBOT] == 0), 1,
                              np.where((a[:, ROBOT] == SLOW_DOWN) & (typ[:, ROBOT] == 1), 0, typ[:, ROBOT]))
    says = ((a[:, HUMAN] == THUMBS_UP) & (typ[:, HUMAN] == 0)) | ((a[:, HUMAN] == THUMBS_DOWN) & (typ[:, HUMAN] == 1))
    nind[:, HUMAN] = np.where(says, 1, ind[:, HUMAN])
    # The human's type changes exogenously (rule 3); a change clears its flag.
    change = np.where(typ[:, HUMAN] == 0, human_works & (uniforms[:, 3] < FATIGUE_HAZARD), uniforms[:, 3] < RECOVERY)
    ntyp[:, HUMAN] = np.where(change, 1 - typ[:, HUMAN], typ[:, HUMAN])
    nind[:, HUMAN] = np.where(change, 0, nind[:, HUMAN])
    # Interaction (rule 5): both contend, the human awake (nxt_base has the flag cleared).
    flag = E.CONTENDS[nxt_base[:, ROBOT]] & E.CONTENDS[nxt_base[:, HUMAN]] & (ntyp[:, HUMAN] == 0)
    nxt_base = nxt_base + E.N_BASE * flag[:, None]
    score = np.where(effect, E.PLACEMENT[base, a_task], 0.0)
    adverse = (effect & E.BELT[base, a_task]).all(axis=1)
    placed = (effect & np.isin(a_task, PLACEMENTS)).sum(axis=1)
    reward = score.sum(axis=1) - ADVERSE_PENALTY * adverse
    return {"next": encode(nxt_base, ntyp, nind), "reward": reward, "adverse": adverse,
            "correct": (score > 0).sum(axis=1), "wrong": (score < 0).sum(axis=1), "placed": placed}


def start_states(n: int, rng: np.random.Generator) -> np.ndarray:
    """[n, 2] start states: the team's uniform start, human unfatigued, robot collaborative, flags 1."""
    pool = E.start_states("uniform")
    base = pool[rng.integers(len(pool), size=(n, 2))]
    flag = E.CONTENDS[base[:, 0]] & E.CONTENDS[base[:, 1]]
    return encode(base + E.N_BASE * flag[:, None], 0, 1)


def step_one(robot: int, human: int, a_robot: int, a_human: int, u) -> tuple[int, int, dict]:
    """The rules for one team, from ``hrcdata.tasks.sorting``'s functions (the reference the
    tables are held against), uniforms ``u`` as ``batch_step``'s: (next robot state, next
    human state, {"reward", "adverse", "placed"})."""
    (rb, rt, _), (hb, ht, hi) = (tuple(int(v) for v in decode(s)) for s in (robot, human))
    rs, hs = S.decode_state(rb), S.decode_state(hb)

    def valid(state, act):
        return act < N_TASK_ACTIONS and S.is_valid_action(state, act)

    def move(state, act, uniform):
        pairs = S.transition(state, act)
        return pairs[0][0] if len(pairs) == 1 or uniform < pairs[0][1] else pairs[1][0]

    human_works = valid(hs, a_human) and ht == 0 and a_human != S.Action.Noop
    r_effect = valid(rs, a_robot) and ((not human_works) if rt == 1 else u[1] < COLLABORATIVE_COMPLETION)
    h_effect = valid(hs, a_human) and ht == 0
    r_next = move(rs, a_robot, u[0]) if r_effect else rs.with_interaction(0)
    if r_effect and rt == 1 and a_robot == S.Action.Detect:  # Detect-pick
        r_next = S.LocalState(S.Onion.AtHome, S.Eef.AtHome, r_next.prediction)
    h_next = move(hs, a_human, u[2]) if h_effect else hs.with_interaction(0)
    r_type = {SPEED_UP: 1, SLOW_DOWN: 0}.get(a_robot, rt)
    h_ind = 1 if (a_human == THUMBS_UP and ht == 0) or (a_human == THUMBS_DOWN and ht == 1) else hi
    h_type = ht
    if (ht == 0 and human_works and u[3] < FATIGUE_HAZARD) or (ht == 1 and u[3] < RECOVERY):
        h_type, h_ind = 1 - ht, 0
    flag = int(S.contends_for_belt(r_next) and S.contends_for_belt(h_next) and h_type == 0)
    reward, placed = 0.0, 0
    for state, act, eff in ((rs, a_robot, r_effect), (hs, a_human, h_effect)):
        if eff:
            reward += E.placement_score(state, act)
            placed += int(act in PLACEMENTS)
    adverse = r_effect and h_effect and a_robot in E.BELT_ACTIONS and a_human in E.BELT_ACTIONS
    reward -= ADVERSE_PENALTY * adverse
    return (int(encode(r_next.with_interaction(flag).index, r_type, 1)),
            int(encode(h_next.with_interaction(flag).index, h_type, h_ind)),
            {"reward": reward, "adverse": bool(adverse), "placed": placed})


# ---------------------------------------------------------------------------- batch env
class SortingTypedBatchEnv:
    """``n_envs`` typed sorting teams stepped together, auto-reset at truncation.

    ``reset()`` returns states [n, 2]; ``step(actions [n, 2])`` returns a dict with
    ``state`` (after any reset), ``next_state`` (the true successor), ``reward``,
    ``adverse``, ``correct``, ``wrong``, ``placed``, ``truncated`` and ``started`` (an
    episode began at ``state``) [n]. ``starts`` [m, 2] replaces the start draw."""

    def __init__(self, n_envs: int, seed=0, max_steps: int = MAX_STEPS, starts: np.ndarray | None = None):
        if n_envs < 1 or max_steps < 1:
            raise ValueError("need at least one environment and one step per episode")
        self.n_envs, self.max_steps = int(n_envs), int(max_steps)
        self.rng = np.random.default_rng(seed)
        self.starts = None if starts is None else np.asarray(starts, dtype=np.int64).reshape(-1, 2)
        self.state = np.zeros((self.n_envs, 2), dtype=np.int64)
        self.t = np.zeros(self.n_envs, dtype=np.int64)

    def _draw(self, n: int) -> np.ndarray:
        if self.starts is not None:
            return self.starts[self.rng.integers(len(self.starts), size=n)].copy()
        return start_states(n, self.rng)

    def reset(self) -> np.ndarray:
        self.state = self._draw(self.n_envs)
        self.t[:] = 0
        return self.state.copy()

    def step(self, actions: np.ndarray) -> dict:
        out = batch_step(self.state, np.asarray(actions, dtype=np.int64).reshape(self.n_envs, 2),
                         self.rng.random((self.n_envs, 4)))
        self.t += 1
        truncated = self.t >= self.max_steps
        state = out["next"].copy()
        if truncated.any():
            state[truncated] = self._draw(int(truncated.sum()))
            self.t[truncated] = 0
        self.state = state
        return {"state": state.copy(), "next_state": out["next"], "truncated": truncated, "started": truncated.copy(),
                **{k: out[k] for k in ("reward", "adverse", "correct", "wrong", "placed")}}

    def get_state(self) -> dict:
        return {"state": self.state.copy(), "t": self.t.copy(), "rng": E.rng_state(self.rng)}

    def set_state(self, saved: dict) -> None:
        state, t = (np.asarray(saved[k], dtype=np.int64) for k in ("state", "t"))
        if state.shape != self.state.shape or t.shape != self.t.shape:
            raise ValueError(f"environment state of shape {state.shape}, expected {self.state.shape}")
        self.state, self.t = state.copy(), t.copy()
        E.set_rng_state(self.rng, saved["rng"])


def expert_rollouts(episodes: int, seed=0, max_steps: int = MAX_STEPS) -> dict:
    """``episodes`` expert episodes: ``states`` / ``actions`` [episodes, T, 2], the exact
    beliefs ``beliefs`` [episodes, T, 2] (each agent's b(other's type 1)), ``reward``,
    ``correct``, ``wrong``, ``placed`` [episodes, T]."""
    if episodes < 1 or max_steps < 1:
        raise BadInputError(f"need at least one episode of at least one step, got {episodes} × {max_steps}")
    env = SortingTypedBatchEnv(episodes, seed, max_steps=max_steps)
    joint = env.reset()
    preds = [f.reset(episodes) for f in FILTERS]
    out = {k: np.zeros((episodes, max_steps, 2), dtype=np.int64) for k in ("states", "actions")}
    out["beliefs"] = np.zeros((episodes, max_steps, 2))
    for k in ("reward", "correct", "wrong", "placed"):
        out[k] = np.zeros((episodes, max_steps))
    for t in range(max_steps):
        b = np.stack([FILTERS[i].type_belief(preds[i])[:, 1] for i in range(2)], axis=1)
        act = expert_actions(joint, b[:, ROBOT])
        out["states"][:, t], out["actions"][:, t], out["beliefs"][:, t] = joint, act, b
        step = env.step(act)
        for k in ("reward", "correct", "wrong", "placed"):
            out[k][:, t] = step[k]
        preds = [FILTERS[i].update(preds[i], act[:, 1 - i]) for i in range(2)]
        joint = step["state"]
    return out
