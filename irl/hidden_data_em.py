"""HiddenDataEM (Bogert, Lin, Doshi & Kulić 2016), generalised with an observation
model as the seed's chapter 5.4 did: expectation–maximisation over the hidden steps
with maximum-(causal-)entropy IRL as the M-step.

Model. The expert follows the finite-horizon maximum-causal-entropy policy of
R_θ = Φ·θ: for a trajectory of length T, π_t(a|s) = softmax(β·Q_t(s, a)) with
Q_t = R + γ·T·V_{t+1}, V_t(s) = (1/β)·logsumexp(β·Q_t(s, ·)), V_T = 0.

E-step. With θ fixed, the posterior P(s_t, a_t | o, θ) of every step (occluded steps
emit 1, visible ones O(o | s, a)) comes from the same exact forward–backward pass as
MMAP-BIRL (time-indexed policy). It gives the expected discounted feature counts
φ̂ = Σ_n Σ_t γ^t E[φ(s_t, a_t) | o_n] and the expected start distributions D_n.

M-step. MaxEnt IRL on those expectations: maximise the concave dual
    g(θ) = θ·φ̂ − Σ_n Σ_s D_n(s)·V_0^{(T_n)}(s) − (l2/2)·|θ|²
whose gradient φ̂ − E_π[Σ_t γ^t φ] − l2·θ (feature matching) is exact, by L-BFGS.
A small ``l2`` keeps weights finite when a feature is never (or always) shown.

EM stops when no weight moves by more than ``tol`` between iterations.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl.common import FittedLearnerMixin, GaussianPrior, observed_trajectories, resolve_mdp
from hrcdata.irl.inference import ObservedTrajectories, forward_backward
from hrcdata.irl.planning import logsumexp_rows
from hrcdata.irl.mdp import TabularMDP


@dataclass(frozen=True)
class HiddenDataEMConfig:
    """β as the seed's learners; EM and M-step tolerances; initial weights drawn from
    N(init_mean, init_std²) like the Bayesian learners' prior samples."""

    beta: float = 0.3
    l2: float = 0.01
    max_em_iter: int = 100
    tol: float = 1e-4
    m_step_max_iter: int = 200
    init_mean: float = -1.0
    init_std: float = math.sqrt(0.5)
    seed: int = 0
    q: str = "soft"  # the MaxEnt policy is soft by construction; kept for a uniform learner interface
    verbose: bool = False

    def __post_init__(self):
        if not self.beta > 0:
            raise BadInputError(f"beta must be positive, got {self.beta}")
        if self.l2 < 0:
            raise BadInputError(f"l2 must be non-negative, got {self.l2}")
        if self.q != "soft":
            raise BadInputError("HiddenDataEM's maximum-entropy model is soft; q='optimal' does not apply")


def finite_horizon_policies(mdp: TabularMDP, weights: np.ndarray, beta: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """π^{(h)} [horizon + 1, S, A] and V^{(h)} [horizon + 1, S] for h steps to go (h = 0 unused)."""
    R = mdp.reward(weights)
    S, A = R.shape
    pis = np.zeros((horizon + 1, S, A))
    V = np.zeros((horizon + 1, S))
    for h in range(1, horizon + 1):
        Q = R + mdp.gamma * (mdp.T @ V[h - 1])
        z = beta * Q
        lse = logsumexp_rows(z)
        V[h] = lse / beta
        pis[h] = np.exp(z - lse[:, None])
    return pis, V


def _by_length(observed: ObservedTrajectories) -> dict[int, ObservedTrajectories]:
    groups = {}
    for T in np.unique(observed.lengths):
        rows = np.flatnonzero(observed.lengths == T)
        groups[int(T)] = ObservedTrajectories(observed.codes[rows, :T], observed.lengths[rows], observed.emissions)
    return groups


class HiddenDataEM(FittedLearnerMixin):
    """``HiddenDataEM(...).fit(dataset)`` sets ``weights_``, ``policy_`` (stationary
    Boltzmann policy over soft Q at the learned weights, for comparison with the other
    learners), ``log_likelihood_`` (log marginal likelihood of the observations under the
    MaxEnt model), ``n_iter_``, ``converged_``, ``fit_time_``."""

    name = "hidden-data-em"

    def __init__(self, **hyperparameters):
        self.config = HiddenDataEMConfig(**hyperparameters)

    def _e_step(self, mdp, theta, groups):
        """Expected discounted feature counts, start distribution per length, log-likelihood."""
        cfg = self.config
        horizon = max(groups)
        pis, _ = finite_horizon_policies(mdp, theta, cfg.beta, horizon)
        phi_hat = np.zeros(mdp.n_features)
        starts = {}
        loglik = 0.0
        for T, obs in groups.items():
            policy_t = pis[T - np.arange(T)]  # π_t = π^{(T − t)}
            post = forward_backward(mdp, policy_t, obs, discount=mdp.gamma)
            phi_hat += np.einsum("nsa,sak->k", post.discounted_counts, mdp.features)
            starts[T] = post.start.sum(axis=0)
            loglik += float(post.log_likelihood.sum())
        return phi_hat, starts, loglik

    def _m_step(self, mdp, theta0, phi_hat, starts):
        cfg = self.config
        horizon = max(starts)
        gamma_t = mdp.gamma ** np.arange(horizon)

        def negative_dual(theta):
            pis, V = finite_horizon_policies(mdp, theta, cfg.beta, horizon)
            value = float(theta @ phi_hat) - 0.5 * cfg.l2 * float(theta @ theta)
            expected = np.zeros(mdp.n_features)
            for T, D in starts.items():
                value -= float(D @ V[T])
                # Expected discounted features of the time-indexed policy from D.
                d = D
                for t in range(T):
                    sa = d[:, None] * pis[T - t]
                    expected += gamma_t[t] * np.einsum("sa,sak->k", sa, mdp.features)
                    d = sa.reshape(-1) @ mdp.T.reshape(-1, mdp.n_states)
            grad = phi_hat - expected - cfg.l2 * theta
            return -value, -grad

        res = minimize(negative_dual, theta0, jac=True, method="L-BFGS-B",
                       options={"maxiter": cfg.m_step_max_iter, "gtol": 1e-8})
        return res.x, int(res.nfev)

    def fit(self, dataset: TrajectoryDataset, mdp: TabularMDP | None = None) -> "HiddenDataEM":
        t0 = time.perf_counter()
        cfg = self.config
        mdp = resolve_mdp(dataset, mdp)
        groups = _by_length(observed_trajectories(dataset, mdp))
        theta = GaussianPrior(cfg.init_mean, cfg.init_std).sample(mdp.n_features, np.random.default_rng(cfg.seed))
        converged = False
        history = []
        evaluations = 0
        it = 0
        for it in range(1, cfg.max_em_iter + 1):
            phi_hat, starts, loglik = self._e_step(mdp, theta, groups)
            history.append(loglik)
            new_theta, nfev = self._m_step(mdp, theta, phi_hat, starts)
            evaluations += nfev
            moved = float(np.max(np.abs(new_theta - theta)))
            theta = new_theta
            if cfg.verbose:
                print(f"{self.name} EM iteration {it}: log likelihood {loglik:.6f}, moved {moved:.3g}, "
                      f"{time.perf_counter() - t0:.1f}s", file=sys.stderr)
            if moved < cfg.tol:
                converged = True
                break
        _, _, loglik = self._e_step(mdp, theta, groups)
        self._set_policy(mdp, theta, cfg.beta, "soft")
        self.log_likelihood_ = loglik
        self.log_posterior_ = loglik  # no prior: the objective reported is the likelihood
        self.n_iter_ = it
        self.n_evaluations_ = evaluations
        self.converged_ = converged
        self.history_ = history
        self.fit_time_ = time.perf_counter() - t0
        return self
