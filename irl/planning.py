"""Planning on a TabularMDP: Q-values, the Boltzmann policy, ∂Q/∂θ, values, occupancy.

Meanings (DESIGN.md, "Learners"):
- π(a|s) = softmax(β·Q(s, a)).
- ``q="soft"``: the soft Bellman fixed point Q = R + γ·T·V with
  V(s) = (1/β)·logsumexp(β·Q(s, ·)). It is smooth in θ.
- ``q="optimal"``: the hard Q* (as in the thesis's code); piecewise linear in θ.
- ∂Q/∂θ solves (I − γ·P_π)·dQ = Φ, with P_π the state-action transition under the
  Boltzmann policy (soft) or the greedy policy (optimal).

Both fixed points are found by policy iteration with an exact linear solve per
sweep, which is Newton's method on the Bellman equation: it converges in a handful of
sweeps where value iteration with γ = 0.99 needs thousands. Every sweep is a few
[S, S] or [S·A, S] matrix products and one [S, S] solve; there is no Python loop over
states. A warm start (the previous Q, or policy) makes repeated solves in a gradient
ascent cheaper still.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.irl.mdp import TabularMDP

Q_MODES = ("soft", "optimal")
# Policy iteration stops when Q moves less than this (relative to its scale), or once it
# moves less than _ROUNDOFF_TOL and no longer shrinks (it has reached round-off: with
# γ = 0.99 and large weights the exact solve is only good to ~1e-11 relative).
_Q_TOL = 1e-12
_ROUNDOFF_TOL = 1e-9
_MAX_SWEEPS = 200


class PlanningNotConverged(RuntimeError):
    """Policy iteration hit its sweep limit; the message gives the Bellman residual."""


def logsumexp_rows(z: np.ndarray) -> np.ndarray:
    """logsumexp over the last axis (scipy's general version costs ~0.3 ms per call in
    its array-API dispatch, which dominates small planning problems)."""
    m = z.max(axis=-1, keepdims=True)
    return (m + np.log(np.exp(z - m).sum(axis=-1, keepdims=True)))[..., 0]


def log_boltzmann(Q: np.ndarray, beta: float) -> np.ndarray:
    """log π(a|s) = β·Q(s, a) − logsumexp_a β·Q(s, ·)."""
    z = beta * Q
    return z - logsumexp_rows(z)[:, None]


def boltzmann(Q: np.ndarray, beta: float) -> np.ndarray:
    """π(a|s) = softmax(β·Q(s, ·))."""
    return np.exp(log_boltzmann(Q, beta))


def greedy(Q: np.ndarray) -> np.ndarray:
    """One-hot greedy policy [S, A] (first maximiser on ties)."""
    pi = np.zeros_like(Q)
    pi[np.arange(Q.shape[0]), Q.argmax(axis=1)] = 1.0
    return pi


def state_transition(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """P_π[s, s'] = Σ_a π(a|s)·T(s, a, s')."""
    return np.einsum("sa,sat->st", policy, mdp.T)


def policy_value(mdp: TabularMDP, policy: np.ndarray, reward: np.ndarray, bonus: np.ndarray | None = None) -> np.ndarray:
    """V^π [S] for a reward R[s, a]: solves (I − γ·P_π)·V = Σ_a π·R (+ an optional per-state bonus)."""
    r = np.einsum("sa,sa->s", policy, reward)
    if bonus is not None:
        r = r + bonus
    A = np.eye(mdp.n_states) - mdp.gamma * state_transition(mdp, policy)
    return np.linalg.solve(A, r)


def _backup(mdp: TabularMDP, reward: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Q = R + γ·T·V."""
    return reward + mdp.gamma * (mdp.T @ V)


def _step(Q: np.ndarray, Q_old: np.ndarray) -> float:
    """How far a sweep moved Q, relative to its scale."""
    return float(np.max(np.abs(Q - Q_old))) / (1.0 + float(np.max(np.abs(Q))))


def _not_converged(what: str, mdp: TabularMDP, sweeps: int, residual: float, scale: float) -> PlanningNotConverged:
    return PlanningNotConverged(
        f"{what} on MDP {mdp.name!r} did not converge in {sweeps} policy-iteration sweeps "
        f"(Bellman residual {residual:.3g} on Q of scale {scale:.3g}); the weights may be extreme")


def soft_q(mdp: TabularMDP, weights: np.ndarray, beta: float, warm_q: np.ndarray | None = None,
           max_sweeps: int = _MAX_SWEEPS) -> np.ndarray:
    """Soft Q-values by soft policy iteration (evaluate the entropy-regularised value of
    the current Boltzmann policy exactly, then improve). Raises PlanningNotConverged
    after ``max_sweeps`` sweeps."""
    R = mdp.reward(weights)
    Q = R.copy() if warm_q is None else np.asarray(warm_q, dtype=np.float64)
    last_step = np.inf
    for _ in range(max_sweeps):
        log_pi = log_boltzmann(Q, beta)
        pi = np.exp(log_pi)
        # Soft value of π: E_π[R] + (1/β)·H(π) + γ·E[V(s')].
        entropy_bonus = -np.einsum("sa,sa->s", pi, log_pi) / beta
        V = policy_value(mdp, pi, R, bonus=entropy_bonus)
        Q_new = _backup(mdp, R, V)
        step = _step(Q_new, Q)
        if step <= _Q_TOL or (step <= _ROUNDOFF_TOL and step >= last_step):
            return Q_new
        Q, last_step = Q_new, step
    V = logsumexp_rows(beta * Q) / beta
    residual = float(np.max(np.abs(_backup(mdp, R, V) - Q)))
    raise _not_converged("soft Q", mdp, max_sweeps, residual, float(np.max(np.abs(Q))))


def optimal_q(mdp: TabularMDP, weights: np.ndarray, warm_policy: np.ndarray | None = None,
              max_sweeps: int = _MAX_SWEEPS) -> np.ndarray:
    """Hard Q* by policy iteration (exact once the greedy policy is stable). Raises
    PlanningNotConverged after ``max_sweeps`` sweeps."""
    R = mdp.reward(weights)
    actions = R.argmax(axis=1) if warm_policy is None else np.asarray(warm_policy).argmax(axis=1)
    rows = np.arange(mdp.n_states)
    for _ in range(max_sweeps):
        pi = np.zeros_like(R)
        pi[rows, actions] = 1.0
        Q = _backup(mdp, R, policy_value(mdp, pi, R))
        best = Q.max(axis=1)
        # Keep the current action unless another is strictly better: no cycling on ties.
        keep = Q[rows, actions] >= best - 1e-12 * (1.0 + np.abs(best))
        new_actions = np.where(keep, actions, Q.argmax(axis=1))
        if np.array_equal(new_actions, actions):
            return Q
        actions = new_actions
    residual = float(np.max(np.abs(_backup(mdp, R, Q.max(axis=1)) - Q)))
    raise _not_converged("hard Q*", mdp, max_sweeps, residual, float(np.max(np.abs(Q))))


def q_values(mdp: TabularMDP, weights: np.ndarray, beta: float, q: str = "soft", warm_q: np.ndarray | None = None) -> np.ndarray:
    """Q [S, A] for the weights, in either mode."""
    if q == "soft":
        return soft_q(mdp, weights, beta, warm_q)
    if q == "optimal":
        return optimal_q(mdp, weights, None if warm_q is None else greedy(warm_q))
    raise ValueError(f"q must be one of {Q_MODES}, got {q!r}")


def q_jacobian(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """dQ/dθ [S, A, K] for the policy whose backups define Q: (I − γ·P_π)·dQ = Φ.

    Solved at the state level, dV = (I − γ·P_π^S)⁻¹·Σ_a π·Φ and dQ = Φ + γ·T·dV,
    which is the same system with an [S, S] instead of an [S·A, S·A] matrix."""
    phi = mdp.features
    A = np.eye(mdp.n_states) - mdp.gamma * state_transition(mdp, policy)
    dV = np.linalg.solve(A, np.einsum("sa,sak->sk", policy, phi))
    return phi + mdp.gamma * np.einsum("sat,tk->sak", mdp.T, dV)


def grad_log_policy(policy: np.ndarray, dQ: np.ndarray, beta: float) -> np.ndarray:
    """∇_θ log π(a|s) [S, A, K] = β·(dQ(s, a) − Σ_a' π(a'|s)·dQ(s, a'))."""
    return beta * (dQ - np.einsum("sa,sak->sk", policy, dQ)[:, None, :])


@dataclass(frozen=True)
class PolicyModel:
    """Everything a likelihood needs at one θ: Q, log π, π and ∇ log π."""

    Q: np.ndarray
    log_policy: np.ndarray
    policy: np.ndarray
    grad_log_policy: np.ndarray  # [S, A, K]


def policy_model(mdp: TabularMDP, weights: np.ndarray, beta: float, q: str = "soft",
                 warm_q: np.ndarray | None = None, with_gradient: bool = True,
                 Q: np.ndarray | None = None, dQ: np.ndarray | None = None) -> PolicyModel:
    """Boltzmann policy at θ and (optionally) its log-gradient. ``Q``/``dQ`` may be
    passed in when already known (a cached reward-optimality region)."""
    if Q is None:
        Q = q_values(mdp, weights, beta, q, warm_q)
    log_pi = log_boltzmann(Q, beta)
    pi = np.exp(log_pi)
    grad = None
    if with_gradient:
        if dQ is None:
            dQ = q_jacobian(mdp, pi if q == "soft" else greedy(Q))  # P_π: Boltzmann for soft Q, greedy for Q*
        grad = grad_log_policy(pi, dQ, beta)
    return PolicyModel(Q=Q, log_policy=log_pi, policy=pi, grad_log_policy=grad)


def state_occupancy(mdp: TabularMDP, policy: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Discounted state visitation μ[s] = Σ_t γ^t P(s_t = s) from the start distribution."""
    start = mdp.start if start is None else start
    A = np.eye(mdp.n_states) - mdp.gamma * state_transition(mdp, policy)
    return np.linalg.solve(A.T, start)


def occupancy(mdp: TabularMDP, policy: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Discounted state-action occupancy d[s, a] = μ[s]·π(a|s)."""
    return state_occupancy(mdp, policy, start)[:, None] * policy
