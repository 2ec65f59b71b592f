"""The assembly task as data (`TaskSpec`): what the pipeline reads of it, and the
parameters a rig gives it.

- Agents `robot`, `human`; local state factors TaskName (11), TaskStatus (7), Collab (3),
  flat index name + 11·(status + 7·collab), 231 states; eight actions (`mdp`'s docstring
  gives their meaning and the choices the thesis leaves open).
- Object labels: the table's tagged parts, each its own class (an AprilTag 36h11 tag
  names the part, not only its kind: the thesis's rig "deployed ... April Tags on the
  assembly components", 7.3.2), then the human's `glove` (the sorting cell's hand
  detector and tracker). The screws carry no tag and are not detected: which are in is
  the screwing's TaskStatus (HalfScrewed, Screwed).
- Regions (`AssemblyRegions`, one per agent): the named places a part or hand can be in,
  which the cell's geometry and the labelers' rules share by name (the cell, not this
  module, says where they are): the stock area the parts start in, each part's goal on
  the base, the screw tray, the completion tag just outside the workspace that signals
  an action's completion (7.3.2), and for the human the waiting area outside the cell it
  stands in until called.
- `AssemblyParameters`: what a rig's arms and the human's walk set (motion timing), the
  rig YAML's `task_parameters`.

The team's oDec-MDP, orders and expert are `hrcdata.tasks.assembly.mdp` (re-exported by
the package); the learners' domain is `hrcdata.irl.domains.assembly_open`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from hrcdata.tasks.assembly import mdp
from hrcdata.tasks.assembly.mdp import ACTIONS, AGENTS, PARTS, STATE_FACTORS, decode_state
from hrcdata.tasks.spec import TaskSpec

OBJECT_LABELS: tuple[str, ...] = (*PARTS, "glove")


@dataclass(frozen=True)
class AssemblyRegions:
    """One agent's named places (module docstring): names only; the cell gives their poses."""

    agent: str
    stock: str = "stock"                 # where the supports and legs start
    goals: tuple[str, ...] = tuple(f"goal_{p}" for p in PARTS[1:])  # each part's place on the base
    screw_tray: str = "screw_tray"
    completion_tag: str = "completion_tag"  # touched to signal an action done (7.3.2)
    outside: str | None = None           # where the agent waits while out of the team

    @property
    def names(self) -> tuple[str, ...]:
        return (self.stock, *self.goals, self.screw_tray, self.completion_tag,
                *(() if self.outside is None else (self.outside,)))


REGIONS = {"robot": AssemblyRegions("robot"), "human": AssemblyRegions("human", outside="waiting_area")}


@dataclass(frozen=True)
class AssemblyParameters:
    """A rig's motion timing for the assembly task (seconds): how long one decision's
    motion takes the robot and the human (a pick, a place, a hold or a screw), and how
    long the human takes to walk in once called or out once it leaves. Defaults: the
    simulated cell's pace (its rig, hrcdata/rigs/assembly-cell.yaml, gives its own walk);
    a real rig gives its own (the pilot study's tables took 348-387 s, Fig. 7.7: with
    ~26 decisions, some 13 s a decision at a person's pace)."""

    robot_step_s: float = 2.5
    human_step_s: float = 2.0
    human_walk_s: float = 2.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not 0.0 < float(v) <= 600.0:
                raise ValueError(f"{f.name} must be seconds in (0, 600], got {v!r}")
            object.__setattr__(self, f.name, float(v))


ASSEMBLY = TaskSpec(
    name="assembly",
    summary="human-robot table assembly, the human called in for the screwings (thesis 7.3.2)",
    domain="assembly-open",
    agents=AGENTS,
    state_factors=STATE_FACTORS,
    actions=ACTIONS,
    object_labels=OBJECT_LABELS,
    regions=REGIONS,
    parameters=AssemblyParameters,
    default_rig=Path(__file__).resolve().parents[2] / "rigs" / "assembly-cell.yaml",
    decode_state=decode_state,
    vocabulary=mdp,
)
