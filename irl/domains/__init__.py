"""Registered tabular domains: a name -> a `Domain` (MDP, state factors, observation model).

=========  ======  =======  ==========================================================
name       states  actions  what
=========  ======  =======  ==========================================================
forest     16      4        4×4 Forest world of the seed's chapter 5.4.1 (`forest.py`)
sorting    48      5        single-agent onion sorting, chapter 5.4.2 (`sorting.py`)
custom     any     any      a user `.npz` MDP (DESIGN.md "Custom tabular MDPs"; `custom.py`)
=========  ======  =======  ==========================================================

Each module documents its state indexing, action names, features and true weights.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from hrcdata.datasets.trajectories import DatasetMeta, StateFactor
from hrcdata.errors import BadInputError
from hrcdata.irl.mdp import TabularMDP


@dataclass(frozen=True)
class Domain:
    """A tabular domain: its MDP, how its flat states decompose, and its observer noise.

    ``observation_model(noise)`` gives the [S·A, S·A] model (row true (s, a), column
    observed (s, a)) at a noise level in [0, 1]; ``default_noise`` is the seed's level;
    ``cover_states`` are the states in which the expert can be hidden by state-dependent
    occlusion (``demos``, occlusion mode ``cover``; empty where the domain defines none)."""

    name: str
    mdp: TabularMDP
    state_factors: tuple[StateFactor, ...]
    observation_model: Callable[[float], np.ndarray]
    default_noise: float
    mdp_path: str | None = None
    cover_states: tuple[int, ...] = ()

    def with_true_weights(self, weights) -> "Domain":
        """The same domain with another demonstrator reward (a sensitivity study); the
        weights must match the domain's features."""
        try:
            w = np.asarray(weights, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise BadInputError(f"true weights must be numbers, got {weights!r}") from None
        k = self.mdp.n_features
        if w.size != k:
            raise BadInputError(f"domain {self.name!r} has {k} features ({w.size} true "
                                f"weight{'s' if w.size != 1 else ''} given)")
        if not np.isfinite(w).all():
            raise BadInputError(f"true weights must be finite, got {w.tolist()}")
        return replace(self, mdp=replace(self.mdp, true_weights=w))

    def dataset_meta(self, provenance: dict | None = None) -> DatasetMeta:
        return DatasetMeta(domain=self.name, agents=("expert",), state_factors=self.state_factors,
                           action_names=self.mdp.action_names, provenance=dict(provenance or {}),
                           mdp_path=self.mdp_path)


def state_names(factors: tuple[StateFactor, ...]) -> tuple[str, ...]:
    """Flat state names in the dataset convention (first factor fastest)."""
    meta = DatasetMeta(domain="names", agents=("x",), state_factors=factors, action_names=("a",))
    return tuple(meta.state_name(s) for s in range(meta.n_states))


def state_noise_model(n_states: int, n_actions: int, confusions: dict[int, dict[int, float]]) -> np.ndarray:
    """Observation model that only confuses states: true (s, a) is seen as (s', a) with
    probability confusions[s][s'] (the rest of the mass stays on (s, a)); actions are seen as done."""
    S, A = n_states, n_actions
    O = np.eye(S * A)
    for s, row in confusions.items():
        for s_seen, p in row.items():
            for a in range(A):
                O[s * A + a, s * A + a] -= p
                O[s * A + a, s_seen * A + a] += p
    if (O < -1e-12).any():
        raise ValueError("confusion probabilities of a state exceed 1")
    return np.clip(O, 0.0, 1.0)


DOMAIN_NAMES = ("forest", "sorting", "custom")


def get_domain(name: str, mdp_path: str | None = None) -> Domain:
    """The registered domain ``name``; ``custom`` (or any name with ``mdp_path``) loads an .npz."""
    if mdp_path is not None or name == "custom":
        if mdp_path is None:
            raise BadInputError("domain 'custom' needs an MDP file: pass --mdp FILE.npz")
        from hrcdata.irl.domains import custom
        return custom.make(mdp_path)
    if name == "forest":
        from hrcdata.irl.domains import forest
        return forest.make()
    if name == "sorting":
        from hrcdata.irl.domains import sorting
        return sorting.make()
    raise BadInputError(f"unknown domain {name!r}; registered: {', '.join(DOMAIN_NAMES)} "
                        f"(or pass --mdp FILE.npz for your own MDP)")
