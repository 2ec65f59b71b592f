"""The task this package labels, as it receives it: the assembly `TaskSpec`, from the
registry (`hrcdata.tasks.task_spec`), never from the task's module.

The package is written in that task's vocabulary (`mdp`: `TaskSpec.vocabulary`: the
local state's factors and enums, the actions, the subtasks and their parts, the rules
of a joint step). A labeler checks that the task it is given is this one (`check_task`).
"""

from __future__ import annotations

from hrcdata.errors import BadInputError
from hrcdata.tasks import task_spec

TASK = task_spec("assembly")
mdp = TASK.vocabulary


def check_task(task) -> None:
    """One line when `task` (a TaskSpec or its name) is not the task this package labels."""
    name = getattr(task, "name", task)
    if name != TASK.name:
        raise BadInputError(f"the {TASK.name} labelers cannot label the {name} task")
