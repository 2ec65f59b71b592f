"""MMAP-BIRL (thesis, chapter 5.3; appendix B): marginal-MAP Bayesian IRL under occlusion
and observer noise.

Maximise over θ

    log Pr(θ) + Σ_Y log Σ_τ P(o_Y, τ | θ),     P(o, τ | θ) = P(τ | θ)·Π_t O(o_t | s_t, a_t)

where τ is the expert's hidden (s, a) chain, an occluded step emits 1 and the policy
is Boltzmann over Q (soft or hard Q*). The marginal is computed exactly by the
forward–backward recursion (``inference.forward_backward``), and so is its gradient:

    ∇ log Σ_τ P(o, τ | θ) = Σ_t E[∇ log π(a_t | s_t) | o, θ] = Σ_{s,a} N(s, a)·∇ log π(a|s)

with N the posterior expected visit counts (start and transition terms do not depend
on θ). The prior adds −(θ − μ)/σ². The ascent is the thesis's (β = 0.3, δ = 0.01, decay
0.95, γ of the MDP, stop at ε·(1 − γ)/γ), see ``common.gradient_ascent``; with
q="optimal" the reward-optimality-region cache of Choi & Kim can skip planning.

Unlike the thesis's public code (which adds log-likelihoods of single-step
completions and samples noisy observations by Monte Carlo), nothing here is
approximated, and the cost is linear in trajectory length for any occlusion pattern.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.irl.common import (BIRLConfig, FittedLearnerMixin, learning_agent, make_policy_model_fn,
                                observed_trajectories, posterior_value_and_gradient, resolve_mdp)
from hrcdata.irl.inference import forward_backward
from hrcdata.irl.mdp import TabularMDP


@dataclass(frozen=True)
class MMAPBIRLConfig(BIRLConfig):
    """MMAP-BIRL hyperparameters (see BIRLConfig for the thesis's defaults)."""


class MMAPBIRL(FittedLearnerMixin):
    """Marginal-MAP Bayesian IRL. ``MMAPBIRL(beta=0.3, ...).fit(dataset)`` sets
    ``weights_``, ``policy_``, ``q_values_``, ``log_posterior_``, ``n_iter_``,
    ``converged_``, ``fit_time_``."""

    name = "mmap-birl"

    def __init__(self, **hyperparameters):
        self.config = MMAPBIRLConfig(**hyperparameters)

    def log_posterior(self, theta: np.ndarray, mdp: TabularMDP, observed, with_gradient: bool = True,
                      model=None):
        """(log prior + Σ log marginal likelihood, its gradient) at θ."""
        cfg = self.config
        model = model or make_policy_model_fn(mdp, cfg)
        pm = model(theta, with_gradient)
        post = forward_backward(mdp, pm.policy, observed, with_posterior=with_gradient)
        return posterior_value_and_gradient(cfg.prior, theta, post.log_likelihood.sum(), post.counts,
                                            pm if with_gradient else None)

    def fit(self, dataset: TrajectoryDataset, mdp: TabularMDP | None = None, agent: str | None = None) -> "MMAPBIRL":
        """Learn from `agent`'s trajectories (default: the dataset's only agent)."""
        t0 = time.perf_counter()
        cfg = self.config
        mdp = resolve_mdp(dataset, mdp, agent)
        observed = observed_trajectories(dataset, mdp, agent=learning_agent(dataset, agent))
        model = make_policy_model_fn(mdp, cfg)
        self._fit_by_ascent(mdp, lambda th: self.log_posterior(th, mdp, observed, model=model), t0,
                            cache=getattr(model, "cache", None))
        return self
