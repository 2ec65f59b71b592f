"""The typed sorting task (thesis chapter 8, 8.1.1 and 8.2): the onion-sorting team with
each agent's type, its indication flag and the signalling actions; the type rules, the
exact belief update of Eq. 8.1 and the scripted experts' choice. What the typed sorting
cell (`hrcdata record sorting --typed`) plays, what `hrcdata extract --typed` labels (it
gets this module from the sorting `TaskSpec`'s `typed`) and what the `sorting-typed`
learners' domain (`hrcdata.irl.sorting_typed`, which adds the batch dynamics and the
environments) is built on.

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

Pure numpy, on ``hrcdata.tasks.sorting``'s rules alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
N_BASE = S.N_LOCAL_STATES  # 96: the sorting task's local states
N_STATES = 4 * N_BASE  # 384
STATE_FACTORS = (*S.STATE_FACTORS, ("type", ("0", "1")), ("indication", ("0", "1")))
FATIGUE_HAZARD = 0.1
RECOVERY = 0.2
COLLABORATIVE_COMPLETION = 0.5
WORK_ACTIONS = tuple(range(1, N_TASK_ACTIONS))  # a task action other than Noop
PLACEMENTS = (S.Action.PlaceOnConveyor, S.Action.PlaceInBin)


def encode(base, type_, indication):
    """Typed local index (works on arrays)."""
    return base + N_BASE * (type_ + 2 * indication)


def decode(state):
    """(base, type, indication) of typed local indices (arrays or ints)."""
    state = np.asarray(state)
    return state % N_BASE, (state // N_BASE) % 2, state // (2 * N_BASE)


_HUMAN_PLAIN = np.array(S.expert_policy_table("human"), dtype=np.int64)
_ROBOT_PLAIN = np.array(S.expert_policy_table("robot"), dtype=np.int64)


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
