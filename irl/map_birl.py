"""MAP-BIRL (thesis, chapter 2.3; Choi & Kim 2011): MAP inference of the reward from the
observed steps only, with the observations taken as true.

    θ* = argmax log Pr(θ) + Σ_{observed (s, a)} log π(a | s; θ)

Occluded steps (and steps whose state or action was not seen) are dropped, and a
noisy observation counts as the expert's true (s, a): this is the baseline that does
not reason about occlusion or noise. The start and transition factors of eq. 2.7 do
not depend on θ and are left out of the reported log posterior. Same ascent and
hyperparameters as MMAP-BIRL (``common``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl.common import (BIRLConfig, FittedLearnerMixin, learning_agent, make_policy_model_fn,
                                posterior_value_and_gradient, resolve_mdp)
from hrcdata.irl.mdp import TabularMDP


@dataclass(frozen=True)
class MAPBIRLConfig(BIRLConfig):
    """MAP-BIRL hyperparameters (see BIRLConfig for the thesis's defaults)."""


def observed_counts(dataset: TrajectoryDataset, mdp: TabularMDP, agent: str | None = None) -> np.ndarray:
    """N[s, a]: how often each (s, a) of `agent` was observed (both state and action seen)."""
    counts = np.zeros((mdp.n_states, mdp.n_actions))
    for i, traj in enumerate(dataset.trajectories(agent)):
        s, a = traj.obs_state, traj.obs_action
        if ((s < 0) & (a < 0)).all():
            raise BadInputError(f"trajectory {i} is occluded at every step: nothing to learn from; drop it")
        seen = (s >= 0) & (a >= 0)
        if (s[seen] >= mdp.n_states).any() or (a[seen] >= mdp.n_actions).any():
            raise BadInputError(f"trajectory {i}: observed states or actions fall outside the MDP")
        np.add.at(counts, (s[seen], a[seen]), 1.0)
    if counts.sum() == 0:
        raise BadInputError("no step has both its state and action observed: MAP-BIRL has nothing to learn from")
    return counts


class MAPBIRL(FittedLearnerMixin):
    """MAP Bayesian IRL on the observed steps. ``MAPBIRL(...).fit(dataset)`` sets
    ``weights_``, ``policy_``, ``q_values_``, ``log_posterior_``, ``n_iter_``, ``converged_``."""

    name = "map-birl"

    def __init__(self, **hyperparameters):
        self.config = MAPBIRLConfig(**hyperparameters)

    def fit(self, dataset: TrajectoryDataset, mdp: TabularMDP | None = None, agent: str | None = None) -> "MAPBIRL":
        """Learn from `agent`'s trajectories (default: the dataset's only agent)."""
        t0 = time.perf_counter()
        cfg = self.config
        mdp = resolve_mdp(dataset, mdp, agent)
        counts = observed_counts(dataset, mdp, learning_agent(dataset, agent))
        model = make_policy_model_fn(mdp, cfg)

        def objective(theta):
            pm = model(theta)
            return posterior_value_and_gradient(cfg.prior, theta, np.sum(counts * pm.log_policy), counts, pm)

        self._fit_by_ascent(mdp, objective, t0, cache=getattr(model, "cache", None))
        return self
