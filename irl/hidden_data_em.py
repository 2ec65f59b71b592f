"""HiddenDataEM (Bogert, Lin, Doshi & Kulić 2016), generalised with an observation
model as the thesis's chapter 5.4 did, with the Bayesian learners' Gaussian prior: a
(generalised, MAP) expectation–maximisation over the expert's hidden steps.

Model. The expert follows the finite-horizon maximum-causal-entropy policy of
R_θ = Φ·θ. In a trajectory of length T_n, step t has h = T_n − t steps to go and

    π_t(a|s; θ) = π^{(h)}(a|s) = softmax(β·Q^{(h)}(s, ·)),   Q^{(h)} = R + γ·T·V^{(h−1)},
    V^{(h)}(s) = (1/β)·logsumexp(β·Q^{(h)}(s, ·)),           V^{(0)} = 0.

"Generalised with the observation model" means: Bogert et al. treat only the occluded
steps as hidden and take the visible ones as the expert's true (s, a); here every
step's true (s_t, a_t) is hidden and the observation o_t is evidence about it through
P(o_t | s_t, a_t) = O[(s_t, a_t), o_t] (an occluded step emits 1; a step whose state
was seen but not its action emits Σ_{a'} O[(s, a), (s_obs, a')], and symmetrically for
an action seen without its state). With the identity O this is Bogert et al.'s model.
The complete-data log-likelihood is

    log P(τ, o | θ) = log start(s_0) + Σ_t [log π_t(a_t|s_t; θ) + log T(s_t, a_t, s_{t+1})
                      + log O(o_t | s_t, a_t)],

and only the policy terms depend on θ.

E-step. With θ_old fixed, P_t(s, a | o_n, θ_old) for every step by the exact
forward–backward pass of MMAP-BIRL with the time-indexed policy
(``inference.forward_backward``); the marginals depend on t only through h, so they
are summed into counts C_h(s, a) = Σ_n Σ_{t: T_n − t = h} P_t(s, a | o_n, θ_old).

M-step. Maximise the expected complete-data log-likelihood plus the log prior,

    M(θ) = Σ_h Σ_{s,a} C_h(s, a)·log π^{(h)}(a|s; θ) + log N(θ; μ, σ²),

by L-BFGS with its exact gradient: ∇ log π^{(h)}(a|s) = β·(dQ^{(h)}(s, a) −
Σ_{a'} π^{(h)}(a'|s)·dQ^{(h)}(s, a')), dQ^{(h)} = Φ + γ·T·dV^{(h−1)},
dV^{(h)} = Σ_a π^{(h)}·dQ^{(h)}, dV^{(0)} = 0 (the backward recursion in time).

Bogert et al. state their M-step as MaxEnt IRL (feature matching) on the E-step's
expected feature counts. For a finite-horizon causal MaxEnt policy with stochastic
transitions that dual is not M(θ) (an earlier version here maximised a discounted
dual, and the likelihood fell between iterations), so the M-step maximises M itself.

Guarantee. By Jensen, log P(o | θ) + log N(θ) rises by at least M(θ_new) − M(θ_old);
an M-step that does not raise M is not taken (a generalised EM), so the log posterior
``history_`` records is non-decreasing. The prior is the one MMAP-BIRL and MAP-BIRL use
(thesis: N(−1, 0.5)), so a comparison separates the method from the regularisation.

EM stops when no weight moves by more than ``tol`` or the log posterior rises by less
than ``rel_tol``·(1 + |log posterior|) in an iteration.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.config import Range, knob, positive
from hrcdata.irl.common import (BoltzmannPriorConfig, FittedLearnerMixin, learning_agent, observed_trajectories,
                                resolve_mdp)
from hrcdata.irl.inference import ObservedTrajectories, forward_backward
from hrcdata.irl.mdp import TabularMDP
from hrcdata.irl.planning import logsumexp_rows


@dataclass(frozen=True)
class HiddenDataEMConfig(BoltzmannPriorConfig):
    """β and the Gaussian prior of the thesis's Bayesian learners (the initial weights
    are a draw from it, like theirs); EM and M-step tolerances."""

    max_em_iter: int = knob(200, "cap on EM iterations", Range(1, None, integer=True), cli="--max-iter")
    tol: float = knob(1e-4, "EM stops when no weight moves by more than this", positive())
    rel_tol: float = knob(1e-10, "... or the log posterior rises by less than this × (1 + |log posterior|)", Range(0.0))
    m_step_max_iter: int = knob(200, "cap on L-BFGS iterations per M-step", Range(1, None, integer=True))
    # The MaxEnt policy is soft by construction; kept for a uniform learner interface.
    q: str = "soft"

    def __post_init__(self):
        super().__post_init__()
        if self.q != "soft":
            raise BadInputError("HiddenDataEM's maximum-entropy model is soft; q='optimal' does not apply")


def finite_horizon_policies(mdp: TabularMDP, weights: np.ndarray, beta: float,
                            horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """π^{(h)} [horizon + 1, S, A] and V^{(h)} [horizon + 1, S] for h steps to go (h = 0 unused)."""
    log_pis, V, _ = finite_horizon_model(mdp, weights, beta, horizon, with_gradient=False)
    pis = np.exp(log_pis)
    pis[0] = 0.0
    return pis, V


def finite_horizon_model(mdp: TabularMDP, weights: np.ndarray, beta: float, horizon: int,
                         with_gradient: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """log π^{(h)} [H + 1, S, A], V^{(h)} [H + 1, S] and (optionally) ∇_θ log π^{(h)}
    [H + 1, S, A, K] for h = 0..H steps to go (row 0 is unused: log π = 0, gradient 0)."""
    R = mdp.reward(weights)
    S, A, K = mdp.features.shape
    T_flat = mdp.T.reshape(S * A, S)
    log_pis = np.zeros((horizon + 1, S, A))
    V = np.zeros((horizon + 1, S))
    grads = np.zeros((horizon + 1, S, A, K)) if with_gradient else None
    dV = np.zeros((S, K))
    for h in range(1, horizon + 1):
        Q = R + mdp.gamma * (mdp.T @ V[h - 1])
        z = beta * Q
        lse = logsumexp_rows(z)
        V[h] = lse / beta
        log_pis[h] = z - lse[:, None]
        if with_gradient:
            pi = np.exp(log_pis[h])
            dQ = mdp.features + mdp.gamma * (T_flat @ dV).reshape(S, A, K)
            dV = np.einsum("sa,sak->sk", pi, dQ)
            grads[h] = beta * (dQ - dV[:, None, :])
    return log_pis, V, grads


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
    finite-horizon MaxEnt model), ``log_posterior_`` (that plus the log prior),
    ``history_`` (the log posterior at every E-step), ``n_iter_``, ``converged_``, ``fit_time_``."""

    name = "hidden-data-em"

    def __init__(self, **hyperparameters):
        self.config = HiddenDataEMConfig(**hyperparameters)

    def e_step(self, mdp: TabularMDP, theta: np.ndarray, groups: dict[int, ObservedTrajectories]
               ) -> tuple[float, np.ndarray]:
        """(log marginal likelihood at θ, posterior counts C_h [H + 1, S, A])."""
        horizon = max(groups)
        pis, _ = finite_horizon_policies(mdp, theta, self.config.beta, horizon)
        counts = np.zeros_like(pis)
        loglik = 0.0
        for T, obs in groups.items():
            h = T - np.arange(T)  # π_t = π^{(T − t)}
            post = forward_backward(mdp, pis[h], obs, keep_marginals=True)
            counts[h] += post.marginals.sum(axis=0)
            loglik += float(post.log_likelihood.sum())
        return loglik, counts

    def m_step_objective(self, mdp: TabularMDP, theta: np.ndarray, counts: np.ndarray,
                         with_gradient: bool = True) -> tuple[float, np.ndarray | None]:
        """M(θ) = Σ_h Σ_{s,a} C_h·log π^{(h)}(a|s; θ) + log prior(θ), and its gradient."""
        prior = self.config.prior
        log_pis, _, grads = finite_horizon_model(mdp, theta, self.config.beta, counts.shape[0] - 1, with_gradient)
        value = float(np.sum(counts * log_pis)) + prior.log_density(theta)
        if not with_gradient:
            return value, None
        return value, np.einsum("hsa,hsak->k", counts, grads) + prior.gradient(theta)

    def _m_step(self, mdp, theta_old, counts) -> tuple[np.ndarray, int]:
        old_value, _ = self.m_step_objective(mdp, theta_old, counts, with_gradient=False)

        def negative(theta):
            value, grad = self.m_step_objective(mdp, theta, counts)
            return -value, -grad

        res = minimize(negative, theta_old, jac=True, method="L-BFGS-B",
                       options={"maxiter": self.config.m_step_max_iter, "gtol": 1e-9, "ftol": 1e-15})
        # Generalised EM: take the step only if it raises M (L-BFGS never returns worse
        # than its start, but a non-finite evaluation must not slip through).
        if np.isfinite(res.fun) and -float(res.fun) >= old_value:
            return np.asarray(res.x, dtype=np.float64), int(res.nfev)
        return theta_old, int(res.nfev)

    def fit(self, dataset: TrajectoryDataset, mdp: TabularMDP | None = None, agent: str | None = None) -> "HiddenDataEM":
        """Learn from `agent`'s trajectories (default: the dataset's only agent)."""
        t0 = time.perf_counter()
        cfg = self.config
        mdp = resolve_mdp(dataset, mdp, agent)
        groups = _by_length(observed_trajectories(dataset, mdp, agent=learning_agent(dataset, agent)))
        theta = cfg.prior.sample(mdp.n_features, np.random.default_rng(cfg.seed))
        loglik, counts = self.e_step(mdp, theta, groups)
        value = loglik + cfg.prior.log_density(theta)
        history = [value]
        converged = False
        evaluations = 0
        it = 0
        for it in range(1, cfg.max_em_iter + 1):
            new_theta, nfev = self._m_step(mdp, theta, counts)
            evaluations += nfev
            moved = float(np.max(np.abs(new_theta - theta)))
            theta = new_theta
            loglik, counts = self.e_step(mdp, theta, groups)
            new_value = loglik + cfg.prior.log_density(theta)
            gain, value = new_value - value, new_value
            history.append(value)
            if cfg.verbose:
                print(f"{self.name} EM iteration {it}: log posterior {value:.6f}, moved {moved:.3g}, "
                      f"{time.perf_counter() - t0:.1f}s", file=sys.stderr)
            if moved < cfg.tol or gain <= cfg.rel_tol * (1.0 + abs(value)):
                converged = True
                break
        self._set_policy(mdp, theta, cfg.beta, "soft")
        self.log_likelihood_ = loglik
        self.log_posterior_ = value
        self.n_iter_ = it
        self.n_evaluations_ = evaluations
        self.converged_ = converged
        self.history_ = history
        self.fit_time_ = time.perf_counter() - t0
        return self
