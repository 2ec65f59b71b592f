"""The collaborative tasks, one home each, and their registry.

A task package holds what the simulator's scripted agents, the labelers and the
learners must agree on: the team Dec-MDP (local states, actions, dynamics, the
expert), the named regions of the work cell, the protocol both agents follow, and its
`TaskSpec` (`hrcdata.tasks.spec`), the data the pipeline's stages receive.

- `sorting`: human-robot onion sorting on a conveyor (thesis 6.2.2).
- `assembly`: human-robot table assembly as an open team, the human called in for the
  screwings (thesis 7.3.2; the oDec-MDP of 7.2.1).

`task_spec(name)` imports the task's spec module only when asked.
"""

from __future__ import annotations

import importlib

from hrcdata.errors import BadInputError

# name -> "module:attribute" of its TaskSpec
TASKS: dict[str, str] = {
    "sorting": "hrcdata.tasks.sorting.spec:SORTING",
    "assembly": "hrcdata.tasks.assembly.spec:ASSEMBLY",
}


def task_spec(name: str):
    """The registered task `name`'s TaskSpec; one line naming the choices otherwise."""
    if name not in TASKS:
        raise BadInputError(f"unknown task {name!r}; registered: {', '.join(TASKS)}")
    module, attr = TASKS[name].split(":")
    return getattr(importlib.import_module(module), attr)
