"""`hrcdata record info FILE...`: check that recordings read, and summarise each."""

from __future__ import annotations

import click

from hrcdata.errors import EXIT_PARTIAL_FAILURE

@click.command("info")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
def info(files):
    """Check that recordings read; summarise each.

    Decodes every synchronised frame of each FILE with hrcdata's reader (any ROS 2
    MCAP with RGB-D topics), goes on past bad files and exits 1 if any was bad.
    """
    from hrcdata.errors import HrcdataError
    from hrcdata.recording.reader import Recording

    failed = 0
    for name in files:
        try:
            with Recording(name) as recording:
                count = sum(1 for _ in recording.frames())
                cams = ", ".join(
                    f"{c} {k.width}x{k.height}" for c, k in ((c.camera, recording.intrinsics[c.camera]) for c in recording.cameras)
                )
                click.echo(
                    f"{name}: {count} synchronised frames ({recording.unmatched_frames} unmatched), cameras: {cams}; "
                    f"groundtruth: {', '.join(recording.groundtruth_keys()) or 'none'}"
                )
        except HrcdataError as err:
            failed += 1
            click.echo(f"hrcdata: error: {err}", err=True)
    if failed and len(files) == 1:
        return 2
    return EXIT_PARTIAL_FAILURE if failed else 0
