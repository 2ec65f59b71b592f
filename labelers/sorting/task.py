"""The task this package labels, as it receives it: the sorting `TaskSpec`, from the
registry (`hrcdata.tasks.task_spec`), never from the task's modules.

The package is written in that task's vocabulary: its local state factors and actions
(`mdp`: `TaskSpec.vocabulary`), the regions' tests and dimensions (`regions`:
`TaskSpec.geometry`), the protocol both agents follow (`protocol`) and the grammar its
decoder follows (`grammar`: `TaskSpec.grammar`). A labeler checks that the task it is
given speaks it (`check_task`).
"""

from __future__ import annotations

from hrcdata.errors import BadInputError
from hrcdata.tasks import task_spec

TASK = task_spec("sorting")
mdp = TASK.vocabulary
regions = TASK.geometry
protocol = TASK.protocol
grammar = TASK.grammar


def check_task(task) -> None:
    """One line when `task` (a TaskSpec or its name) is not the task this package labels."""
    name = getattr(task, "name", task)
    if name != TASK.name:
        raise BadInputError(f"the {TASK.name} labelers cannot label the {name} task")
