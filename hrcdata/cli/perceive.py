"""`hrcdata perceive RECORDING... --out DIR`: detections, tracks and 3D positions.

Writes one folder for the whole batch: `DIR/tracks.parquet`, the tracks table of
DESIGN.md ("Perception outputs") of every recording, with a first column
`recording` (the path as given) so one file serves a batch (select a recording's rows
by it; `hrcdata inspect REC --tracks DIR` reads the file of a one-recording run), and
`DIR/perceive.json`: the recordings with their sha256 and row counts, the detector,
the calibration and the recordings that failed. `hrcdata.perception`
documents the pipeline and the columns.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from hrcdata.cli.extract import Progress, recordings_in
from hrcdata.cli.options import (blemish_choice, blemish_options, detector_choice, detector_options, jobs_option,
                                 overwrite_option, quiet_option, recover_option, resolve_jobs_for_cli, rig_choice,
                                 rig_options)
from hrcdata.errors import EXIT_PARTIAL_FAILURE, BadInputError

TRACKS_FILE = "tracks.parquet"
MANIFEST_FILE = "perceive.json"


def _cameras(value: str | None) -> tuple[str, ...] | None:
    if value is None:
        return None
    names = tuple(c.strip() for c in value.split(",") if c.strip())
    if not names:
        raise BadInputError("--cameras needs camera names separated by commas (e.g. cam_robot,cam_human)")
    return names


@click.command("perceive")
@click.argument("recordings", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help=f"The folder to write ({TRACKS_FILE} and {MANIFEST_FILE}).")
@overwrite_option("an existing folder")
@click.option("--calibration", type=click.Path(path_type=Path), default=None,
              help="Calibration YAML (hrcdata calibrate) for the camera poses [default: /tf_static].")
@detector_options
@blemish_options
@click.option("--cameras", default=None, metavar="A,B", help="Only these cameras [default: all].")
@rig_options
@recover_option
@jobs_option
@quiet_option
def perceive(recordings, out, overwrite, calibration, detector, detector_weights, classical, blemish_weights, no_blemish,
             cameras, rig_file, task, workspace, recover, jobs, quiet):
    """Detect, track and localise the objects RECORDINGS (files, rosbag2 folders,
    folders of recordings) show: one row per tracked detection per camera frame, its
    box, its track's class and its 3D position in the robot base frame (NaN where the
    depth cannot say).

    A bad recording is reported and skipped (exit 1 at the end); the folder is written
    atomically. Next: `hrcdata inspect RECORDING --tracks DIR`.
    """
    from hrcdata import __version__
    from hrcdata.extraction import sha256_file
    from hrcdata.fileio import write_dir_atomically
    from hrcdata.perception.batch import PerceiveJob, frames_in, perceive_job
    from hrcdata.rigs.resolve import NO_WORKSPACE
    from hrcdata.outputs import claim_output
    from hrcdata.parallel import WorkerDied, run_pool

    kind = detector_choice(detector, detector_weights, classical)
    blemish = blemish_choice(no_blemish, blemish_weights)
    if calibration is not None:  # a bad calibration stops the batch before any work
        from hrcdata.calibration.files import read_calibration
        read_calibration(calibration)
    rig = rig_choice(rig_file, task, workspace)
    paths = recordings_in(recordings)
    chosen = _cameras(cameras)
    jobs = resolve_jobs_for_cli(jobs, len(paths))
    items = [PerceiveJob(str(p), kind, None if detector_weights is None else str(detector_weights),
                         None if calibration is None else str(calibration), chosen, blemish, rig, recover) for p in paths]
    inputs = [*paths, *(p for p in (calibration, detector_weights, blemish_weights, rig_file) if p is not None)]
    with claim_output(out, kind="dir", inputs=inputs, overwrite=overwrite) as target:
        results: dict[str, object] = {}

        def keep(job, result):
            results[job.path] = f"{job.path}: {result.error}" if isinstance(result, WorkerDied) else result

        with Progress(sum(frames_in(p) for p in paths), quiet, what="perceiving", unit="frames") as bar:
            run_pool(perceive_job, items, jobs, on_result=keep, on_progress=bar.advance)
        failures = [(job.path, results[job.path]) for job in items if isinstance(results[job.path], str)]
        done = [job for job in items if not isinstance(results[job.path], str)]
        for note in dict.fromkeys(results[job.path][1] for job in done if results[job.path][1]):
            click.echo(f"hrcdata: note: {note}", err=True)
        for job in done:
            for line in results[job.path][3]:
                click.echo(f"hrcdata: recovered: {line}", err=True)
        for _, error in failures:
            click.echo(f"hrcdata: error: {error}", err=True)
        tables = [results[job.path][0] for job in done]
        if not tables:
            raise BadInputError(f"no recording could be perceived ({len(failures)} failed); nothing written")
        import pandas as pd

        tracks = pd.concat(tables, ignore_index=True)
        manifest = {"generator": "hrcdata perceive", "package_version": __version__, "detector": kind,
                    "detector_weights": None if detector_weights is None else str(detector_weights),
                    "blemish_classifier": blemish if blemish is not True else "shipped",
                    "calibration": None if calibration is None else str(calibration),
                    "cameras": list(chosen) if chosen else None,
                    "workspace": workspace, "rig_choice": rig.describe(),
                    "recordings": [{"path": job.path, "sha256": sha256_file(Path(job.path)),
                                    "rows": int((tracks["recording"] == job.path).sum()),
                                    "rig": results[job.path][2],
                                    **({"dropped": results[job.path][3]} if results[job.path][3] else {})} for job in done],
                    "failed": [{"path": p, "error": e} for p, e in failures]}

        def write(folder: Path) -> None:
            tracks.to_parquet(folder / TRACKS_FILE, index=False)
            (folder / MANIFEST_FILE).write_text(json.dumps(manifest, indent=1) + "\n")

        write_dir_atomically(target, write)
    click.echo(f"wrote {out / TRACKS_FILE}: {len(tracks)} detections of {tracks.groupby(['recording', 'camera', 'track_id']).ngroups} "
               f"tracks in {len(tables)} recordings; next: `hrcdata inspect {paths[0]} --tracks {out}`")
    if workspace != NO_WORKSPACE and not len(tracks):
        named = "the rig's workspace" if workspace == "rig" else f"--workspace {workspace}"
        click.echo(f"hrcdata: warning: nothing was tracked inside {named}: check its frame and "
                   "bounds (x, y, z in that frame's axes)", err=True)
    if failures:
        click.echo(f"hrcdata: {len(failures)} of {len(paths)} recordings failed", err=True)
        return EXIT_PARTIAL_FAILURE
    return 0
