"""How well a learned reward explains the expert (DESIGN.md "Learners", thesis 5.4).

πE is the expert BIRL assumes: the optimal policy of the TRUE weights (hard Q* by
policy iteration; its value V* does not depend on how ties are broken).

- ILE = Σ_s |V^πE(s) − V^πL(s)|, both values under the true reward, with πL the
  optimal policy of the LEARNED weights (Choi & Kim 2011): it measures the reward,
  independently of a learner's β, Q mode or weight scale.
- ``ile_boltzmann``: the same with πL the learner's executed Boltzmann policy
  softmax(β·Q) at the learned weights; it also charges a learner for the randomness
  of its policy, so it favours large weights (weak or no prior).
- LBA = share of states where πL's action (first maximiser of the learned Q*) is one
  of πE's optimal actions (ties count as agreement).

``softmax_weight_difference`` is the thesis's scale-free comparison of weight vectors:
softmax(true) − softmax(learned), positive where the learned reward is lower.
"""

from __future__ import annotations

import numpy as np

from hrcdata.irl import planning
from hrcdata.irl.mdp import TabularMDP

_TIE = 1e-9


def _true(mdp: TabularMDP, true_weights: np.ndarray | None) -> np.ndarray:
    w = mdp.true_weights if true_weights is None else true_weights
    if w is None:
        raise ValueError(f"MDP {mdp.name!r} has no true weights; pass them")
    return np.asarray(w, dtype=np.float64)


def optimal_policy(mdp: TabularMDP, weights: np.ndarray) -> np.ndarray:
    """Deterministic optimal policy [S, A] of the weights (one-hot, first maximiser of Q*)."""
    return planning.greedy(planning.optimal_q(mdp, np.asarray(weights, dtype=np.float64)))


def expert_values(mdp: TabularMDP, true_weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(Q* [S, A], V* [S]) of the true weights."""
    Q = planning.optimal_q(mdp, _true(mdp, true_weights))
    return Q, Q.max(axis=1)


def inverse_learning_error(mdp: TabularMDP, policy: np.ndarray, true_weights: np.ndarray | None = None,
                           expert: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """Σ_s |V*(s) − V^π(s)| of a policy π [S, A] under the true reward (``expert``: the
    true weights' (Q*, V*) when already planned)."""
    w = _true(mdp, true_weights)
    _, v_expert = expert or expert_values(mdp, w)
    v_learned = planning.policy_value(mdp, policy, mdp.reward(w))
    return float(np.abs(v_expert - v_learned).sum())


def learned_behavior_accuracy(mdp: TabularMDP, policy: np.ndarray, true_weights: np.ndarray | None = None,
                              expert: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """Share of states whose argmax action under π is optimal for the true reward."""
    Q, best = expert or expert_values(mdp, true_weights)
    chosen = np.asarray(policy).argmax(axis=1)
    agree = Q[np.arange(mdp.n_states), chosen] >= best - _TIE * (1.0 + np.abs(best))
    return float(agree.mean())


def softmax_weight_difference(learned_weights: np.ndarray, true_weights: np.ndarray) -> np.ndarray:
    """softmax(true) − softmax(learned), per feature."""
    def softmax(w):
        w = np.asarray(w, dtype=np.float64)
        z = np.exp(w - np.max(w))
        return z / z.sum()
    return softmax(true_weights) - softmax(learned_weights)


def evaluate(mdp: TabularMDP, learned_weights: np.ndarray, true_weights: np.ndarray | None = None,
             policy: np.ndarray | None = None, beta: float = 0.3, q: str = "soft") -> dict:
    """{"ile", "lba", "ile_boltzmann", "softmax_difference"} of learned against true weights.
    ``policy`` is the learner's executed policy (its ``policy_``); by default the
    Boltzmann policy softmax(β·Q) of the learned weights."""
    w = _true(mdp, true_weights)
    learned = np.asarray(learned_weights, dtype=np.float64)
    reward_policy = optimal_policy(mdp, learned)
    if policy is None:
        policy = planning.boltzmann(planning.q_values(mdp, learned, beta, q), beta)
    expert = expert_values(mdp, w)
    return {
        "ile": inverse_learning_error(mdp, reward_policy, w, expert),
        "lba": learned_behavior_accuracy(mdp, reward_policy, w, expert),
        "ile_boltzmann": inverse_learning_error(mdp, policy, w, expert),
        "softmax_difference": softmax_weight_difference(learned, w).tolist(),
    }
