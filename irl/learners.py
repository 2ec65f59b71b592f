"""The learners by their CLI names: one registry for `train`, `experiment` and the demo.

Entries name their class and config by import path, so listing learners (and `hrcdata
train --help`) imports none of them (the team learners pull in torch). A learner class
takes its config's fields as keyword arguments, learns in `fit(dataset, mdp=None,
agent=None)` and exposes what it learned in attributes ending in `_`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from hrcdata.errors import BadInputError


@dataclass(frozen=True)
class LearnerEntry:
    """A registered learner: "module:Class" of the learner and of its config."""

    learner: str
    config: str
    summary: str
    kind: str = "tabular"  # "tabular": single-agent, on a TabularMDP; writes policy.csv


LEARNERS: dict[str, LearnerEntry] = {
    "mmap-birl": LearnerEntry("hrcdata.irl.mmap_birl:MMAPBIRL", "hrcdata.irl.mmap_birl:MMAPBIRLConfig",
                              "marginal-MAP Bayesian IRL, exact under occlusion and noise (thesis ch. 5)"),
    "hidden-data-em": LearnerEntry("hrcdata.irl.hidden_data_em:HiddenDataEM",
                                   "hrcdata.irl.hidden_data_em:HiddenDataEMConfig",
                                   "HiddenDataEM (Bogert et al. 2016) with the observation model (baseline)"),
    "map-birl": LearnerEntry("hrcdata.irl.map_birl:MAPBIRL", "hrcdata.irl.map_birl:MAPBIRLConfig",
                             "MAP Bayesian IRL on the observed steps, taken as true (baseline)"),
}
# In the thesis's order of comparison (experiments list them so).
TABULAR_LEARNERS = tuple(name for name, entry in LEARNERS.items() if entry.kind == "tabular")


def _load(path: str):
    module, attr = path.split(":")
    return getattr(importlib.import_module(module), attr)


def _entry(name: str) -> LearnerEntry:
    if name not in LEARNERS:
        raise BadInputError(f"unknown learner {name!r}; choose one of {', '.join(LEARNERS)}")
    return LEARNERS[name]


def learner_class(name: str):
    return _load(_entry(name).learner)


def config_class(name: str):
    return _load(_entry(name).config)


def make_learner(name: str, **hyperparameters):
    """A learner by CLI name; hyperparameters the learner does not take are an error."""
    cls = learner_class(name)
    try:
        return cls(**hyperparameters)
    except TypeError as err:
        raise BadInputError(f"learner {name!r}: {err}") from None
