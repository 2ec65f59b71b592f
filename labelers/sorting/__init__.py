"""The sorting task's labelling: its rules, its grammar decoder and its SA-Net labeler.

Written in the sorting task's vocabulary (its local state factors, actions, regions,
protocol and grammar), which it takes from the sorting `TaskSpec` (`task`: the
registry's, never the task's modules): a task brings its own labelling, the way it
brings its own MDP. Extraction reaches it through `hrcdata.labelers.task_labelling`
with the recording's TaskSpec, never by importing it; the labelers are built with that
spec and refuse another task's.

- `rules`: the rule-based labeler on the scene; `reach`: whether an onion is in an
  agent's reach; `truth`: the scene from /groundtruth (the oracle perception);
- `decoding`: frame posteriors decoded into decisions under the task's grammar;
- `sanet`, `sanet_labeler`, `sanet_training`: the SA-Net-style network and its labeler;
- `task`: the sorting TaskSpec this package is written against.
(The closed loop's robot seeing through its own camera is `hrcdata.perception.robot_senses`.)
"""

from __future__ import annotations

from pathlib import Path

LABELERS = ("rules", "sanet")


def make_labeler(name: str, task="sorting", *, weights=None, decoder: str = "grammar", min_frames: int = 2):
    """The labeler `name` (one of LABELERS) of `task` (its TaskSpec or name: this
    package's task, else one line): the rules, or SA-Net with `weights` (None: the
    shipped ones), `decoder` (grammar or frames) and its shortest decision."""
    from hrcdata.errors import BadInputError
    from hrcdata.labelers.sorting.task import check_task

    check_task(task)

    if name == "rules":
        from hrcdata.labelers.sorting.rules import RuleLabeler
        return RuleLabeler()
    if name == "sanet":
        from hrcdata.labelers.sorting.decoding import DecoderConfig
        from hrcdata.labelers.sorting.sanet_labeler import SANetLabeler
        return SANetLabeler(weights, decoder=decoder, decoder_config=DecoderConfig(min_frames=min_frames))
    raise BadInputError(f"the sorting task has no labeler {name!r}; labelers: {', '.join(LABELERS)}")


def labeler_weight_files(name: str, weights=None) -> list[Path]:
    """The files labeler `name` loads (for `extract --resume`'s key)."""
    if name != "sanet":
        return []
    from hrcdata.labelers.sorting.sanet_labeler import DEFAULT_WEIGHTS
    return [Path(weights or DEFAULT_WEIGHTS)]


def oracle_perception(task="sorting"):
    """Scene frames from the recording's /groundtruth (evaluation only)."""
    from hrcdata.labelers.sorting.task import check_task
    from hrcdata.labelers.sorting.truth import OraclePerception

    check_task(task)
    return OraclePerception()
