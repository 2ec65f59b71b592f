"""`hrcdata record info PATH...`: the `ros2 bag info` of hrcdata, and a full read check.

    hrcdata record info recordings/episode.mcap my_bag/ noetic.bag
    hrcdata record info --json my_bag/ | jq .cameras
"""

from __future__ import annotations

from pathlib import Path

import click

from hrcdata.errors import EXIT_PARTIAL_FAILURE, BadInputError

_RECORDING_SUFFIXES = (".mcap", ".bag", ".mcap.zstd")


def _expand(path: Path) -> list[Path]:
    """A bag (file or rosbag2 directory) as itself; a folder of recordings (what
    `hrcdata record --out` writes) as the recordings in it, sorted."""
    from hrcdata.recording.sources import METADATA_FILE, bag_files_without_metadata

    if not path.is_dir() or (path / METADATA_FILE).is_file() or bag_files_without_metadata(path):
        return [path]
    inside = sorted(
        p for p in path.iterdir()
        if (p.is_file() and p.name.endswith(_RECORDING_SUFFIXES)) or (p.is_dir() and (p / METADATA_FILE).is_file())
    )
    if not inside:
        raise BadInputError(f"{path}: a directory that is no rosbag2 bag (no {METADATA_FILE}) and holds no .mcap or .bag recordings")
    return inside


@click.command("info")
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="One JSON object per recording on stdout (for scripts).")
@click.option("--sync-tolerance-ms", type=float, default=None,
              help="How far colour and depth frames may be apart to be paired [default: half the slowest stream's frame period].")
@click.option("--recover", is_flag=True,
              help="Read what is provably intact of a corrupt MCAP recording and list what was dropped, instead of refusing it.")
def info(paths, as_json, sync_tolerance_ms, recover):
    """Read every message of each recording and describe it.

    PATH is an MCAP file, a rosbag2 directory (metadata.yaml and its split files, any
    compression mode), a ROS 1 .bag file, or a folder of recordings. Reports duration,
    start and end time, size, compression, per-topic message counts and types, the
    cameras (resolution, rate, whether depth was registered on read, the colour-depth
    pairing skew), the synchronised frames and the ground-truth streams. Every image,
    /tf, /tf_static, /joint_states and /groundtruth message is decoded, so a recording
    reported here reads whole. Goes on past bad recordings and exits 1 if any was bad
    (2 if the only one was).
    """
    from hrcdata.errors import HrcdataError
    from hrcdata.recording.info import summarise

    if sync_tolerance_ms is not None and not sync_tolerance_ms >= 0:
        raise BadInputError(f"--sync-tolerance-ms must be >= 0, got {sync_tolerance_ms}")
    tolerance_ns = None if sync_tolerance_ms is None else int(round(sync_tolerance_ms * 1e6))
    recordings, failed, unexpanded = [], 0, 0
    for path in paths:
        try:
            recordings += _expand(path)
        except HrcdataError as err:
            failed, unexpanded = failed + 1, unexpanded + 1
            click.echo(f"hrcdata: error: {err}", err=True)
    for index, path in enumerate(recordings):
        try:
            summary = summarise(path, sync_tolerance_ns=tolerance_ns, recover=recover)
        except HrcdataError as err:
            failed += 1
            click.echo(f"hrcdata: error: {err}", err=True)
            continue
        if as_json:
            click.echo(summary.to_json())
        else:
            click.echo(("\n" if index else "") + summary.render())
    if failed and len(recordings) + unexpanded == 1:
        return 2  # the only recording was bad: an input error, as for any other verb
    return EXIT_PARTIAL_FAILURE if failed else 0
