"""The tabular learners by their CLI names."""

from __future__ import annotations

from hrcdata.errors import BadInputError
from hrcdata.irl.hidden_data_em import HiddenDataEM
from hrcdata.irl.map_birl import MAPBIRL
from hrcdata.irl.mmap_birl import MMAPBIRL

LEARNERS = {"mmap-birl": MMAPBIRL, "map-birl": MAPBIRL, "hidden-data-em": HiddenDataEM}


def make_learner(name: str, **hyperparameters):
    """A learner by CLI name; hyperparameters the learner does not take are an error."""
    if name not in LEARNERS:
        raise BadInputError(f"unknown learner {name!r}; choose one of {', '.join(LEARNERS)}")
    try:
        return LEARNERS[name](**hyperparameters)
    except TypeError as err:
        raise BadInputError(f"learner {name!r}: {err}") from None
