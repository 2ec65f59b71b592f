"""Exact inference over the hidden (s, a) chain of an observed trajectory.

The expert's trajectory τ = (s_0, a_0, s_1, a_1, ...) is a Markov chain with
P(τ | θ) = start(s_0)·π(a_0|s_0)·T(s_0, a_0, s_1)·π(a_1|s_1)···, and the learner
sees one observation o_t per step with P(o_t | s_t, a_t) = O[s_t·A + a_t, o_t]
(an occluded step emits 1; a step whose state was seen but not its action emits the
sum over the unseen action). The forward–backward recursions below compute

    log P(o_0..o_{L−1} | θ) = log Σ_τ P(τ | θ)·Π_t P(o_t | s_t, a_t)

and the posterior marginals P(s_t, a_t | o, θ) exactly, at a cost linear in L and
whatever the occlusion pattern. Recursions are scaled (each α_t is normalised and the
log of its normaliser accumulated), which is numerically the same as working in log
space for chains like these and several times faster.

Trajectories are processed together: they are padded to a common length with
occluded steps, which leave both the likelihood and the posterior of the real steps
unchanged (a padded step multiplies the likelihood by Σ_{s',a'} T·π = 1).

``brute_force_*`` enumerate hidden completions directly; they are the references the
tests and benchmarks compare against and are exponential in the number of hidden
steps by design.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.irl.mdp import TabularMDP

# Batch trajectories so that one batch of forward messages stays under ~32 MB.
_MAX_BATCH_ELEMENTS = 4_000_000


@dataclass(frozen=True)
class ObservedTrajectories:
    """Trajectories encoded for inference: per step, an index into an emission table.

    ``codes[n, t]`` indexes ``emissions`` ([C, S, A], P(o | s, a) as a function of
    (s, a)); code 0 is the all-ones emission of an occluded (or padding) step."""

    codes: np.ndarray  # [N, L] int
    lengths: np.ndarray  # [N] int
    emissions: np.ndarray  # [C, S, A]

    @property
    def n_trajectories(self) -> int:
        return self.codes.shape[0]


def encode_observations(
    obs_states: Sequence[np.ndarray],
    obs_actions: Sequence[np.ndarray],
    n_states: int,
    n_actions: int,
    observation_model: np.ndarray | None = None,
) -> ObservedTrajectories:
    """Build emission codes for trajectories of observed (state, action) indices (-1 = unseen).

    With no observation model the observations are taken as exact (the identity model).
    """
    S, A = n_states, n_actions
    if len(obs_states) == 0:
        raise BadInputError("no trajectories to learn from")
    lengths = np.array([len(s) for s in obs_states], dtype=np.int64)
    L = int(lengths.max())
    # Observation key per step: s*A + a (both seen), S*A + s (state only),
    # S*A + S + a (action only), -1 (nothing seen or padding).
    keys = np.full((len(obs_states), L), -1, dtype=np.int64)
    for n, (s, a) in enumerate(zip(obs_states, obs_actions)):
        s = np.asarray(s, dtype=np.int64)
        a = np.asarray(a, dtype=np.int64)
        if len(s) != len(a):
            raise BadInputError(f"trajectory {n}: {len(s)} observed states but {len(a)} actions")
        if len(s) == 0:
            raise BadInputError(f"trajectory {n} is empty")
        if (s >= S).any() or (s < -1).any():
            raise BadInputError(f"trajectory {n}: observed state {int(s[(s >= S) | (s < -1)][0])} "
                                f"outside the MDP's {S} states")
        if (a >= A).any() or (a < -1).any():
            raise BadInputError(f"trajectory {n}: observed action {int(a[(a >= A) | (a < -1)][0])} "
                                f"outside the MDP's {A} actions")
        if ((s < 0) & (a < 0)).all():
            raise BadInputError(f"trajectory {n} is occluded at every step: nothing to learn from; drop it")
        k = np.where(s >= 0, np.where(a >= 0, s * A + a, S * A + s), np.where(a >= 0, S * A + S + a, -1))
        keys[n, : len(s)] = k
    unique_keys, inverse = np.unique(keys, return_inverse=True)
    inverse = inverse.reshape(keys.shape)
    if observation_model is None:
        O = None
    else:
        O = np.asarray(observation_model, dtype=np.float64)
        if O.shape != (S * A, S * A):
            raise BadInputError(f"observation model has shape {O.shape}, expected [S·A, S·A] = ({S * A}, {S * A})")
    table = np.empty((len(unique_keys), S * A))
    for i, key in enumerate(unique_keys):
        table[i] = _emission_column(int(key), S, A, O)
    # Put the "nothing seen" code first (code 0), so padding can use 0.
    if unique_keys[0] != -1:
        table = np.vstack([np.ones((1, S * A)), table])
        inverse = inverse + 1
    codes = np.where(np.arange(L)[None, :] < lengths[:, None], inverse, 0)
    return ObservedTrajectories(codes=codes, lengths=lengths, emissions=table.reshape(-1, S, A))


def _emission_column(key: int, S: int, A: int, O: np.ndarray | None) -> np.ndarray:
    """P(o | s, a) over all (s, a) for one observation key."""
    if key < 0:
        return np.ones(S * A)
    if key < S * A:
        cols = [key]
    elif key < S * A + S:
        s = key - S * A
        cols = [s * A + a for a in range(A)]
    else:
        a = key - S * A - S
        cols = [s * A + a for s in range(S)]
    if O is None:
        col = np.zeros(S * A)
        col[cols] = 1.0
        return col
    return O[:, cols].sum(axis=1)


@dataclass(frozen=True)
class Posterior:
    """Forward–backward result: per-trajectory log marginal likelihood and posterior counts."""

    log_likelihood: np.ndarray  # [N]
    counts: np.ndarray  # [S, A]: Σ_n Σ_t P(s_t = s, a_t = a | o_n)
    marginals: np.ndarray | None = None  # [N, L, S, A] when asked for


def forward_backward(
    mdp: TabularMDP,
    policy: np.ndarray,
    observed: ObservedTrajectories,
    with_posterior: bool = True,
    keep_marginals: bool = False,
) -> Posterior:
    """Exact log P(o | θ) per trajectory and the posterior over hidden (s, a).

    ``policy`` is π(a|s) [S, A], or a time-indexed [L, S, A] (π_t) covering the longest
    trajectory.
    """
    N = observed.n_trajectories
    L = observed.codes.shape[1]
    S, A = mdp.n_states, mdp.n_actions
    batch = max(1, _MAX_BATCH_ELEMENTS // max(1, L * S * A))
    parts = [
        _forward_backward_batch(mdp, policy, observed, np.arange(i, min(N, i + batch)),
                                with_posterior, keep_marginals)
        for i in range(0, N, batch)
    ]
    if len(parts) == 1:
        return parts[0]
    return Posterior(
        log_likelihood=np.concatenate([p.log_likelihood for p in parts]),
        counts=sum(p.counts for p in parts),
        marginals=np.concatenate([p.marginals for p in parts]) if keep_marginals else None,
    )


def _forward_backward_batch(mdp, policy, observed, rows, with_posterior, keep_marginals) -> Posterior:
    S, A = mdp.n_states, mdp.n_actions
    SA = S * A
    codes = observed.codes[rows]
    lengths = observed.lengths[rows]
    n, L = codes.shape
    T_flat = mdp.T.reshape(SA, S)
    T_flat_t = np.ascontiguousarray(T_flat.T)
    policy = np.asarray(policy, dtype=np.float64)
    E = observed.emissions.reshape(-1, SA)
    # Emission × policy per step, gathered once: w_t(s, a) = e_t(s, a)·π_t(a|s), [L, n, SA].
    if policy.ndim == 2:
        weights = (E * policy.reshape(1, SA))[codes.T]
    else:
        weights = E[codes.T] * policy[:L].reshape(L, 1, SA)

    weights3 = weights.reshape(L, n, S, A)
    alpha = np.empty((L, n, SA))
    c = np.empty((L, n))
    a_t = np.repeat(mdp.start, A)[None, :] * weights[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        for t in range(L):
            if t > 0:
                # α_t(s, a) = e_t(s, a)·π(a|s)·Σ_{s', a'} α_{t−1}(s', a')·T(s', a', s)
                a_t = ((alpha[t - 1] @ T_flat)[:, :, None] * weights3[t]).reshape(n, SA)
            np.sum(a_t, axis=1, out=c[t])
            np.multiply(a_t, (1.0 / c[t])[:, None], out=alpha[t])
    if not (c > 0).all():
        t, k = (int(i[0]) for i in np.nonzero(~(c > 0)))
        raise BadInputError(
            f"trajectory {int(rows[k])} has probability 0 under the MDP and observation model at step {t} "
            f"(an observed transition or observation the model rules out); check the dataset against the MDP")
    log_c = np.log(c)
    log_likelihood = log_c.sum(axis=0)
    if not with_posterior:
        return Posterior(log_likelihood, counts=np.zeros((S, A)))

    c_inv = np.exp(-log_c)
    # β_t(s, a) = Σ_{s'} T(s, a, s')·Σ_{a'} w_{t+1}(s', a')·β_{t+1}(s', a') / c_{t+1}; stored in place of α
    # as the posterior α_t·β_t.
    b = np.ones((n, SA))
    post = alpha  # overwritten step by step with the posterior marginals
    for t in range(L - 1, -1, -1):
        if t < L - 1:
            w = (weights3[t + 1] * b.reshape(n, S, A)).sum(axis=2)
            b = (w * c_inv[t + 1][:, None]) @ T_flat_t
        post[t] = alpha[t] * b
    valid = np.arange(L)[:, None] < lengths[None, :]  # [L, n]
    post *= valid[:, :, None]
    counts = post.sum(axis=(0, 1)).reshape(S, A)
    marginals = post.transpose(1, 0, 2).reshape(n, L, S, A) if keep_marginals else None
    return Posterior(log_likelihood, counts, marginals)


# --------------------------------------------------------------------------- references


def brute_force_marginal(mdp: TabularMDP, policy: np.ndarray, grad_log_policy: np.ndarray | None,
                         obs_states: np.ndarray, obs_actions: np.ndarray,
                         observation_model: np.ndarray | None = None) -> tuple[float, np.ndarray | None]:
    """log P(o | θ) and its gradient for one trajectory of raw observations (-1 = unseen)
    by enumerating every hidden (s, a) sequence: Σ_τ P(τ)·Π_t P(o_t | s_t, a_t), gradient
    Σ_τ w_τ·Σ_t ∇log π(a_t|s_t) / Σ_τ w_τ. Cost (S·A)^L: tiny MDPs only.

    The emission is computed here from the observation model O (identity when None),
    independently of ``encode_observations``: both seen, O[(s, a), (s_obs, a_obs)]; state
    only, Σ_{a'} O[(s, a), (s_obs, a')]; action only, Σ_{s'} O[(s, a), (s', a_obs)];
    neither, 1."""
    S, A = mdp.n_states, mdp.n_actions
    O = np.eye(S * A) if observation_model is None else np.asarray(observation_model, dtype=np.float64)
    O4 = O.reshape(S, A, S, A)  # [true s, true a, observed s, observed a]
    obs_states, obs_actions = np.asarray(obs_states), np.asarray(obs_actions)
    L = len(obs_states)

    def emission(t: int, s: int, a: int) -> float:
        so, ao = int(obs_states[t]), int(obs_actions[t])
        if so >= 0 and ao >= 0:
            return float(O4[s, a, so, ao])
        if so >= 0:
            return float(O4[s, a, so, :].sum())
        if ao >= 0:
            return float(O4[s, a, :, ao].sum())
        return 1.0

    total = 0.0
    grad = None if grad_log_policy is None else np.zeros(grad_log_policy.shape[-1])
    for seq in itertools.product(range(S * A), repeat=L):
        s = [x // A for x in seq]
        a = [x % A for x in seq]
        w = mdp.start[s[0]]
        for t in range(L):
            if t > 0:
                w *= mdp.T[s[t - 1], a[t - 1], s[t]]
            w *= policy[s[t], a[t]] * emission(t, s[t], a[t])
            if w == 0.0:
                break
        if w == 0.0:
            continue
        total += w
        if grad is not None:
            grad += w * sum(grad_log_policy[s[t], a[t]] for t in range(L))
    if grad is not None:
        grad /= total
    return float(np.log(total)), grad


def brute_force_block_marginal(mdp: TabularMDP, policy: np.ndarray, states: np.ndarray, actions: np.ndarray) -> float:
    """log P(o | θ) of a noise-free trajectory whose unseen steps (state -1) are summed
    out by enumerating every completion with non-zero probability, one path at a time
    (paths are never merged, so the work grows like (branching)^d with a block of d
    hidden steps — the cost the forward–backward recursion avoids)."""
    states = np.asarray(states)
    actions = np.asarray(actions)
    L = len(states)
    # Paths as parallel arrays: current state, pending action, log weight.
    if states[0] >= 0:
        cur = np.array([states[0]])
        logw = np.log(np.array([mdp.start[states[0]]]))
    else:
        cur = np.flatnonzero(mdp.start > 0)
        logw = np.log(mdp.start[cur])
    for t in range(L):
        if states[t] >= 0:
            keep = cur == states[t]
            cur, logw = cur[keep], logw[keep]
        if actions[t] >= 0:
            act = np.full(len(cur), actions[t])
        else:
            # Branch on every action.
            cur, act = np.repeat(cur, mdp.n_actions), np.tile(np.arange(mdp.n_actions), len(cur))
            logw = np.repeat(logw, mdp.n_actions)
        logw = logw + np.log(policy[cur, act])
        if t == L - 1:
            break
        if states[t + 1] >= 0:
            p = mdp.T[cur, act, states[t + 1]]
            ok = p > 0
            cur, logw = np.full(int(ok.sum()), states[t + 1]), logw[ok] + np.log(p[ok])
        else:
            # Branch on every reachable next state.
            probs = mdp.T[cur, act]  # [M, S]
            path, nxt = np.nonzero(probs > 0)
            cur, logw = nxt, logw[path] + np.log(probs[path, nxt])
    m = logw.max()
    return float(m + np.log(np.exp(logw - m).sum()))
