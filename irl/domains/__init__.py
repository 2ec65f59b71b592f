"""Registered tabular domains: a name -> a `Domain` (MDP, state factors, observation model).

==============  ======  =======  =====================================================
name            states  actions  what
==============  ======  =======  =====================================================
forest          16      4        4×4 Forest world of the thesis's chapter 5.4.1 (`forest.py`)
sorting-single  48      5        single-agent onion sorting, chapter 5.4.2
                                 (`sorting_single.py`; alias ``sorting``)
sorting-team    96      6        one agent's local view of the cell's team Dec-MDP,
                                 chapter 6.2.2 (`sorting_team.py`, `hrcdata.tasks.sorting`)
firefighting-  7560    6        the open firefighting team of chapter 7.3.1, one agent's
open                             local state (`firefighting_open.py`, `hrcdata.irl.firefighting_open`);
                                 datasets only: no tabular MDP (the module says why)
assembly-open   231     8        the open table-assembly team of chapter 7.3.2, one agent's
                                 local state (`assembly_open.py`, `hrcdata.tasks.assembly`);
                                 datasets only, as firefighting-open
sorting-typed   384     10       the sorting team with types, gestures and the robot's two
                                 modes, chapter 8 (`sorting_typed.py`, `hrcdata.irl.sorting_typed`);
                                 datasets only, as firefighting-open
custom          any     any      a user `.npz` MDP (DESIGN.md "Custom tabular MDPs"; `custom.py`)
==============  ======  =======  =====================================================

Each module documents its state indexing, action names, features and true weights.
`DOMAINS` is the one registry (CLI choices and error messages are read from it);
`ALIASES` keeps older names working for datasets written under them.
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
    observed (s, a)) at a noise level in [0, 1]; ``default_noise`` is the thesis's level;
    ``cover_states`` are the states in which the expert can be hidden by state-dependent
    occlusion (``demos``, occlusion mode ``cover``; empty where the domain defines none)."""

    name: str
    mdp: TabularMDP
    state_factors: tuple[StateFactor, ...]
    observation_model: Callable[[float], np.ndarray]
    default_noise: float
    mdp_path: str | None = None
    cover_states: tuple[int, ...] = ()
    # Multi-agent domains (sorting-team): the dataset's agents, whose view ``mdp`` is,
    # and how to make another agent's view (``for_agent``).
    agents: tuple[str, ...] = ("expert",)
    agent: str = "expert"
    make_for_agent: Callable[[str], "Domain"] | None = None

    def for_agent(self, agent: str | None) -> "Domain":
        """The domain as ``agent`` sees it (its MDP and true weights); single-agent
        domains have one view, whatever the dataset calls its agent."""
        if agent is None or agent == self.agent or self.make_for_agent is None:
            return self
        if agent not in self.agents:
            raise BadInputError(f"domain {self.name!r} has agents {', '.join(self.agents)}, not {agent!r}")
        return self.make_for_agent(agent)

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

    def dataset_meta(self, provenance: dict | None = None, agents: tuple[str, ...] | None = None) -> DatasetMeta:
        return DatasetMeta(domain=self.name, agents=agents or self.agents, state_factors=self.state_factors,
                           action_names=self.mdp.action_names, provenance=dict(provenance or {}),
                           mdp_path=self.mdp_path)


@dataclass(frozen=True)
class TablelessView:
    """One agent's view of a team domain whose local view is no Markov chain (open teams,
    typed teams): what datasets read of its MDP (sizes, action names, discount); asking
    it for the transition model, the reward features or the start distribution ends in
    one line naming the domain and saying why (`reason`: what to learn it with)."""

    name: str
    domain: str
    n_states: int
    n_actions: int
    action_names: tuple[str, ...]
    gamma: float
    reason: str
    true_weights: None = None
    state_names: None = None
    feature_names: None = None

    def _refuse(self, what: str):
        raise BadInputError(f"domain {self.domain!r} has no tabular {what}: {self.reason}")

    @property
    def n_features(self) -> int:
        self._refuse("reward features")

    @property
    def T(self) -> np.ndarray:
        self._refuse("transition model T")

    @property
    def features(self) -> np.ndarray:
        self._refuse("reward features")

    @property
    def start(self) -> np.ndarray:
        self._refuse("start distribution")


def state_names(factors: tuple[StateFactor, ...]) -> tuple[str, ...]:
    """Flat state names in the dataset convention (first factor fastest)."""
    meta = DatasetMeta(domain="names", agents=("x",), state_factors=factors, action_names=("a",))
    return tuple(meta.state_name(s) for s in range(meta.n_states))


@dataclass(frozen=True)
class DomainEntry:
    """A registered domain: its module (with a ``make()``) and a one-line summary."""

    module: str
    summary: str


DOMAINS: dict[str, DomainEntry] = {
    "forest": DomainEntry("hrcdata.irl.domains.forest", "4x4 Forest world (thesis 5.4.1)"),
    "sorting-single": DomainEntry("hrcdata.irl.domains.sorting_single", "single-agent onion sorting (thesis 5.4.2)"),
    "sorting-team": DomainEntry("hrcdata.irl.domains.sorting_team",
                                "one agent's local view of the sorting cell's team Dec-MDP (thesis 6.2.2)"),
    "firefighting-open": DomainEntry("hrcdata.irl.domains.firefighting_open",
                                     "one agent's local state in the open firefighting team (thesis 7.3.1)"),
    "assembly-open": DomainEntry("hrcdata.irl.domains.assembly_open",
                                 "one agent's local state in the open table-assembly team (thesis 7.3.2)"),
    "sorting-typed": DomainEntry("hrcdata.irl.domains.sorting_typed",
                                 "the sorting team with types, gestures and two robot modes (thesis ch. 8)"),
    "custom": DomainEntry("hrcdata.irl.domains.custom", "your own MDP from an .npz (--mdp FILE.npz)"),
}
ALIASES = {"sorting": "sorting-single"}
DOMAIN_NAMES = (*DOMAINS, *ALIASES)


def canonical_name(name: str) -> str:
    """The registered name behind ``name`` (an alias resolves to its domain)."""
    return ALIASES.get(name, name)


def get_domain(name: str, mdp_path: str | None = None) -> Domain:
    """The registered domain ``name``; ``custom`` (or any name with ``mdp_path``) loads an .npz."""
    import importlib

    if mdp_path is not None or name == "custom":
        if mdp_path is None:
            raise BadInputError("domain 'custom' needs an MDP file: pass --mdp FILE.npz")
        return importlib.import_module(DOMAINS["custom"].module).make(mdp_path)
    entry = DOMAINS.get(canonical_name(name))
    if entry is None:
        raise BadInputError(f"unknown domain {name!r}; registered: {', '.join(DOMAIN_NAMES)} "
                            f"(or pass --mdp FILE.npz for your own MDP)")
    return importlib.import_module(entry.module).make()
