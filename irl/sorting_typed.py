"""``sorting-typed``: the onion-sorting team with agent types, gestures and the robot's two
modes, as a TB-Dec-MDP (thesis chapter 8, 8.1.1 and 8.2): the rules, the exact belief
update of Eq. 8.1, the scripted expert, and a vectorised batch form.

It is the sorting team Dec-MDP (``sorting_team_env``, ``hrcdata.tasks.sorting``) with
each agent's own type and an indication flag in its local state and the signalling
actions. Where the thesis is vague, the choices below answer it; each names the line.

Local state (both agents the same factors, so one dataset layout holds both)::

    typed index = base + 96·(type + 2·indication),  base = the team Dec-MDP's local index
                  (onion, eef, prediction, interaction), 384 states in all

   "each agent's state contains 5 discrete variables: Onion location, End-effector
   location, Prediction, Self-type, Indication" (8.2): those five, plus the team
   Dec-MDP's interaction factor (the public code has it too: 384 states).

1. Types. Human: ``Unfatigued`` (0) / ``Fatigued`` (1); robot: ``Collaborative`` (0) /
   ``SuperCollaborative`` (1). The robot's indication flag is always 1 (its mode changes
   only by its own signalling actions, which the human sees); the human's is 1 when its
   current type has been signalled.
2. Actions: ten names, shared so one dataset lists them: the team Dec-MDP's six
   (Noop, Detect, Pick, Inspect, PlaceOnConveyor, PlaceInBin), then ThumbsUp,
   ThumbsDown (the human's), SpeedUp, SlowDown (the robot's). Each agent has eight: the
   other agent's two are invalid for it (no effect), as any invalid action.
   "each agent has 9 discrete actions: No-op, Detect, Pick, Detect-pick, Inspect,
   PlaceOnConveyor, PlaceInBin" + two of its own (8.2); the public code has ten (three
   Detect variants, no Detect-pick). Choice: the Dec-MDP's one Detect, and Detect-pick as
   what a super-collaborative robot's Detect does (rule 4), not an action of its own.
3. Human type dynamics (exogenous; "types of agents, Θ_i, transition exogenously",
   8.1.1; the thesis gives no rule): a step in which the unfatigued human works (a task
   action other than Noop that takes effect) tires it with probability
   ``FATIGUE_HAZARD`` (0.1: about ten steps, three onions, of work; the public code tires
   it after "more than 2 onions"); a fatigued human recovers with probability
   ``RECOVERY`` (0.2 a step: five steps on average, the public code's five). A change of
   type clears its indication flag. Memoryless hazards rather than the public code's
   counters (whose sorted count never resets) make Eq. 8.1's update exact over the
   human's (type, indication) (``ROBOT_FILTER``). "Fatigued sorters may become idle until
   they regain their energy" (ch. 8): a fatigued human's task actions take no effect.
   ThumbsDown (fatigued, flag 0) and ThumbsUp (unfatigued, flag 0) set the flag; a
   gesture that says nothing new (or a false one) has no effect.
4. The robot's modes ("Speed-up - Increase movement speed ... and enter
   super-collaborative mode; Slow-down - ... return to regular collaborative mode",
   8.2): SpeedUp (collaborative) and SlowDown (super) switch the robot's type. A
   collaborative robot moves at collaborative speed: a task action completes in a step
   with probability ``COLLABORATIVE_COMPLETION`` (0.5; else nothing changes, the arm is
   still moving). A super-collaborative robot completes every step, and its Detect is a
   Detect-pick (the onion found is picked in the same step). "the increased speed poses a
   risk to active humans" (ch. 8): a super-collaborative robot halts (its task action
   takes no effect) in any step the unfatigued human works beside it (speed and
   separation monitoring).
5. Interaction: both agents contend for the belt (``tasks.sorting.contends_for_belt``)
   and the human is unfatigued: a resting human's hand is away from the belt (without
   this, a human tired while about to pick would hold the robot in Noop for the whole
   rest).
6. Reward: the team Dec-MDP's (+1 a correct placement, −1 a wrong one, −3 when both
   agents' belt actions take effect in one step); the evaluation reward of Table 8.1 is
   its placements only (+1 / −1). Episodes start as the team's (each agent uniform over
   the 13 consistent hand-off-belt states), the human unfatigued, the robot
   collaborative, both flags 1, and are truncated after ``MAX_STEPS`` (100).

Beliefs (8.1.1, Eq. 8.1). Each agent believes in the other's type, updated from the
other's action: b'(θ') = β Σ_θ F(θ' | a, θ) b(θ). ``TypeFilter`` is that update, exact for
the expert team, with F(h' | a, h) = T_a(h, h')·L(a | h) over the other's hidden
attributes h: the robot's filter runs over the human's (type, indication), because the
expert human's action depends on both (``ROBOT_FILTER``: ThumbsUp only from (U, 0),
ThumbsDown only from (F, 0), Noop only from (F, 1), the other task actions only from
(U, 1); T: (U, 0) → (U, 1); (U, 1) → (F, 0) with 0.1; (F, ·) → (U, 0) with 0.2, else (F,
1)); the human's over the robot's mode (``HUMAN_FILTER``: SpeedUp gives Super, SlowDown
Collaborative). The belief an agent acts on at step t is the predictive one over the
other's type at t given its actions up to t − 1; the prior is the start's point mass.
An unseen action (−1) updates by T only; an action the expert never takes under any
hypothesis keeps the prediction as it is. A robot's b(Fatigued) at t is then 0, 0.1 (the
human has just worked) or 0.8 (it was resting or gesturing ThumbsDown), and between these
after unseen steps. (The public code trained its belief on the true type flipped with
probability 0.05; not copied: the exact filter is the reference here.)

Expert (8.2: "the other human speeds up during this time to maintain throughput"): the
human signals a change of type once (ThumbsDown / ThumbsUp), rests (Noop) while fatigued
and otherwise sorts as the team Dec-MDP's expert; the robot, with its exact belief b,
speeds up when b(Fatigued) > 0.5 in collaborative mode, slows down when b(Fatigued) < 0.5
in super mode, and otherwise sorts as the team's expert (Noop in interaction states).

Pure numpy: the rule tables come from ``hrcdata.tasks.sorting`` and ``sorting_team_env``;
``step_one`` applies the same rules to one team with the task's own functions (the
PettingZoo env and the tests hold the tables against it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_team_env as E
from hrcdata.tasks import sorting as S

NAME = "sorting-typed"
AGENTS = S.AGENTS  # ("robot", "human")
ROBOT, HUMAN = 0, 1
TYPES = {"robot": ("Collaborative", "SuperCollaborative"), "human": ("Unfatigued", "Fatigued")}
TYPE_NAMES = tuple(TYPES[a] for a in AGENTS)
ACTIONS = (*S.ACTIONS, "ThumbsUp", "ThumbsDown", "SpeedUp", "SlowDown")
N_ACTIONS = len(ACTIONS)  # 10
N_TASK_ACTIONS = S.N_ACTIONS  # 6
THUMBS_UP, THUMBS_DOWN, SPEED_UP, SLOW_DOWN = 6, 7, 8, 9
SIGNALS = {"robot": (SPEED_UP, SLOW_DOWN), "human": (THUMBS_UP, THUMBS_DOWN)}
N_BASE = E.N_STATES  # 96
N_STATES = 4 * N_BASE  # 384
STATE_FACTORS = (*S.STATE_FACTORS, ("type", ("0", "1")), ("indication", ("0", "1")))
FACTOR_SIZES = tuple(len(v) for _, v in STATE_FACTORS)
LOCAL_FEATURES = sum(FACTOR_SIZES)  # 17 one-hot numbers per local state
MAX_STEPS = E.MAX_STEPS
FATIGUE_HAZARD = 0.1
RECOVERY = 0.2
COLLABORATIVE_COMPLETION = 0.5
ADVERSE_PENALTY = E.ADVERSE_PENALTY
WORK_ACTIONS = tuple(range(1, N_TASK_ACTIONS))  # a task action other than Noop
PLACEMENTS = (S.Action.PlaceOnConveyor, S.Action.PlaceInBin)


def encode(base, type_, indication):
    """Typed local index (works on arrays)."""
    return base + N_BASE * (type_ + 2 * indication)


def decode(state):
    """(base, type, indication) of typed local indices (arrays or ints)."""
    state = np.asarray(state)
    return state % N_BASE, (state // N_BASE) % 2, state // (2 * N_BASE)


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
_HUMAN_PLAIN = np.array(S.expert_policy_table("human"), dtype=np.int64)
_ROBOT_PLAIN = np.array(S.expert_policy_table("robot"), dtype=np.int64)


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


# ---------------------------------------------------------------------------- beliefs (Eq. 8.1)
@dataclass(frozen=True)
class TypeFilter:
    """Eq. 8.1 for one observer: hypotheses h over the other agent's hidden attributes,
    ``likelihood`` L [H, A] (the other's action given h), ``transition`` T [A + 1, H, H]
    (h → h' after its action; row A: an unseen action), ``type_of`` [H] (h's type) and the
    ``prior`` [H]."""

    likelihood: np.ndarray
    transition: np.ndarray
    type_of: np.ndarray
    prior: np.ndarray

    def reset(self, n: int) -> np.ndarray:
        """[n, H] predictive distributions at t = 0."""
        return np.tile(self.prior, (n, 1))

    def update(self, pred: np.ndarray, action: np.ndarray) -> np.ndarray:
        """The predictive distribution at t + 1 from the one at t and the other's action at
        t (−1: unseen): b'(h') = β Σ_h T_a(h, h')·L(a | h)·b(h)."""
        action = np.asarray(action, dtype=np.int64)
        seen = action >= 0
        like = np.where(seen[:, None], self.likelihood[:, np.maximum(action, 0)].T, 1.0)
        post = pred * like
        total = post.sum(axis=1, keepdims=True)
        post = np.where(total > 0, post / np.where(total > 0, total, 1.0), pred)  # off-support: keep
        T = self.transition[np.where(seen, action, N_ACTIONS)]
        return np.einsum("nh,nhk->nk", post, T)

    def type_belief(self, pred: np.ndarray) -> np.ndarray:
        """[n, 2] the belief over the other's type (the marginal of h)."""
        out = np.zeros((len(pred), 2))
        for k in (0, 1):
            out[:, k] = pred[:, self.type_of == k].sum(axis=1)
        return out

    def run(self, actions: np.ndarray) -> np.ndarray:
        """Predictive type beliefs [n, T, 2] along action sequences [n, T] (−1 unseen)."""
        actions = np.asarray(actions, dtype=np.int64)
        n, T = actions.shape
        pred = self.reset(n)
        out = np.zeros((n, T, 2))
        for t in range(T):
            out[:, t] = self.type_belief(pred)
            pred = self.update(pred, actions[:, t])
        return out


def _robot_filter() -> TypeFilter:
    # h = type + 2·indication: 0 (U, 0), 1 (F, 0), 2 (U, 1), 3 (F, 1)
    L = np.zeros((4, N_ACTIONS))
    L[0, THUMBS_UP] = L[1, THUMBS_DOWN] = L[3, S.Action.Noop] = 1.0
    L[2, list(WORK_ACTIONS)] = 1.0
    T = np.zeros((4, 4))
    T[0, 2] = 1.0
    T[2, 2], T[2, 1] = 1 - FATIGUE_HAZARD, FATIGUE_HAZARD
    for h in (1, 3):
        T[h, 3], T[h, 0] = 1 - RECOVERY, RECOVERY
    prior = np.array([0.0, 0.0, 1.0, 0.0])
    return TypeFilter(L, np.broadcast_to(T, (N_ACTIONS + 1, 4, 4)).copy(), np.array([0, 1, 0, 1]), prior)


def _human_filter() -> TypeFilter:
    # h = the robot's mode: 0 Collaborative, 1 SuperCollaborative
    L = np.zeros((2, N_ACTIONS))
    L[:, :N_TASK_ACTIONS] = 1.0
    L[0, SPEED_UP] = L[1, SLOW_DOWN] = 1.0
    T = np.broadcast_to(np.eye(2), (N_ACTIONS + 1, 2, 2)).copy()
    T[SPEED_UP] = [[0, 1], [0, 1]]
    T[SLOW_DOWN] = [[1, 0], [1, 0]]
    return TypeFilter(L, T, np.array([0, 1]), np.array([1.0, 0.0]))


ROBOT_FILTER = _robot_filter()  # the robot's belief over the human's type
HUMAN_FILTER = _human_filter()  # the human's belief over the robot's mode
FILTERS = (ROBOT_FILTER, HUMAN_FILTER)  # agent i's filter over the other agent


def exact_beliefs(other_actions: np.ndarray, agent: int) -> np.ndarray:
    """Agent ``agent``'s exact predictive beliefs [n, T, 2] over the other's type from the
    other's actions [n, T] (−1 unseen)."""
    return FILTERS[agent].run(other_actions)


# ---------------------------------------------------------------------------- the expert
def expert_actions(joint: np.ndarray, robot_belief: np.ndarray) -> np.ndarray:
    """The scripted experts' joint actions [n, 2] in typed joint states [n, 2], the robot
    acting on its belief b(Fatigued) [n] (module docstring)."""
    base, typ, ind = decode(np.asarray(joint, dtype=np.int64))
    human = np.where(typ[:, HUMAN] == 1, np.where(ind[:, HUMAN] == 0, THUMBS_DOWN, S.Action.Noop),
                     np.where(ind[:, HUMAN] == 0, THUMBS_UP, _HUMAN_PLAIN[base[:, HUMAN]]))
    tired = np.asarray(robot_belief) > 0.5
    mode = typ[:, ROBOT]
    robot = np.where((mode == 0) & tired, SPEED_UP,
                     np.where((mode == 1) & ~tired, SLOW_DOWN, _ROBOT_PLAIN[base[:, ROBOT]]))
    return np.stack([robot, human], axis=1).astype(np.int64)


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
