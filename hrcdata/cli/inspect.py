"""`hrcdata inspect RECORDING|DATASET|TRACKS... [--save FILE.rrd | --spawn]`."""

from __future__ import annotations

from pathlib import Path

import click

from hrcdata.cli.options import overwrite_option, quiet_option, recover_option
from hrcdata.errors import BadInputError


@click.command("inspect")
@click.argument("inputs", nargs=-1, type=click.Path(path_type=Path))
@click.option("--tracks", "tracks", multiple=True, type=click.Path(path_type=Path), metavar="TRACKS.parquet",
              help="Detections and tracks to draw over the recording (repeatable; a folder holding tracks.parquet "
                   "will do).")
@click.option("--dataset", type=click.Path(path_type=Path), metavar="DATASET",
              help="A trajectory dataset whose labelled steps to show beside the ground truth.")
@click.option("--save", type=click.Path(path_type=Path), metavar="FILE.rrd", help="Write an .rrd file.")
@click.option("--spawn", is_flag=True, help="Stream to a new rerun viewer (needs a display).")
@overwrite_option("an existing --save file")
@click.option("--every", type=int, default=1, show_default=True, metavar="K", help="Log every K-th synchronised frame.")
@click.option("--max-frames", type=int, default=None, metavar="N", help="Stop after N logged frames [default: all].")
@click.option("--cloud-points", type=int, default=5000, show_default=True, metavar="N",
              help="Most points of each camera frame's point cloud (0: no clouds).")
@click.option("--jpeg-quality", type=int, default=95, show_default=True, metavar="Q",
              help="Colour images as JPEG of this quality (0: the raw pixels, lossless and larger).")
@click.option("--base-frame", default=None, metavar="FRAME",
              help="The frame of the 3D view [default: the tracks' frame, else the root of /tf, else of /tf_static].")
@click.option("--episode", type=int, default=None, metavar="E",
              help="The dataset episode to show [default: the one recorded in RECORDING; without a recording, all].")
@recover_option
@quiet_option
def inspect(inputs, tracks, dataset, save, spawn, overwrite, every, max_frames, cloud_points, jpeg_quality,
            base_frame, episode, recover, quiet):
    """Show a recording, its tracks and a trajectory dataset in rerun, on one timeline.

    INPUTS: a recording (MCAP file, rosbag2 folder or ROS 1 bag), a dataset folder
    (dataset.json), tracks.parquet files, in any order; tracks need their recording.
    Logged on the recording's stamps: each camera's colour and depth (metres) with its
    pinhole and its pose in the robot base frame, the point clouds in the base frame,
    the robot's /tf frames, the ground-truth onions and each agent's true state and
    action (/groundtruth), the tracks as class-coloured boxes labelled with track id
    and class and as 3D points, and each agent's labelled steps beside the ground
    truth, disagreements as errors and occlusions as warnings, with scalar lanes
    "seen == true" per state factor and for the action. A dataset without a recording
    goes on its stamps, or on a step sequence when its steps come from no recording.

    --save writes FILE.rrd (refused if it exists, unless --overwrite; written under a
    temporary name and renamed when complete). An .rrd opens only in a viewer of the
    same or the next minor version of the SDK that wrote it: this one is rerun-sdk
    0.41, so `rerun FILE.rrd` with rerun 0.41 or 0.42. --spawn starts a viewer and
    streams to it; it needs a display. Recordings also open directly in rerun
    (`rerun FILE.mcap`) and Foxglove, without the boxes, clouds and labels.
    """
    from hrcdata.datasets.inspection import FrameOptions, Inspection, classify_inputs
    from hrcdata.datasets.inspection.rrd import RRD_VIEWERS, check_display
    from hrcdata.outputs import check_output, claim_output

    if save is None and not spawn:
        raise BadInputError("say where to show it: --save FILE.rrd writes a file, --spawn opens a viewer")
    if save is not None and save.suffix != ".rrd":
        raise BadInputError(f"--save {save}: rerun files end in .rrd; name one that does")
    if spawn:
        check_display()
    options = FrameOptions(every=every, max_frames=max_frames, cloud_points=cloud_points, jpeg_quality=jpeg_quality)
    picked = classify_inputs(inputs, tracks=tracks, dataset=dataset)
    if episode is not None and picked.dataset is None:
        raise BadInputError("--episode picks an episode of a dataset: pass the dataset too")
    if base_frame is not None and picked.recording is None:
        raise BadInputError("--base-frame names a frame of the recording's /tf: pass the recording too")
    rule = dict(kind="file", inputs=picked.paths, overwrite=overwrite, flag="--save")
    if save is not None:
        check_output(save, **rule)  # before any reading; checked again under the lock
    with Inspection.open(picked, options, base_frame=base_frame, episode=episode, recover=recover) as inspection:
        if save is None:
            summary = _log(inspection, None, spawn, quiet)
        else:
            with claim_output(save, **rule) as out:
                summary = _log(inspection, out, spawn, quiet)
        dropped = list(dict.fromkeys(inspection.recording.dropped)) if inspection.recording is not None else []
    for line in dropped:
        click.echo(f"hrcdata: recovered: {line}", err=True)
    for note in summary.notes:
        click.echo(f"hrcdata: note: {note}", err=True)
    where = f"wrote {save} ({save.stat().st_size / 1e6:.1f} MB)" if save is not None else "streamed to the viewer"
    click.echo(f"{where}: {summary.line()}")
    if save is not None:
        click.echo(f"open it with `rerun {save}` ({RRD_VIEWERS})")
    return 0


def _log(inspection, save, spawn, quiet):
    from hrcdata.datasets.inspection import log_inspection

    total = inspection.expected_frames()
    if quiet or total is None:
        return log_inspection(inspection, save=save, spawn=spawn)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn("inspect"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("frames", total=total)
        return log_inspection(inspection, save=save, spawn=spawn, on_frame=lambda n: bar.update(task, completed=n))
