"""hrcdata.labelers: each agent's state and action, frame by frame and decision by decision.

Generic, for every task:
- `scene`: the scene frames a labeler reads (hands, the objects each agent's camera
  sees, the gripper); `tracked_scene`: those frames from perception's tracks and the
  recording's rig;
- `steps`: frame labels collapsed into one step per decision.

Per task, a labelling package written in the task's vocabulary (`labelers/<task>/`,
found by `task_labelling(name)`): `sorting` (the rules, the grammar decoder, the SA-Net
labeler, the oracle perception, the closed loop's robot senses), `assembly` (the rules on
the parts' tag poses, the robot's hand and gripper and the glove, with its own perception).
"""

from __future__ import annotations

import importlib

# task name -> its labelling package (LABELERS, make_labeler, labeler_weight_files, oracle_perception)
TASK_LABELLING = {"sorting": "hrcdata.labelers.sorting", "assembly": "hrcdata.labelers.assembly"}


def task_labelling(task):
    """The labelling package of a registered task (its TaskSpec or name); one line
    naming the choices otherwise. Its labelers are built with the TaskSpec
    (`make_labeler(name, task, ...)`), in whose vocabulary they are written."""
    from hrcdata.errors import BadInputError

    task = getattr(task, "name", task)
    if task not in TASK_LABELLING:
        raise BadInputError(f"no labelling for the task {task!r}; tasks with labelling: {', '.join(TASK_LABELLING)}")
    return importlib.import_module(TASK_LABELLING[task])
