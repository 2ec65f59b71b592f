"""`hrcdata extract RECORDING... --out DATASET`: recordings in, a trajectory dataset out.

Perception (detection, tracking, depth-ROI localisation into the robot base frame),
labelling (the SA-Net-style network or the rules) and the step rule of
`hrcdata.labelers.steps`, per recording in parallel (`--jobs`, `--executor dask`);
`hrcdata.extraction` documents every stage.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import click

from hrcdata.cli.options import (agent_cameras, blemish_choice, blemish_options, build_config, detector_choice,
                                 detector_options, executor_options, jobs_option, knob_options, make_executor,
                                 overwrite_option, quiet_option, recover_option, resolve_jobs_for_cli, rig_choice,
                                 rig_options)
from hrcdata.extraction import ExtractConfig
from hrcdata.errors import EXIT_PARTIAL_FAILURE, BadInputError


def recordings_in(paths) -> list[Path]:
    """The recordings named: files, rosbag2 folders, or folders of recordings (their
    .mcap and .bag files, in name order)."""
    out = []
    for given in paths:
        p = Path(given)
        if p.is_dir() and not (p / "metadata.yaml").exists():
            found = sorted([*p.glob("*.mcap"), *p.glob("*.bag")])
            if not found:
                raise BadInputError(f"{p}: a folder without recordings (.mcap, .bag or a rosbag2 metadata.yaml)")
            out.extend(found)
        else:
            out.append(p)
    return out


@click.command("extract")
@click.argument("recordings", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="The dataset folder to write.")
@overwrite_option("an existing dataset")
@click.option("--resume", is_flag=True,
              help="Skip recordings already extracted with the same settings (by content hash; kept in "
                   ".<OUT>.parts beside OUT until the dataset is written).")
@click.option("--calibration", type=click.Path(path_type=Path), default=None,
              help="Calibration YAML (hrcdata calibrate) for the camera poses [default: /tf_static].")
@detector_options
@blemish_options
@click.option("--labeler-weights", type=click.Path(path_type=Path), default=None,
              help="SA-Net labeler weights [default: the shipped ones].")
@rig_options
@click.option("--camera", "cameras", multiple=True, metavar="AGENT=CAMERA",
              help="The camera facing an agent (robot or human): its hand, its onions and the SA-Net "
                   "labeler's frames; repeat per agent [default: the rig's; the sorting cell's are "
                   "robot=cam_human, human=cam_robot].")
@click.option("--verdict-camera", "verdict_cameras", multiple=True, metavar="AGENT=CAMERA",
              help="The camera on an agent's own side, whose view of an onion is the agent's blemish verdict; "
                   "repeat per agent [default: the rig's; the sorting cell's are robot=cam_robot, "
                   "human=cam_human; with --camera, the facing camera of that agent].")
@click.option("--gripper-joints", "gripper_joints", default=None, metavar="J1,J2|none",
              help="The robot's gripper joints on /joint_states, whose opening tells the labelers when it "
                   "holds an onion; 'none' ignores the gripper [default: the rig's; the sorting cell's are "
                   "panda_finger_joint1,panda_finger_joint2; a recording without them gets no gripper evidence].")
@click.option("--typed", is_flag=True,
              help="Also label the typed team (recordings of `record sorting --typed`): the human's thumbs gestures "
                   "from the glove in the camera facing it, the robot's mode from its joint speeds, into a "
                   "sorting-typed dataset (format 3, type and gesture columns).")
@click.option("--typed-labeler", "typed_labeler", type=click.Choice(["nets", "rules"]), default="nets",
              show_default=True,
              help="With --typed: how the gestures' and signals' frames are classified: the learned classifiers "
                   "(`hrcdata labeler train-typed`) or the thumb-shape and wrist-turn rules, which need no training.")
@click.option("--typed-weights", "typed_weights", type=click.Path(path_type=Path), default=None,
              help="With --typed: the typed labeler's weights (`hrcdata labeler train-typed`) [default: the shipped "
                   "ones, trained on the typed sorting cell].")
@knob_options(ExtractConfig, [f.name for f in fields(ExtractConfig)])
@recover_option
@jobs_option
@executor_options
@quiet_option
def extract(recordings, out, overwrite, resume, calibration, detector, detector_weights, classical, blemish_weights,
            no_blemish, labeler_weights, rig_file, task, workspace, cameras, verdict_cameras, gripper_joints, typed,
            typed_labeler, typed_weights, recover, jobs, executor, scheduler, quiet, **values):
    """Turn RECORDINGS (files, rosbag2 folders, folders of recordings) into a
    trajectory DATASET of their task (sorting-team; assembly-open for the assembly
    cell's, with the team id and absent rows): one row per decision of each agent,
    occluded steps marked, ground truth alongside where the recordings have it.

    A bad recording is reported and skipped (exit 1 at the end); the dataset is written
    atomically. Next: `hrcdata obs-model DATASET`, `hrcdata info DATASET`,
    `hrcdata train mmap-birl DATASET --agent human --out MODEL`.
    """
    from hrcdata import __version__
    from hrcdata.extraction import Pipeline, PipelineOptions, extract_batch, to_dataset
    from hrcdata.outputs import claim_output

    config = build_config(ExtractConfig, values)
    paths = recordings_in(recordings)
    jobs = resolve_jobs_for_cli(jobs, len(paths))
    runner = make_executor(executor, scheduler)
    kind = detector_choice(detector, detector_weights, classical)
    blemish = blemish_choice(no_blemish, blemish_weights)
    options = PipelineOptions(kind, *(None if p is None else str(p) for p in (detector_weights, calibration,
                                                                              labeler_weights)), blemish, recover,
                              typed_weights=None if typed_weights is None else str(typed_weights))
    rig = rig_choice(rig_file, task, workspace, agent_cameras(cameras, "--camera"),
                     agent_cameras(verdict_cameras, "--verdict-camera"), gripper_joints)
    if typed:
        from hrcdata.extraction.typed import check_typed
        check_typed(paths)
        if typed_labeler == "nets":
            from hrcdata.labelers.sorting.typed_nets import load_typed_nets
            load_typed_nets(typed_weights)  # unusable weights: one line before any recording is read
        elif typed_weights is not None:
            raise BadInputError("--typed-weights are the learned classifiers' (--typed-labeler nets); the rules "
                                "read none")
    elif typed_weights is not None or typed_labeler != "nets":
        raise BadInputError("--typed-labeler and --typed-weights label the typed team: give --typed too")
    pipeline = Pipeline(perception="detector", labeler=config.labeler, config=config, options=options, rig=rig,
                        typed=typed, typed_labeler=typed_labeler)
    inputs = [*paths, *(p for p in (calibration, detector_weights, labeler_weights, blemish_weights, rig_file,
                                    typed_weights) if p is not None)]
    with claim_output(out, kind="dir", inputs=inputs, overwrite=overwrite or resume) as target:
        cache = target.parent / f".{target.name}.parts"
        bar = Progress(len(paths), quiet)
        with bar:
            batch = extract_batch(paths, pipeline, jobs=jobs, executor=runner, cache_dir=cache, resume=resume,
                                  on_done=bar.done)
        for note in dict.fromkeys(ep.note for ep in batch.episodes if ep.note):
            click.echo(f"hrcdata: note: {note}", err=True)
        for path, error in batch.failures:
            click.echo(f"hrcdata: error: {error if str(path) in error else f'{path}: {error}'}", err=True)
        if not batch.episodes:
            raise BadInputError(f"no recording could be extracted ({len(batch.failures)} failed); nothing written")
        provenance = {"generator": "hrcdata extract", "package_version": __version__, **pipeline.describe()}
        make_dataset = to_dataset
        if typed:
            from hrcdata.extraction.typed import to_typed_dataset as make_dataset
        dataset = make_dataset(batch.episodes, provenance)
        dataset.write(target)
        import shutil
        shutil.rmtree(cache, ignore_errors=True)  # the dataset holds it all now
    counts = dataset.counts()
    click.echo(f"wrote {out}: {counts['episodes']} episodes, {counts['steps']} steps ({counts['occluded_steps']} "
               f"occluded){f', {batch.reused} reused' if batch.reused else ''}; next: `hrcdata info {out}`, "
               f"`hrcdata obs-model {out}`")
    if batch.failures:
        click.echo(f"hrcdata: {len(batch.failures)} of {len(paths)} recordings failed", err=True)
        return EXIT_PARTIAL_FAILURE
    return 0


class Progress:
    """A rich progress bar on stderr (`what` over `total` `unit`), or nothing with --quiet."""

    def __init__(self, total: int, quiet: bool, what: str = "extracting", unit: str = "recordings"):
        self._bar = None
        if not quiet:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(), TextColumn(unit),
                                 TimeRemainingColumn(), console=Console(stderr=True))
            self._task = self._bar.add_task(what, total=total)

    def advance(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.advance(self._task, n)

    def done(self, path, error) -> None:
        self.advance(1)

    def __enter__(self):
        if self._bar is not None:
            self._bar.start()
        return self

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.stop()
