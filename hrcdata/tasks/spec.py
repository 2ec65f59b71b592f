"""What the pipeline knows of a task, as data: one `TaskSpec` per task.

A stage of the pipeline (detectors, perception, labelers, the decoder, datasets)
receives a `TaskSpec` instead of importing a task's module: the agents, the local state
factors and actions of the task's MDP, the object classes its detectors label, the
named regions and the parameters a rig gives it (`RigSpec.task_parameters`, checked by
`parameters`), the step grammar and the protocol, and the rig a recording without one
is read with (`default_rig`). A task's own labelling (`hrcdata.labelers.<task>`) is
written in the task's vocabulary, which it takes from the spec too (`vocabulary`: the
MDP's state type, factor values and actions; `geometry`: the regions' tests;
`protocol`). The learners' domains (`hrcdata.irl.domains`) build the task's MDP from
its own module.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable, Mapping


@dataclass(frozen=True)
class Grammar:
    """Which decision may follow which: what a decoder of frames into an agent's
    decisions follows (the speech recogniser's grammar), as the task's MDP gives it.

    - `decisions`: every decision an agent can be in, (local state with interaction 0,
      an action valid in it), in a fixed order: how a step model's tables name their rows;
    - `transition(state, action)`: [(next local state, probability)], the MDP's outcomes;
    - `cut_short`: the actions an agent that yields (`yields(state, action)`, in an
      interaction state) may be cut short in: it then decides again in the same state;
    - `observed`: the state factors a frame shows (a step model counts, per decision,
      how often each of their values shows).
    A local state has `index` and `with_interaction(0 | 1)`."""

    decisions: tuple[tuple[Any, int], ...]
    transition: Callable[[Any, int], list]
    cut_short: tuple[int, ...]
    yields: Callable[[Any, int], bool]
    observed: tuple[str, ...]

    def index(self) -> dict[tuple[int, int], int]:
        """(state index, action) -> the decision's row."""
        return {(s.index, a): k for k, (s, a) in enumerate(self.decisions)}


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
    grammar: Grammar | None = None                  # the step grammar (which decision may follow which)
    protocol: Any = None                            # the rules both agents follow (a module)
    vocabulary: Any = None                          # the MDP's state type, factor values and actions (a module)
    geometry: Any = None                            # the regions' tests and dimensions (a module)
    typed: Any = None                               # the typed variant's rules (types, signals, Eq. 8.1), a module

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
