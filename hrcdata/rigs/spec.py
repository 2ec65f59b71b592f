"""The rig as data: what the pipeline must know of the cameras and robot that made a
recording, and nothing of the simulator (docs/rig.md).

A `RigSpec` says which agent each camera faces and whose blemish verdict it gives, the
frames (the robot base the datasets are in, the world frame the task's regions are
given in), each agent's hand (a /tf frame, or the detector class that finds it) and
gripper joints, the workspace objects can be in, and the task's parameters (the
sorting task: the belt speed and how long each agent takes from its choice to the
grasp, which the reach window is built from). A YAML file (`load_rig`) or the JSON the
simulated cells write into every recording (`rig_from_json`, the MCAP metadata record
`hrcdata.rig`) gives one; both are checked into these frozen dataclasses, and a field
the schema does not know is refused in one line naming the file, the field and the
choices.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.geometry import transform_points

# The MCAP metadata record a recording's rig travels in (keys: "task", "spec").
RIG_RECORD = "hrcdata.rig"
# The MCAP metadata record the markers on a task's objects travel in (key "layout": the
# JSON of a tag layout, `hrcdata.perception.tag_layout.TagLayout`; the assembly cell's parts).
TAGS_RECORD = "hrcdata.tags"
# The MCAP metadata record of a recording of a typed team (the sorting-typed domain): its
# domain, type names, signals and where the human shows its gestures ("gesture_region": JSON
# {"frame", "centre", "radius_m"}); written by the typed sorting cell, read by extract --typed.
TYPED_RECORD = "hrcdata.typed"


@dataclass(frozen=True)
class Workspace:
    """Where objects can be: a box `lo`..`hi` (metres) in `frame`, any frame /tf_static
    places (the world, the robot base). A detection localised outside it (a passer-by's
    hand between a camera and the cell, a shirt across the room) is dropped before
    tracking; one without depth is kept (nothing says where it is)."""

    frame: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self):
        object.__setattr__(self, "lo", tuple(float(x) for x in self.lo))
        object.__setattr__(self, "hi", tuple(float(x) for x in self.hi))
        if len(self.lo) != 3 or len(self.hi) != 3 or not all(a < b for a, b in zip(self.lo, self.hi)):
            raise ValueError(f"a workspace needs lo < hi on x, y and z, got {self.lo} .. {self.hi}")

    @classmethod
    def parse(cls, text: str) -> "Workspace":
        """'FRAME:x0,x1,y0,y1,z0,z1' (metres)."""
        frame, sep, numbers = text.rpartition(":")
        try:
            v = [float(x) for x in numbers.split(",")]
        except ValueError:
            v = []
        if not sep or not frame or len(v) != 6:
            raise BadInputError(f"--workspace {text!r}: give FRAME:x0,x1,y0,y1,z0,z1 in metres (or 'rig', 'none')")
        try:
            return cls(frame, (v[0], v[2], v[4]), (v[1], v[3], v[5]))
        except ValueError as err:
            raise BadInputError(f"--workspace {text!r}: {err}") from None

    @property
    def box(self) -> tuple[float, ...]:
        """x0, x1, y0, y1, z0, z1: the YAML's and the option's order."""
        return (self.lo[0], self.hi[0], self.lo[1], self.hi[1], self.lo[2], self.hi[2])

    def inside(self, points_base: np.ndarray, T_frame_base: np.ndarray) -> np.ndarray:
        """[n] False for points (base frame) that lie outside; NaN points are inside."""
        p = transform_points(T_frame_base, np.asarray(points_base, float).reshape(-1, 3))
        with np.errstate(invalid="ignore"):
            out = ((p < np.asarray(self.lo)) | (p > np.asarray(self.hi))).any(axis=1)
        return ~(out & np.isfinite(p).all(axis=1))


@dataclass(frozen=True)
class CameraRole:
    """What one camera is for: the agent it faces (its hands and the objects in front
    of it), and the agents whose verdict on an object is what this camera sees of it
    (the camera on the agent's own side: a blemish shows from some sides only)."""

    faces: str | None = None
    verdict_for: tuple[str, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "verdict_for", tuple(self.verdict_for))


@dataclass(frozen=True)
class AgentRig:
    """How the pipeline finds one agent: its hand as a /tf frame (a robot) or as a
    detector class (a human's glove), and its gripper's finger joints on /joint_states
    (prismatic, their positions summed to the opening; empty: no gripper evidence)."""

    hand_frame: str | None = None
    hand_label: str | None = None
    gripper_joints: tuple[str, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "gripper_joints", tuple(self.gripper_joints))
        if (self.hand_frame is None) == (self.hand_label is None):
            raise ValueError("give the hand as exactly one of hand_frame (a /tf frame) or hand_label (a detector class)")


@dataclass(frozen=True)
class RigSpec:
    """One rig (module docstring). `base_frame` None: the root of the recording's /tf
    tree; `task_parameters` are checked by the task (`TaskSpec.parameters`)."""

    name: str
    task: str
    cameras: Mapping[str, CameraRole]
    agents: Mapping[str, AgentRig]
    base_frame: str | None = None
    world_frame: str = "world"
    workspace: Workspace | None = None
    task_parameters: Mapping[str, Any] = field(default_factory=dict)
    origin: str = field(default="", compare=False)   # where it was read from (errors name it)

    def __post_init__(self):
        object.__setattr__(self, "cameras", dict(self.cameras))
        object.__setattr__(self, "agents", dict(self.agents))
        object.__setattr__(self, "task_parameters", dict(self.task_parameters))
        if not self.cameras:
            raise ValueError("a rig needs at least one camera")
        for camera, role in self.cameras.items():
            for agent in ((role.faces,) if role.faces else ()) + role.verdict_for:
                if agent not in self.agents:
                    raise ValueError(f"camera {camera!r} names agent {agent!r}; agents: {', '.join(self.agents)}")
        for agent in self.agents:
            if sum(role.faces == agent for role in self.cameras.values()) > 1:
                raise ValueError(f"more than one camera faces {agent!r}")
            if sum(agent in role.verdict_for for role in self.cameras.values()) > 1:
                raise ValueError(f"more than one camera gives {agent!r}'s verdict")

    # -- what the stages read
    def facing(self) -> dict[str, str]:
        """agent -> the camera facing it."""
        return {role.faces: camera for camera, role in self.cameras.items() if role.faces}

    def verdict(self) -> dict[str, str]:
        """agent -> the camera that gives its verdicts (the facing camera where none does)."""
        own = {agent: camera for camera, role in self.cameras.items() for agent in role.verdict_for}
        return {**self.facing(), **own}

    def hand_frame(self, agent: str) -> str | None:
        return self.agents[agent].hand_frame if agent in self.agents else None

    def gripper_joints(self, agent: str) -> tuple[str, ...]:
        return self.agents[agent].gripper_joints if agent in self.agents else ()

    # -- overrides (the CLI's per-field flags)
    def with_cameras(self, facing: Mapping[str, str] | None = None, verdict: Mapping[str, str] | None = None
                     ) -> "RigSpec":
        """The rig with agent -> camera maps replacing the cameras' roles for those agents
        (`--camera`, `--verdict-camera`). Cameras named for facing mean another camera
        layout: every agent's verdict is then its facing camera's unless `verdict` says."""
        facing, verdict = dict(facing or {}), dict(verdict or {})
        for agent in {*facing, *verdict}:
            if agent not in self.agents:
                raise BadInputError(f"rig {self.name!r}: no agent {agent!r} (agents: {', '.join(self.agents)})")
        if facing:
            facing = {**self.facing(), **facing}
            verdict = {**facing, **verdict}
        roles = {c: CameraRole(r.faces if r.faces not in facing else None,
                               tuple(a for a in r.verdict_for if a not in verdict)) for c, r in self.cameras.items()}
        for agent, camera in facing.items():
            roles[camera] = replace(roles.get(camera, CameraRole()), faces=agent)
        for agent, camera in verdict.items():
            role = roles.get(camera, CameraRole())
            roles[camera] = replace(role, verdict_for=role.verdict_for + (agent,))
        return replace(self, cameras=roles)

    def with_gripper(self, agent: str, joints: tuple[str, ...]) -> "RigSpec":
        if agent not in self.agents:
            raise BadInputError(f"rig {self.name!r}: no agent {agent!r} with a gripper (agents: {', '.join(self.agents)})")
        return replace(self, agents={**self.agents, agent: replace(self.agents[agent], gripper_joints=tuple(joints))})

    # -- serialisation
    def to_dict(self) -> dict:
        return {
            "rig": self.name, "task": self.task, "base_frame": self.base_frame, "world_frame": self.world_frame,
            "cameras": {c: _drop_empty({"faces": r.faces, "verdict_for": list(r.verdict_for)})
                        for c, r in self.cameras.items()},
            "agents": {a: _drop_empty({"hand_frame": r.hand_frame, "hand_label": r.hand_label,
                                       "gripper_joints": list(r.gripper_joints)}) for a, r in self.agents.items()},
            "workspace": None if self.workspace is None else {"frame": self.workspace.frame,
                                                              "box": list(self.workspace.box)},
            "task_parameters": dict(self.task_parameters),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def metadata_record(self) -> dict[str, str]:
        """The MCAP metadata record `hrcdata.rig` of a recording made with this rig."""
        return {"task": self.task, "spec": self.to_json()}


def _drop_empty(d: dict) -> dict:
    return {k: v for k, v in d.items() if v not in (None, [], ())}


# ----------------------------------------------------------------------------- parsing
_TOP = ("rig", "task", "base_frame", "world_frame", "cameras", "agents", "workspace", "task_parameters")
_CAMERA = tuple(f.name for f in fields(CameraRole))
_AGENT = tuple(f.name for f in fields(AgentRig))
_WORKSPACE = ("frame", "box")


class _Reader:
    """Checks one rig document, every problem one line naming where and the choices."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, path: str, what: str) -> BadInputError:
        return BadInputError(f"{self.where}: {path}: {what}")

    def mapping(self, value, path: str, allowed: tuple[str, ...] | None = None) -> dict:
        if not isinstance(value, dict):
            raise self.fail(path, f"must be a mapping, got {type(value).__name__}")
        if allowed is not None:
            for key in value:
                if key not in allowed:
                    raise self.fail(f"{path}.{key}" if path else str(key),
                                    f"unknown field; fields: {', '.join(allowed)}")
        return value

    def string(self, value, path: str, optional: bool = False) -> str | None:
        if value is None and optional:
            return None
        if not isinstance(value, str) or not value:
            raise self.fail(path, f"must be a non-empty string, got {value!r}")
        return value

    def strings(self, value, path: str) -> tuple[str, ...]:
        if value is None:
            return ()
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list):
            raise self.fail(path, f"must be a list of names, got {value!r}")
        return tuple(self.string(v, f"{path}[{i}]") for i, v in enumerate(value))


def rig_from_dict(data, where: str) -> RigSpec:
    """A rig document (the YAML's or the metadata record's mapping) -> a RigSpec; the
    task must be registered and its parameters valid for it (`TaskSpec.check_parameters`)."""
    from hrcdata.tasks import TASKS, task_spec

    r = _Reader(where)
    data = r.mapping(data, "", _TOP)
    for required in ("rig", "task", "cameras", "agents"):
        if required not in data:
            raise r.fail(required, "missing (a rig names itself, its task, its cameras and its agents)")
    task = r.string(data["task"], "task")
    if task not in TASKS:
        raise r.fail("task", f"unknown task {task!r}; registered: {', '.join(TASKS)}")
    spec = task_spec(task)
    agents = {}
    for name, entry in r.mapping(data["agents"], "agents").items():
        if name not in spec.agents:
            raise r.fail(f"agents.{name}", f"the {task} task has no agent {name!r}; agents: {', '.join(spec.agents)}")
        e = r.mapping(entry or {}, f"agents.{name}", _AGENT)
        try:
            agents[name] = AgentRig(r.string(e.get("hand_frame"), f"agents.{name}.hand_frame", optional=True),
                                    r.string(e.get("hand_label"), f"agents.{name}.hand_label", optional=True),
                                    r.strings(e.get("gripper_joints"), f"agents.{name}.gripper_joints"))
        except ValueError as err:
            raise r.fail(f"agents.{name}", str(err)) from None
    cameras = {}
    for name, entry in r.mapping(data["cameras"], "cameras").items():
        e = r.mapping(entry or {}, f"cameras.{name}", _CAMERA)
        faces = r.string(e.get("faces"), f"cameras.{name}.faces", optional=True)
        verdict_for = r.strings(e.get("verdict_for"), f"cameras.{name}.verdict_for")
        for agent in ((faces,) if faces else ()) + verdict_for:
            if agent not in agents:
                raise r.fail(f"cameras.{name}", f"names agent {agent!r}; agents: {', '.join(agents)}")
        cameras[str(name)] = CameraRole(faces, verdict_for)
    workspace = None
    if data.get("workspace") is not None:
        w = r.mapping(data["workspace"], "workspace", _WORKSPACE)
        box = w.get("box")
        if not isinstance(box, list) or len(box) != 6 or not all(isinstance(v, (int, float)) for v in box):
            raise r.fail("workspace.box", f"must be [x0, x1, y0, y1, z0, z1] in metres, got {box!r}")
        try:
            workspace = Workspace(r.string(w.get("frame"), "workspace.frame"), box[0::2], box[1::2])
        except ValueError as err:
            raise r.fail("workspace.box", str(err)) from None
    parameters = r.mapping(data.get("task_parameters") or {}, "task_parameters")
    try:
        parameters = spec.check_parameters(parameters, agents)
    except ValueError as err:
        raise r.fail("task_parameters", str(err)) from None
    try:
        return RigSpec(name=r.string(data["rig"], "rig"), task=task, cameras=cameras, agents=agents,
                       base_frame=r.string(data.get("base_frame"), "base_frame", optional=True),
                       world_frame=r.string(data.get("world_frame", "world"), "world_frame"),
                       workspace=workspace, task_parameters=parameters, origin=where)
    except ValueError as err:
        raise r.fail("cameras", str(err)) from None


def load_rig(path: str | Path) -> RigSpec:
    """A rig YAML file (docs/rig.md) -> RigSpec; one line naming the file for a bad one."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise BadInputError(f"{path}: cannot read the rig file ({err.strerror or err}); check the path") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise BadInputError(f"{path}: not a YAML rig file ({' '.join(str(err).split())})") from None
    return rig_from_dict(data, str(path))


def rig_from_json(text: str, where: str) -> RigSpec:
    try:
        data = json.loads(text)
    except ValueError as err:
        raise BadInputError(f"{where}: the {RIG_RECORD} record is not JSON ({err})") from None
    return rig_from_dict(data, f"{where} ({RIG_RECORD} record)")
