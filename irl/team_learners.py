"""The team learners by their CLI names (``hrcdata train {dec-airl,central-airl,bc,odec-airl}``)."""

from __future__ import annotations

from hrcdata.errors import BadInputError

# name -> (module, class); imported on use, so listing names does not import torch.
TEAM_LEARNERS = {
    "dec-airl": ("hrcdata.irl.dec_airl", "DecAIRL"),
    "central-airl": ("hrcdata.irl.dec_airl", "CentralAIRL"),
    "bc": ("hrcdata.irl.behaviour_cloning", "BehaviourCloning"),
    "odec-airl": ("hrcdata.irl.odec_airl", "ODecAIRL"),  # open teams (firefighting-open)
}


def team_learner_class(name: str):
    import importlib

    if name not in TEAM_LEARNERS:
        raise BadInputError(f"unknown team learner {name!r}; choose one of {', '.join(TEAM_LEARNERS)}")
    module, cls = TEAM_LEARNERS[name]
    return getattr(importlib.import_module(module), cls)


def make_team_learner(name: str, device: str = "cpu", **config):
    """A learner by name with its config's defaults overridden by ``config`` (e.g.
    ``seed=3, iterations=20``)."""
    cls = team_learner_class(name)
    try:
        return cls(cls.config_class(**config), device=device)
    except TypeError as err:
        raise BadInputError(f"learner {name!r}: {err}") from None
