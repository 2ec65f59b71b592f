"""`hrcdata record`: simulate cells into rosbag2-compatible MCAP files, and check files.

    hrcdata record sorting --episodes 4 --seconds 10 --seed 0 --out recordings/
    hrcdata record info recordings/*.mcap

Impossible arguments end with one line on stderr and exit code 2; a batch with
failed episodes (or unreadable files for `info`) writes what it can and exits 1.
"""

from __future__ import annotations


import click

from hrcdata.cli.options import build_config, knob_option, knob_options
from hrcdata.cli.record_info import info
from hrcdata.errors import EXIT_PARTIAL_FAILURE
from hrcdata.sim.camera import DepthSensorModel
from hrcdata.sim.cells.sorting.config import SortingCellConfig


@click.group()
def record():
    """Simulate a cell and write rosbag2-compatible MCAP recordings."""


# The sorting cell's knobs, in the order --help lists them; defaults, ranges and help
# come from SortingCellConfig (and DepthSensorModel for --depth-noise).
SORTING_KNOBS = ("width", "height", "fps", "n_onions", "blemished_fraction", "lighting_variation", "belt_speed_m_s",
                 "passerby_rate_per_min", "shadows")


@record.command("sorting")
@click.option("--episodes", type=int, default=1, show_default=True, help="Number of episodes (one MCAP file each), at most 100000.")
@click.option("--seconds", type=float, default=10.0, show_default=True, help="Simulated length of each episode.")
@click.option("--seed", type=int, default=0, show_default=True, help="Batch seed; episode k uses SeedSequence(seed).spawn(n)[k].")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="Output directory (created if missing).")
@knob_options(SortingCellConfig, SORTING_KNOBS)
@knob_option(DepthSensorModel, "noise_at_1m_m", dest="depth_noise")
@click.option("--jobs", type=int, default=None, help="Worker processes [default: min(episodes, CPU count)].")
@click.option("--compression", type=click.Choice(["lz4", "zstd", "none"]), default="lz4", show_default=True, help="MCAP chunk compression.")
@click.option("--no-progress", is_flag=True, help="Do not show the progress bar.")
def sorting(episodes, seconds, seed, out_dir, depth_noise, jobs, compression, no_progress, **knobs):
    """Record onion-sorting episodes (three RGB-D cameras).

    Writes OUT/sorting_<seed>_<k>.mcap for k = 0..episodes-1; episode k is simulated
    with the seed SeedSequence(seed).spawn(episodes)[k] (see hrcdata.recording.batch).
    SIGTERM or Ctrl-C stops every worker and leaves no partial file (exit 143 / 130).
    """
    from hrcdata.recording.batch import check_batch_arguments, record_episodes
    from hrcdata.sim.cells import CellFactory

    fixed = {} if depth_noise is None else {"depth": build_config(DepthSensorModel, {"noise_at_1m_m": depth_noise})}
    config = build_config(SortingCellConfig, knobs, **fixed)
    check_batch_arguments(episodes, seconds, seed, jobs, compression, fps=config.fps)
    # SIGTERM / Ctrl-C: hrcdata.cli.main turns them into a clean exit (143 / 130); the
    # batch stops its workers, which remove the episodes they were writing.
    result = record_episodes(
        out_dir, episodes=episodes, seconds=seconds, seed=seed, cell_factory=CellFactory("sorting", config),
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
        if failed.traceback:  # a bug, not bad input: keep where it happened
            click.echo(failed.traceback.rstrip(), err=True)
        click.echo(f"hrcdata: error: episode {failed.index} (seed {failed.seed}) failed: {failed.error}", err=True)
    if result.failures:
        click.echo(f"hrcdata: {len(result.failures)} of {len(result.episodes)} episodes failed", err=True)
        return EXIT_PARTIAL_FAILURE
    return 0


record.add_command(info)
