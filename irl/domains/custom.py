"""A user's own MDP from an ``.npz`` (DESIGN.md "Custom tabular MDPs").

States are one factor ``state`` whose value names are the file's ``state_names`` (or
``0..S−1``); actions are ``action_names`` (or ``0..A−1``). The observation model at a
noise level confuses each state with a uniformly chosen other state with that
probability (actions are seen as done); datasets may carry any other model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hrcdata.datasets.trajectories import StateFactor
from hrcdata.irl.domains import Domain
from hrcdata.irl.mdp import TabularMDP, load_npz


def uniform_state_noise(n_states: int, n_actions: int, noise: float) -> np.ndarray:
    S, A = n_states, n_actions
    if S == 1:
        return np.eye(S * A)
    state_part = np.full((S, S), noise / (S - 1))
    np.fill_diagonal(state_part, 1.0 - noise)
    return np.kron(state_part, np.eye(A))


def make(path: str | Path) -> Domain:
    mdp = load_npz(path)
    S, A = mdp.n_states, mdp.n_actions
    names = mdp.state_names or tuple(str(s) for s in range(S))
    actions = mdp.action_names or tuple(str(a) for a in range(A))
    mdp = TabularMDP(T=mdp.T, features=mdp.features, gamma=mdp.gamma, start=mdp.start,
                     true_weights=mdp.true_weights, state_names=tuple(f"(state={n})" for n in names),
                     action_names=actions, name=mdp.name, feature_names=mdp.feature_names)
    return Domain("custom", mdp, (StateFactor("state", names),),
                  lambda noise: uniform_state_noise(S, A, noise), 0.0, mdp_path=str(path))
