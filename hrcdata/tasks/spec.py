"""What the pipeline knows of a task, as data: one `TaskSpec` per task.

A stage of the pipeline (detectors, perception, labelers, the decoder, datasets)
receives a `TaskSpec` instead of importing a task's module: the agents, the local state
factors and actions of the task's MDP, the object classes its detectors label, the
named regions and the parameters a rig gives it (`RigSpec.task_parameters`, checked by
`parameters`), the step grammar and the protocol, and the rig a recording without one
is read with (`default_rig`). The learners' domains (`hrcdata.irl.domains`) build the
task's MDP from its own module.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable, Mapping


@dataclass(frozen=True)
class TaskSpec:
    name: str
    summary: str
    domain: str                                     # the dataset domain its extracted datasets are in
    agents: tuple[str, ...]
    state_factors: tuple[tuple[str, tuple[str, ...]], ...]   # (name, value names), first factor fastest
    actions: tuple[str, ...]
    object_labels: tuple[str, ...]                  # the classes its detectors label, in index order
    regions: Mapping[str, Any]                      # agent -> its named regions (the task's own type)
    parameters: type                                # a frozen dataclass: the rig's task_parameters
    default_rig: Path                               # the rig YAML a recording without one is read with
    decode_state: Callable[[int], Any]              # flat local state index -> the task's local state
    grammar: Any = None                             # the step grammar (which action may follow which)
    protocol: Any = None                            # the rules both agents follow (a module)

    @property
    def n_states(self) -> int:
        n = 1
        for _, values in self.state_factors:
            n *= len(values)
        return n

    def check_parameters(self, values: Mapping[str, Any], agents: Mapping[str, Any] | None = None) -> dict:
        """A rig's task_parameters, checked into `parameters` (its defaults filling what
        is not given) and returned as a plain mapping; ValueError names the bad field."""
        known = [f.name for f in fields(self.parameters)]
        for key in values:
            if key not in known:
                raise ValueError(f"{key}: unknown parameter of the {self.name} task; parameters: {', '.join(known)}")
        params = self.parameters(**values)
        check = getattr(params, "check_agents", None)
        if check is not None and agents is not None:
            check(tuple(agents))
        return {f: getattr(params, f) for f in known}

    def parameters_of(self, rig) -> Any:
        """The task's parameters object of a rig (`RigSpec`)."""
        return self.parameters(**rig.task_parameters)
