"""The assembly task's labelling: each agent's TaskName, TaskStatus, Collab and action,
and the team id, from what the assembly cell's perception sees.

Written in the assembly task's vocabulary, which it takes from the assembly `TaskSpec`
(`task`: the registry's, never the task's module). Extraction reaches it through
`hrcdata.labelers.task_labelling` with the recording's TaskSpec.

- `rules`: the rule-based labeler (`AssemblyRuleLabeler`): the recording cut into the
  team's joint steps, each agent's action in each step recognised from the parts, the
  hands (the robot's /tf and gripper, the human's glove), the local states replayed under the task's
  rules, the team from the human seen inside the cell;
- `hrcdata.perception.assembly`: the perception pass it reads (`make_perception`).

The assembly task has one labeler, the rules; `sanet` (extract's default, the sorting
task's network) gives the rules too, so `hrcdata extract` needs no option for it.
"""

from __future__ import annotations

from pathlib import Path

LABELERS = ("rules",)


def make_labeler(name: str, task="assembly", *, weights=None, decoder: str = "grammar", min_frames: int = 2):
    """The labeler `name` of `task` (its TaskSpec or name: this package's task, else one line)."""
    from hrcdata.errors import BadInputError
    from hrcdata.labelers.assembly.task import check_task

    check_task(task)
    if name in ("rules", "sanet"):
        from hrcdata.labelers.assembly.rules import AssemblyRuleLabeler
        labeler = AssemblyRuleLabeler()
        if name != "rules":
            labeler.note = f"the assembly task has no {name} labeler: labelled by its rules"
        return labeler
    raise BadInputError(f"the assembly task has no labeler {name!r}; labelers: {', '.join(LABELERS)}")


def labeler_weight_files(name: str, weights=None) -> list[Path]:
    return []


def make_perception(task, options):
    """The perception the assembly labeler reads (`hrcdata.perception.assembly`), with the
    pipeline's calibration option."""
    from hrcdata.labelers.assembly.task import check_task
    from hrcdata.perception.assembly import AssemblyPerception

    check_task(task)
    return AssemblyPerception(task, calibration=options.calibration)


def oracle_perception(task="assembly"):
    from hrcdata.errors import BadInputError

    raise BadInputError("the assembly task has no oracle perception; extract with the perception of its tags")
