"""Which rig a recording is read with, and the checks that it fits the recording.

In order: a rig file the user gives (`--rig RIG.yaml`), else the recording's own
`hrcdata.rig` metadata record (every recording of `record sorting` has one), else the task's
default rig, with a note saying so (printed on stderr and kept in the dataset's
provenance). Then the CLI's per-field flags (`--camera`, `--verdict-camera`,
`--workspace`, `--gripper-joints`) override single fields. A rig that names a camera the
recording lacks, or a frame its /tf and /tf_static never give, ends in one line naming
where the rig came from, the field and the choices.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from hrcdata.errors import BadInputError
from hrcdata.rigs.spec import RIG_RECORD, RigSpec, Workspace, load_rig, rig_from_json

WORKSPACE_OF_RIG, NO_WORKSPACE = "rig", "none"


@dataclass(frozen=True)
class RigChoice:
    """How to pick a recording's rig (picklable: batch workers resolve their own).

    rig_file: a rig YAML that wins over the recording's record; task: the task whose
    default rig a recording without either is read with; facing / verdict: agent ->
    camera overrides, as "agent=camera,..." text; workspace: 'rig' (the rig's), 'none'
    (anywhere) or 'FRAME:x0,x1,y0,y1,z0,z1'; gripper_joints: None (the rig's), 'none'
    or 'J1,J2' for the robot's gripper."""

    rig_file: str | None = None
    task: str = "sorting"
    task_given: bool = False   # the user named the task: a rig of another task is refused
    facing: str | None = None
    verdict: str | None = None
    workspace: str = WORKSPACE_OF_RIG
    gripper_joints: str | None = None

    def describe(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


@dataclass(frozen=True)
class ResolvedRig:
    spec: RigSpec
    source: str          # "file:PATH", "recording" or "default:NAME"
    where: str           # how errors name it: the file, the recording's record, the default file
    note: str | None = None

    def provenance(self) -> dict:
        def text(m):
            return ",".join(f"{a}={c}" for a, c in sorted(m.items()))

        return {"rig": self.spec.name, "source": self.source, "facing": text(self.spec.facing()),
                "verdict": text(self.spec.verdict())}


def default_rig(task: str = "sorting") -> RigSpec:
    """The registered task's default rig (its `TaskSpec.default_rig` YAML)."""
    from hrcdata.tasks import task_spec

    return load_rig(task_spec(task).default_rig)


def rig_of_recording(recording) -> RigSpec | None:
    """The recording's own rig (its `hrcdata.rig` metadata record), None without one."""
    record = recording.metadata.get(RIG_RECORD)
    if record is None:
        return None
    if "spec" not in record:
        raise BadInputError(f"{recording.path}: the {RIG_RECORD} metadata record has no 'spec'")
    return rig_from_json(record["spec"], str(recording.path))


def _agent_map(text: str | None, flag: str) -> dict[str, str]:
    if not text:
        return {}
    pairs = [p for p in text.split(",") if p]
    if not all("=" in p for p in pairs):
        raise BadInputError(f"{flag} {text!r}: give AGENT=CAMERA")
    return dict(p.split("=", 1) for p in pairs)


def resolve_rig(recording, choice: RigChoice = RigChoice()) -> ResolvedRig:
    """The rig `recording` (an open `Recording`) is read with (module docstring)."""
    from hrcdata.tasks import TASKS, task_spec

    note = None
    if choice.rig_file:
        spec, source, where = load_rig(choice.rig_file), f"file:{choice.rig_file}", str(choice.rig_file)
    else:
        spec = rig_of_recording(recording)
        source, where = "recording", f"{recording.path} ({RIG_RECORD} record)"
        if spec is None:
            task = task_spec(choice.task)
            spec, where = default_rig(task.name), str(task.default_rig)
            source = f"default:{spec.name}"
            note = (f"{recording.path}: no {RIG_RECORD} record and no --rig: read with the {task.name} task's "
                    f"default rig {spec.name!r} ({task.default_rig.name})")
    if choice.task_given and spec.task != choice.task:
        raise BadInputError(f"{where}: the rig is for the {spec.task!r} task, not {choice.task!r}")
    spec = spec.with_cameras(_agent_map(choice.facing, "--camera"), _agent_map(choice.verdict, "--verdict-camera"))
    if choice.workspace in TASKS:  # a task's name: its default rig's workspace ('sorting', as before rigs)
        spec = replace(spec, workspace=default_rig(choice.workspace).workspace)
    elif choice.workspace != WORKSPACE_OF_RIG:
        spec = replace(spec, workspace=None if choice.workspace == NO_WORKSPACE else Workspace.parse(choice.workspace))
    if choice.gripper_joints is not None:
        robots = [a for a, r in spec.agents.items() if r.hand_frame is not None]
        joints = gripper_joints_from(choice.gripper_joints)
        for agent in robots:
            spec = spec.with_gripper(agent, joints)
    check_cameras(spec, recording, where, strict=choice.rig_file is not None or source == "recording")
    return ResolvedRig(spec, source, where, note)


def gripper_joints_from(text: str) -> tuple[str, ...]:
    """'J1,J2' -> the joints; 'none' -> () (no gripper evidence)."""
    if text.strip().lower() == NO_WORKSPACE:
        return ()
    joints = tuple(j.strip() for j in text.split(",") if j.strip())
    if not joints:
        raise BadInputError(f"gripper joints must be names separated by commas, or none; got {text!r}")
    return joints


def check_cameras(spec: RigSpec, recording, where: str, strict: bool = True) -> None:
    """Every camera the rig gives a role (with `strict`, every camera it names) is one of
    the recording's."""
    have = list(recording.camera_names)
    used = set(spec.facing().values()) | set(spec.verdict().values())
    for camera in sorted(set(spec.cameras) if strict else used):
        if camera not in have:
            raise BadInputError(f"{where}: cameras.{camera}: no camera {camera!r} in the recording {recording.path} "
                                f"(cameras: {', '.join(have)}); name one of them, or --camera AGENT=CAMERA")


def check_frame(frame: str, known: set[str], where: str, field: str) -> None:
    """A frame a rig names is one /tf or /tf_static gives."""
    if frame not in known:
        raise BadInputError(f"{where}: {field} {frame!r}: no /tf or /tf_static transform names this frame "
                            f"(frames: {', '.join(sorted(known))})")
