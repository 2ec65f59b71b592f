"""CLI options derived from config dataclasses (`hrcdata.config.knob`), so a setting's
default, range and help are written once, in the config.

    @knob_options(SortingCellConfig, ("width", "height", "belt_speed_m_s"))
    def sorting(**values): config = build_config(SortingCellConfig, values)

Each option defaults to None (= the config's default, shown in --help with its range
and unit); `build_config` drops the Nones, builds the config and turns its range
errors into one line in the CLI's language (`--belt-speed must be in [0, 0.1] m/s`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Sequence

import click

from hrcdata.config import KnobError, cli_flag, describe_default
from hrcdata.errors import BadInputError


def _field(config_cls, name: str) -> dataclasses.Field:
    for f in dataclasses.fields(config_cls):
        if f.name == name:
            return f
    raise KeyError(f"{config_cls.__name__} has no field {name!r}")


def option_help(f: dataclasses.Field) -> str:
    parts = []
    default = describe_default(f)
    if default != "":
        parts.append(f"default: {default}{(' ' + f.metadata['unit']) if f.metadata.get('unit') else ''}")
    if f.metadata.get("range") is not None:
        parts.append(str(f.metadata["range"]))
    if f.metadata.get("choices") is not None:
        parts.append("one of " + ", ".join(map(str, f.metadata["choices"])))
    extra = f" [{'; '.join(parts)}]" if parts else ""
    text = f.metadata.get("help", "")
    return f"{text[:1].upper()}{text[1:]}{extra}".strip()


def knob_option(config_cls, name: str, dest: str | None = None) -> Callable:
    """One click option for the knob `name` of `config_cls` (default None)."""
    f = _field(config_cls, name)
    flag = cli_flag(f)
    dest = dest or name
    if isinstance(f.default, bool):
        negative = "--no-" + flag[2:]
        return click.option(f"{flag}/{negative}", dest, default=None, help=option_help(f))
    choices = f.metadata.get("choices")
    kind: Any = click.Choice([str(c) for c in choices]) if choices else type(f.default) if f.default is not None else str
    return click.option(flag, dest, type=kind, default=None, help=option_help(f))


def knob_options(config_cls, names: Sequence[str]) -> Callable:
    """A decorator adding `knob_option` for each name, in the order given."""
    def decorate(command):
        for name in reversed(tuple(names)):
            command = knob_option(config_cls, name)(command)
        return command
    return decorate


def build_config(config_cls, values: dict, **fixed):
    """config_cls(**fixed, **values without the Nones); range errors become one line."""
    kwargs = {**fixed, **{k: v for k, v in values.items() if v is not None}}
    try:
        return config_cls(**kwargs)
    except KnobError as err:
        raise BadInputError(err.for_cli()) from None


# ----------------------------------------------------------------------------- shared flags
def quiet_option(command):
    """`--quiet`: no progress on stderr (the one progress flag of every verb)."""
    return click.option("--quiet", is_flag=True, help="No progress bars or progress lines on stderr.")(command)


def recover_option(command):
    """`--recover`, as `record info` has it, for the verbs that read recordings."""
    return click.option("--recover", is_flag=True,
                        help="Read what is intact of a corrupt recording: the frames whose images do not decode "
                             "(and what a corrupt MCAP file lost) are dropped and listed on stderr, not refused.")(command)


def overwrite_option(what: str = "an existing --out"):
    return click.option("--overwrite", is_flag=True,
                        help=f"Replace {what} (the new output takes its place only once complete).")


def _recordings_named(ctx, param, value):
    """Files, rosbag2 folders and folders of recordings, as `extract` takes them."""
    from hrcdata.cli.extract import recordings_in
    return tuple(recordings_in(value)) if value else value


def weights_training_options(held_out_help: str):
    """RECORDINGS, `--out` WEIGHTS, `--overwrite` and `--held-out` (repeatable): what every
    command that trains a network's weights on recordings takes (RECORDINGS and --held-out
    may name folders of recordings)."""
    decorators = [
        click.argument("recordings", nargs=-1, required=True, type=click.Path(path_type=Path),
                       callback=_recordings_named),
        click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Weights file to write (.pt)."),
        overwrite_option("an existing weights file"),
        click.option("--held-out", "held_out", multiple=True, type=click.Path(path_type=Path), help=held_out_help,
                     callback=_recordings_named)]

    def wrap(command):
        for decorator in reversed(decorators):
            command = decorator(command)
        return command
    return wrap


def jobs_option(command):
    """`--jobs`: worker processes (hrcdata.parallel.resolve_jobs: default = available cores)."""
    return click.option("--jobs", type=int, default=None,
                        help="Worker processes [default: the available cores; more are clamped to them].")(command)


def resolve_jobs_for_cli(jobs: int | None, items: int | None = None) -> int:
    """The --jobs rule, with its note (if any) on stderr."""
    from hrcdata.parallel import resolve_jobs

    jobs, note = resolve_jobs(jobs, items)
    if note:
        click.echo(f"hrcdata: note: {note}", err=True)
    return jobs


def detector_options(command):
    """`--detector classical|centernet` and `--detector-weights PATH` (the learned
    detector's; they choose it when --detector is not given). The classical detector is
    the default: it measured better on every figure (BENCHMARKS.md, detection and
    perception). `--classical` is kept, hidden, for commands written before."""
    command = click.option("--classical", is_flag=True, hidden=True)(command)
    command = click.option("--detector-weights", type=click.Path(path_type=Path), default=None,
                           help="Weights of the learned detector [default: the shipped ones].")(command)
    return click.option("--detector", "detector", type=click.Choice(["classical", "centernet", "fused"]), default=None,
                        help="Which detector perceives [default: classical; centernet with --detector-weights; "
                             "fused: both, their boxes fused].")(command)


def detector_choice(detector: str | None, detector_weights, classical: bool) -> str:
    """The detector kind from `detector_options`' values (one line of error where they clash)."""
    from hrcdata.detectors.loading import resolve_kind

    if classical:
        if detector == "centernet":
            raise BadInputError("--classical and --detector centernet exclude each other")
        detector = "classical"
    if detector_weights is not None and detector == "classical":
        raise BadInputError("the classical detector takes no --detector-weights (they are the learned detector's)")
    return resolve_kind(detector, detector_weights)


def blemish_options(command):
    """`--blemish-weights PATH` and `--no-blemish`: the blemish classifier on the
    detector's onion boxes (`hrcdata.detectors.blemish`; default the shipped weights)."""
    command = click.option("--no-blemish", is_flag=True,
                           help="Keep the detector's own onion classes (no blemish classifier on the onion "
                                "crops).")(command)
    return click.option("--blemish-weights", type=click.Path(path_type=Path), default=None,
                        help="Blemish classifier weights (hrcdata detector train-blemish) [default: the shipped "
                             "ones].")(command)


def blemish_choice(no_blemish: bool, blemish_weights) -> bool | str:
    """`load_detector`'s blemish argument from the two options; weights given are read
    here, so a bad file stops the command before any work, in one line."""
    if no_blemish and blemish_weights is not None:
        raise BadInputError("--no-blemish and --blemish-weights exclude each other")
    if no_blemish:
        return False
    if blemish_weights is None:
        return True
    from hrcdata.detectors.blemish import load_classifier
    load_classifier(blemish_weights)
    return str(blemish_weights)


def executor_options(command):
    """`--executor process|dask` and `--scheduler ADDRESS` (hrcdata.parallel.Executor)."""
    command = click.option("--scheduler", default=None, metavar="ADDRESS",
                           help="With --executor dask: the scheduler (tcp://host:8786), or 'local' to start a "
                                "LocalCluster of --jobs workers here.")(command)
    return click.option("--executor", type=click.Choice(["process", "dask"]), default="process", show_default=True,
                        help="Run the per-item work in a local process pool, or on a Dask distributed cluster "
                             "(pip install 'hrcdata[dask]').")(command)


def make_executor(kind: str, scheduler: str | None):
    from hrcdata.parallel import Executor
    return Executor(kind, scheduler)


def agent_cameras(values, option: str = "--camera") -> dict[str, str]:
    """AGENT=CAMERA pairs of a repeated option -> {agent: camera}; one clear line for a bad one."""
    from hrcdata.errors import BadInputError
    from hrcdata.tasks.sorting.mdp import AGENTS

    out = {}
    for value in values:
        agent, sep, camera = value.partition("=")
        if not sep or agent not in AGENTS or not camera:
            raise BadInputError(f"{option} takes AGENT=CAMERA with AGENT one of {', '.join(AGENTS)}, got {value!r}")
        out[agent] = camera
    return out


def rig_options(f):
    """--rig, --task and the per-field overrides of the rig (`hrcdata.rigs.RigChoice`)."""
    f = click.option("--workspace", default="rig", metavar="FRAME:x0,x1,y0,y1,z0,z1",
                     help="Where objects can be: a box in metres in a frame /tf_static places (world, the "
                          "robot base), 'rig' (the rig's workspace) or 'none' (anywhere); a detection "
                          "localised outside it is dropped before tracking [default: rig].")(f)
    f = click.option("--task", default=None, metavar="TASK",
                     help="The task whose default rig a recording without an hrcdata.rig record (and no "
                          "--rig) is read with; a recording or rig of another task is refused [default: "
                          "the rig file's task, else sorting].")(f)
    f = click.option("--rig", "rig_file", type=click.Path(path_type=Path), default=None, metavar="RIG.yaml",
                     help="The rig the recordings were made with (docs/rig.md): cameras, frames, gripper, "
                          "workspace, task parameters [default: each recording's own hrcdata.rig record, else "
                          "the task's default rig, with a note].")(f)
    return f


def rig_choice(rig_file, task, workspace, facing: dict | None = None, verdict: dict | None = None,
               gripper_joints: str | None = None):
    """The rig flags as a `RigChoice`, checked now (one line for a bad rig file, task,
    workspace or gripper), so that no worker meets the mistake."""
    from hrcdata.rigs import RigChoice, Workspace, load_rig
    from hrcdata.rigs.resolve import NO_WORKSPACE, WORKSPACE_OF_RIG, gripper_joints_from
    from hrcdata.tasks import TASKS, task_spec

    given = task is not None
    if given:
        task_spec(task)
    if rig_file is not None:
        spec = load_rig(rig_file)
        if given and spec.task != task:
            raise BadInputError(f"{rig_file}: the rig is for the {spec.task!r} task, not --task {task}")
        task = spec.task
    task = task or "sorting"
    if workspace not in (WORKSPACE_OF_RIG, NO_WORKSPACE, *TASKS):
        Workspace.parse(workspace)
    if gripper_joints is not None:
        gripper_joints_from(gripper_joints)

    def text(m):
        return ",".join(f"{a}={c}" for a, c in sorted(m.items())) if m else None

    return RigChoice(rig_file=None if rig_file is None else str(rig_file), task=task, task_given=given,
                     facing=text(facing),
                     verdict=text(verdict), workspace=workspace, gripper_joints=gripper_joints)


