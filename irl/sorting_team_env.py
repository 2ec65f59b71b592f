"""The human-robot sorting team as a Dec-MDP environment: rules, evaluation reward,
and a vectorised batch form for fast rollouts (thesis, chapter 6.2.2).

Every rule comes from ``hrcdata.tasks.sorting`` (the one source shared with the cell's
scripted agents); this module only tabulates it for numpy.

State. The global state is both agents' local states ``(s_robot, s_human)``, each a
flat local index ``onion + 4·(eef + 4·(prediction + 3·interaction))`` in [0, 96).
Joint action ``(a_robot, a_human)``, six actions each.

Transition rules, applied to both agents at once (simultaneous moves):
1. A valid action (``is_valid_action``) moves the agent's local state by
   ``transition``: Noop keeps it; Detect -> (OnConveyor, AtHome, Bad 0.4 / Good 0.6);
   Pick -> (AtHome, AtHome, same prediction); Inspect -> (InFront, InFront), a Bad
   onion stays Bad with 0.9, a Good one turns Bad with 0.3; PlaceOnConveyor ->
   (Unknown, OnConveyor, Unknown); PlaceInBin -> (Unknown, InBin, Unknown).
2. An invalid action leaves the local state as it is (the hand goes nowhere), as in
   the ``sorting-team`` tabular domain. (The public code ends the episode in a sink
   state instead; staying keeps every episode 100 steps long, so pair counts are
   exact.)
3. The agents' outcomes are drawn independently; then both next states get the
   interaction factor of ``with_interaction`` (1 iff both contend for the belt).
4. Episodes start from ``start`` and are truncated after ``max_steps`` (100, the
   public code's limit); there are no terminal states.

Start distributions: ``"uniform"`` (default; the public code's): each agent's local
state uniform over the 13 consistent states with the hand off the belt, drawn
independently, interaction set by rule 3; ``"home"``: both with nothing in focus and
the hand at home (the cell's start).

Evaluation reward (common to both agents, per step):
- +1 per correctly sorted onion: PlaceInBin of an onion predicted Bad, or
  PlaceOnConveyor of an inspected onion (in front) predicted Good;
- -1 per wrong placement: PlaceInBin of a Good onion, PlaceOnConveyor of a Bad one;
  (PlaceOnConveyor of a Good onion never inspected scores 0, as in the
  ``sorting-team`` domain's true weights: one look cannot be trusted);
- -3 per adverse interaction: both agents take a valid action that reaches into the
  belt (Pick or PlaceOnConveyor) in the same step - hand and gripper in the same belt
  region at once. Interaction states are where this can happen; the scripted expert
  robot waits (Noop) in them, so the expert team never collides.

Not modelled here: the cell's robot also yields part-way through an action
(`tasks.sorting.protocol.robot_yields`: a belt action it began before the human
contended is cut short), so about 5 % of a recording's robot steps are cut actions
(the tabular `sorting-team` domain of MMAP-BIRL has the rule, `transitions(yields=)`).
Steps here are synchronous and atomic: a robot belt action taken in the step the human
starts one is an adverse interaction, not a cut action - the event the robustness
experiment counts. Expert data from this environment therefore never shows a cut
action.
"""

from __future__ import annotations

import itertools
import json

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.tasks import sorting as S

N_STATES = S.N_LOCAL_STATES  # 96 local states per agent
N_ACTIONS = S.N_ACTIONS  # 6
N_BASE = N_STATES // 2  # local states with interaction 0 (the flag is the top radix digit)
AGENTS = S.AGENTS  # ("robot", "human")
MAX_STEPS = 100
START_MODES = ("uniform", "home")
ADVERSE_PENALTY = 3.0
BELT_ACTIONS = (S.Action.Pick, S.Action.PlaceOnConveyor)
# One-hot width of a local state's factors (4 + 4 + 3 + 2): the networks' input.
FACTOR_SIZES = tuple(len(values) for _, values in S.STATE_FACTORS)
LOCAL_FEATURES = sum(FACTOR_SIZES)
# What a learned policy conditions on (dec_ppo): the agent's local state, the MMDP
# global state (both agents' onion, eef, prediction), or both local states whole.
ACTOR_INPUTS = ("local", "global", "global_with_interaction")


def _build_tables():
    """Rule tables over (local state, action), from ``hrcdata.tasks.sorting`` only."""
    valid = np.zeros((N_STATES, N_ACTIONS), dtype=bool)
    outcome = np.zeros((N_STATES, N_ACTIONS, 2), dtype=np.int64)  # next base states
    first_p = np.ones((N_STATES, N_ACTIONS))  # probability of outcome 0
    placement = np.zeros((N_STATES, N_ACTIONS))
    for s, a in itertools.product(range(N_STATES), range(N_ACTIONS)):
        state = S.decode_state(s)
        valid[s, a] = S.is_valid_action(state, a)
        pairs = S.transition(state, a) if valid[s, a] else ((state.with_interaction(0), 1.0),)
        outcome[s, a, 0] = outcome[s, a, 1] = pairs[0][0].index
        first_p[s, a] = pairs[0][1]
        if len(pairs) == 2:
            outcome[s, a, 1] = pairs[1][0].index
        placement[s, a] = placement_score(state, a) if valid[s, a] else 0.0
    contends = np.array([S.contends_for_belt(S.decode_state(s)) for s in range(N_STATES)])
    belt = valid & np.isin(np.arange(N_ACTIONS), BELT_ACTIONS)[None, :]
    expert = np.array([S.expert_policy_table(agent) for agent in AGENTS], dtype=np.int64)
    onehot = np.zeros((N_STATES, LOCAL_FEATURES), dtype=np.float32)
    for s in range(N_STATES):
        offset = 0
        for value, size in zip(_factor_values(s), FACTOR_SIZES):
            onehot[s, offset + value] = 1.0
            offset += size
    return valid, outcome, first_p, placement, contends, belt, expert, onehot


def _factor_values(s: int) -> tuple[int, int, int, int]:
    state = S.decode_state(s)
    return state.onion, state.eef, state.prediction, state.interaction


def placement_score(state: S.LocalState, action: int) -> float:
    """+1 a correct placement, -1 a wrong one, 0 otherwise (module docstring)."""
    if action == S.Action.PlaceInBin and state.prediction != S.Prediction.Unknown:
        return 1.0 if state.prediction == S.Prediction.Bad else -1.0
    if action == S.Action.PlaceOnConveyor:
        if state.prediction == S.Prediction.Bad:
            return -1.0
        if state.prediction == S.Prediction.Good and state.onion == S.Onion.InFront:
            return 1.0
    return 0.0


VALID, OUTCOME, FIRST_P, PLACEMENT, CONTENDS, BELT, EXPERT, ONEHOT = _build_tables()


def start_states(mode: str = "uniform") -> np.ndarray:
    """Local start states (interaction 0) each agent draws from uniformly."""
    if mode not in START_MODES:
        raise BadInputError(f"start must be one of {', '.join(START_MODES)}, got {mode!r}")
    if mode == "home":
        return np.array([S.LocalState(S.Onion.Unknown, S.Eef.AtHome, S.Prediction.Unknown).index])
    return np.array([s for s in range(N_BASE)
                     if S.decode_state(s).is_consistent() and S.decode_state(s).eef != S.Eef.OnConveyor])


def set_interaction(joint: np.ndarray) -> np.ndarray:
    """[n, 2] local states with the interaction factor set by the rule (in place)."""
    joint %= N_BASE
    flag = CONTENDS[joint[:, 0]] & CONTENDS[joint[:, 1]]
    joint += N_BASE * flag[:, None]
    return joint


def joint_step(joint: np.ndarray, actions: np.ndarray, uniforms: np.ndarray):
    """One step of n teams: ([n, 2] next states, [n] rewards, [n] adverse flags, [n]
    correct placements, [n] wrong placements), outcomes chosen by ``uniforms`` [n, 2]."""
    s, a = joint, actions
    pick = (uniforms >= FIRST_P[s, a]).astype(np.int64)
    nxt = set_interaction(OUTCOME[s, a, pick])
    adverse = BELT[s[:, 0], a[:, 0]] & BELT[s[:, 1], a[:, 1]]
    score = PLACEMENT[s, a]
    reward = score.sum(axis=1) - ADVERSE_PENALTY * adverse
    return nxt, reward, adverse, (score > 0).sum(axis=1), (score < 0).sum(axis=1)


class SortingTeamBatchEnv:
    """``n_envs`` sorting teams stepped together in numpy, auto-reset at truncation.

    ``reset()`` returns states [n, 2]; ``step(actions [n, 2])`` returns a dict with
    ``state`` (after any reset), ``next_state`` (the true successor, also at
    truncation, for bootstrapping), ``reward``, ``adverse``, ``correct``, ``wrong``
    and ``truncated`` (each [n]). ``starts`` (an [m, 2] array of joint local start
    states) replaces the start mode, e.g. the first steps of a dataset's episodes.
    """

    def __init__(self, n_envs: int, seed: int | np.random.SeedSequence = 0, start: str = "uniform",
                 max_steps: int = MAX_STEPS, starts: np.ndarray | None = None):
        if n_envs < 1 or max_steps < 1:
            raise ValueError("need at least one environment and one step per episode")
        self.n_envs, self.max_steps = int(n_envs), int(max_steps)
        self.rng = np.random.default_rng(seed)
        self.starts = None if starts is None else set_interaction(np.array(starts, dtype=np.int64).reshape(-1, 2))
        self.start_pool = start_states(start)
        self.state = np.zeros((self.n_envs, 2), dtype=np.int64)
        self.t = np.zeros(self.n_envs, dtype=np.int64)

    def _draw_starts(self, n: int) -> np.ndarray:
        if self.starts is not None:
            return self.starts[self.rng.integers(len(self.starts), size=n)].copy()
        return set_interaction(self.start_pool[self.rng.integers(len(self.start_pool), size=(n, 2))])

    def reset(self) -> np.ndarray:
        self.state = self._draw_starts(self.n_envs)
        self.t[:] = 0
        return self.state.copy()

    def step(self, actions: np.ndarray) -> dict:
        actions = np.asarray(actions, dtype=np.int64).reshape(self.n_envs, 2)
        nxt, reward, adverse, correct, wrong = joint_step(self.state, actions, self.rng.random((self.n_envs, 2)))
        self.t += 1
        truncated = self.t >= self.max_steps
        state = nxt.copy()
        if truncated.any():
            state[truncated] = self._draw_starts(int(truncated.sum()))
            self.t[truncated] = 0
        self.state = state
        return {"state": state.copy(), "next_state": nxt, "reward": reward, "adverse": adverse,
                "correct": correct, "wrong": wrong, "truncated": truncated}

    # Checkpoints: the environment's whole state, so a resumed run continues bit-identically.
    def get_state(self) -> dict:
        return {"state": self.state.copy(), "t": self.t.copy(), "rng": rng_state(self.rng)}

    def set_state(self, saved: dict) -> None:
        self.state = np.asarray(saved["state"], dtype=np.int64).copy()
        self.t = np.asarray(saved["t"], dtype=np.int64).copy()
        set_rng_state(self.rng, saved["rng"])


def rng_state(rng: np.random.Generator) -> str:
    """A numpy generator's state as a JSON string (plain data for a weights-only checkpoint)."""
    return json.dumps(rng.bit_generator.state)


def set_rng_state(rng: np.random.Generator, saved: str) -> None:
    rng.bit_generator.state = json.loads(saved)


def expert_actions(joint: np.ndarray) -> np.ndarray:
    """The scripted experts' joint actions [n, 2] in joint states [n, 2]."""
    return np.stack([EXPERT[0, joint[:, 0]], EXPERT[1, joint[:, 1]]], axis=1)


def local_transition(policy: np.ndarray, interaction: int) -> np.ndarray:
    """[48, 48] base-state transition matrix of one agent under ``policy`` [96, 6] when
    its current interaction factor is ``interaction`` (next states without the flag)."""
    M = np.zeros((N_BASE, N_BASE))
    for b in range(N_BASE):
        s = b + N_BASE * interaction
        for a in range(N_ACTIONS):
            for k, p in ((0, FIRST_P[s, a]), (1, 1.0 - FIRST_P[s, a])):
                M[b, OUTCOME[s, a, k]] += policy[s, a] * p
    return M


def joint_transition_matrix(policies: np.ndarray) -> np.ndarray:
    """Exact [48·48, 48·48] transition matrix of the joint chain over base-state pairs
    (index r·48 + h; the interaction factor is a function of the pair) under per-agent
    policies [2, 96, 6]. Agents move independently given the pair, so for each value
    of the pair's flag the matrix is a Kronecker product of the local ones."""
    flag = (CONTENDS[:N_BASE, None] & CONTENDS[None, :N_BASE]).reshape(-1)
    P = np.zeros((N_BASE * N_BASE, N_BASE * N_BASE))
    for f in (0, 1):
        rows = flag == f
        K = np.kron(local_transition(policies[0], f), local_transition(policies[1], f))
        P[rows] = K[rows]
    return P


def full_pair(base_pairs: np.ndarray) -> np.ndarray:
    """[n, 2] flat local states of base-pair indices r·48 + h (interaction set)."""
    base_pairs = np.asarray(base_pairs, dtype=np.int64)
    return set_interaction(np.stack([base_pairs // N_BASE, base_pairs % N_BASE], axis=1))


def start_distribution(start: str = "uniform") -> np.ndarray:
    """[48·48] distribution of the joint start state over base pairs."""
    pool = start_states(start)
    dist = np.zeros(N_BASE * N_BASE)
    for r, h in itertools.product(pool, pool):
        dist[r * N_BASE + h] += 1.0 / len(pool) ** 2
    return dist


def expert_policies() -> np.ndarray:
    """[2, 96, 6] one-hot tables of the scripted experts."""
    policies = np.zeros((2, N_STATES, N_ACTIONS))
    for i in range(2):
        policies[i, np.arange(N_STATES), EXPERT[i]] = 1.0
    return policies


def team_occupancy(policies: np.ndarray, start: str = "uniform", max_steps: int = MAX_STEPS) -> np.ndarray:
    """[96, 96] share of the steps of a ``max_steps`` episode spent in each joint state
    (robot, human) under ``policies`` [2, 96, 6], exact (the chain propagated)."""
    from scipy import sparse

    P_T = sparse.csr_matrix(joint_transition_matrix(policies).T)  # few successors per state
    dist = start_distribution(start)
    total = np.zeros_like(dist)
    for _ in range(max_steps):
        total += dist
        dist = P_T @ dist
    out = np.zeros((N_STATES, N_STATES))
    pairs = full_pair(np.arange(N_BASE * N_BASE))
    out[pairs[:, 0], pairs[:, 1]] = total / max_steps
    return out


def expert_team_occupancy(start: str = "uniform", max_steps: int = MAX_STEPS) -> np.ndarray:
    """``team_occupancy`` of the scripted experts: the weights of the thesis's LBA over
    states sampled from demonstrations; its support is the set of joint states a
    demonstration can contain."""
    return team_occupancy(expert_policies(), start, max_steps)
