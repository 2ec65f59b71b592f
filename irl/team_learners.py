"""The team learners by their CLI names (``hrcdata train {dec-airl,central-airl,bc,odec-airl}``)."""

from __future__ import annotations

from hrcdata.errors import BadInputError

# name -> (module, class); imported on use, so listing names does not import torch.
TEAM_LEARNERS = {
    "dec-airl": ("hrcdata.irl.dec_airl", "DecAIRL"),
    "central-airl": ("hrcdata.irl.dec_airl", "CentralAIRL"),
    "bc": ("hrcdata.irl.behaviour_cloning", "BehaviourCloning"),
    "odec-airl": ("hrcdata.irl.odec_airl", "ODecAIRL"),  # open teams (firefighting-open, assembly-open)
}
# `dec-airl` on an open-team domain's dataset: Dec-AIRL with every agent present
# throughout (the closed team), the baseline of the thesis's Tables 7.1 and 7.2; trained
# on `hrcdata expert <domain> --closed` data, its rollouts in the closed team's env.
CLOSED_TEAM_BASELINES = {
    "firefighting-open": ("hrcdata.irl.odec_experiments", "ClosedTeamDecAIRL"),
    "assembly-open": ("hrcdata.irl.assembly_open_experiments", "ClosedAssemblyDecAIRL"),
}


def team_learner_class(name: str, domain: str | None = None):
    """The learner class of ``name``; ``domain`` (a dataset's) picks the closed-team
    Dec-AIRL baseline for an open-team domain's `dec-airl`."""
    import importlib

    if name not in TEAM_LEARNERS:
        raise BadInputError(f"unknown team learner {name!r}; choose one of {', '.join(TEAM_LEARNERS)}")
    module, cls = CLOSED_TEAM_BASELINES[domain] if name == "dec-airl" and domain in CLOSED_TEAM_BASELINES \
        else TEAM_LEARNERS[name]
    return getattr(importlib.import_module(module), cls)


def make_team_learner(name: str, device: str = "cpu", domain: str | None = None, **config):
    """A learner by name (and the dataset's ``domain``: ``team_learner_class``) with its
    config's defaults overridden by ``config`` (e.g. ``seed=3, iterations=20``)."""
    cls = team_learner_class(name, domain)
    try:
        return cls(cls.config_class(**config), device=device)
    except TypeError as err:
        raise BadInputError(f"learner {name!r}: {err}") from None
