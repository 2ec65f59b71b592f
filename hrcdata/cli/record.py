"""`hrcdata record`: simulate cells into rosbag2-compatible MCAP files, and check files.

    hrcdata record sorting --episodes 4 --seconds 10 --seed 0 --out recordings/
    hrcdata record info recordings/*.mcap

Impossible arguments end with one line on stderr and exit code 2; a batch with
failed episodes (or unreadable files for `info`) writes what it can and exits 1.
"""

from __future__ import annotations


import click

from hrcdata.cli.record_info import info
from hrcdata.errors import EXIT_PARTIAL_FAILURE, BadInputError


@click.group()
def record():
    """Simulate a cell and write rosbag2-compatible MCAP recordings."""


def _sorting_config(depth_noise_at_1m_m=None, **knobs):
    """SortingCellConfig from the CLI knobs (None = the config's default); its own
    range checks become one line for the user."""
    import dataclasses

    from hrcdata.sim.camera import DepthSensorModel
    from hrcdata.sim.sorting_cell import SortingCellConfig

    try:
        if depth_noise_at_1m_m is not None:
            knobs["depth"] = dataclasses.replace(DepthSensorModel(), noise_at_1m_m=depth_noise_at_1m_m)
        return SortingCellConfig(**{k: v for k, v in knobs.items() if v is not None})
    except (TypeError, ValueError) as err:
        raise BadInputError(f"impossible sorting cell settings: {err}") from None


@record.command("sorting")
@click.option("--episodes", type=int, default=1, show_default=True, help="Number of episodes (one MCAP file each), at most 100000.")
@click.option("--seconds", type=float, default=10.0, show_default=True, help="Simulated length of each episode.")
@click.option("--seed", type=int, default=0, show_default=True, help="Batch seed; episode k uses SeedSequence(seed).spawn(n)[k].")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="Output directory (created if missing).")
@click.option("--width", type=int, default=320, show_default=True, help="Image width of every camera.")
@click.option("--height", type=int, default=240, show_default=True, help="Image height of every camera.")
@click.option("--fps", type=float, default=10.0, show_default=True, help="Camera frame rate (recording ticks per second).")
# Realism knobs: left out, each takes SortingCellConfig's default (not repeated here,
# so the two cannot drift apart).
@click.option("--onions", type=int, default=None, help="Onions on the belt [default: the cell's].")
@click.option("--blemished-fraction", type=float, default=None, help="Share of blemished onions.")
@click.option("--lighting-variation", type=float, default=None, help="0 = fixed light, 1 = full seeded variation.")
@click.option("--belt-speed", type=float, default=None, help="Conveyor belt speed in m/s.")
@click.option("--passerby-rate", type=float, default=None, help="People walking past cam_robot/cam_human per minute.")
@click.option("--depth-noise", type=float, default=None, help="Depth noise std at 1 m in metres (grows with z^2).")
@click.option("--shadows/--no-shadows", default=None, help="TinyRenderer shadows (slower).")
@click.option("--jobs", type=int, default=None, help="Worker processes [default: min(episodes, CPU count)].")
@click.option("--compression", type=click.Choice(["lz4", "zstd", "none"]), default="lz4", show_default=True, help="MCAP chunk compression.")
@click.option("--no-progress", is_flag=True, help="Do not show the progress bar.")
def sorting(episodes, seconds, seed, out_dir, width, height, fps, onions, blemished_fraction, lighting_variation,
            belt_speed, passerby_rate, depth_noise, shadows, jobs, compression, no_progress):
    """Record onion-sorting episodes (three RGB-D cameras).

    Writes OUT/sorting_<seed>_<k>.mcap for k = 0..episodes-1; episode k is simulated
    with the seed SeedSequence(seed).spawn(episodes)[k] (see hrcdata.recording.episodes).
    SIGTERM or Ctrl-C stops every worker and leaves no partial file (exit 143 / 130).
    """
    from hrcdata.recording.episodes import SortingCellFactory, check_batch_arguments, record_episodes

    check_batch_arguments(episodes, seconds, seed, jobs, compression, fps=fps)
    config = _sorting_config(
        width=width, height=height, fps=fps, n_onions=onions, blemished_fraction=blemished_fraction,
        lighting_variation=lighting_variation, belt_speed_m_s=belt_speed, passerby_rate_per_min=passerby_rate,
        shadows=shadows, depth_noise_at_1m_m=depth_noise,
    )
    # SIGTERM / Ctrl-C: hrcdata.cli.main turns them into a clean exit (143 / 130); the
    # batch stops its workers, which remove the episodes they were writing.
    result = record_episodes(
        out_dir, episodes=episodes, seconds=seconds, seed=seed, cell_factory=SortingCellFactory(config),
        jobs=jobs, compression=compression, progress=not no_progress,
    )
    return _report_batch(result)


def _report_batch(result) -> int:
    written = result.written
    if written:
        click.echo(f"wrote {len(written)} recording{'s' * (len(written) != 1)} to {result.out_dir}:")
        for path in written:
            click.echo(f"  {path}")
    for failed in result.failures:
        click.echo(f"hrcdata: error: episode {failed.index} (seed {failed.seed}) failed: {failed.error}", err=True)
    if result.failures:
        click.echo(f"hrcdata: {len(result.failures)} of {len(result.episodes)} episodes failed", err=True)
        return EXIT_PARTIAL_FAILURE
    return 0


record.add_command(info)
