"""`hrcdata record`: simulate cells into rosbag2-compatible MCAP files, and check files.

    hrcdata record sorting --episodes 4 --seconds 10 --seed 0 --out recordings/
    hrcdata record assembly --episodes 2 --seconds 75 --seed 0 --out recordings/
    hrcdata record info recordings/*.mcap

Impossible arguments end with one line on stderr and exit code 2; a batch with
failed episodes (or unreadable files for `info`) writes what it can and exits 1.
"""

from __future__ import annotations

import time
from pathlib import Path

import click

from hrcdata.cli.options import (build_config, executor_options, jobs_option, knob_option, knob_options, make_executor,
                                 overwrite_option, quiet_option, resolve_jobs_for_cli)
from hrcdata.cli.record_info import info
from hrcdata.errors import EXIT_PARTIAL_FAILURE, BadInputError
from hrcdata.sim.cells.assembly.config import AssemblyCellConfig
from hrcdata.sim.cells.calibration.config import RIG_CELLS, CalibrationCellConfig
from hrcdata.sim.cells.sorting.config import SortingCellConfig
from hrcdata.sim.color import ColorSensorModel
from hrcdata.sim.depth import DepthSensorModel


@click.group()
def record():
    """Simulate a cell and write rosbag2-compatible MCAP recordings."""


# The sorting cell's knobs, in the order --help lists them; defaults, ranges and help
# come from SortingCellConfig, and for the sensor models from its `depth` and `color`
# configs (options named by their knob's `cli`, e.g. --depth-noise, --color-blur).
SORTING_KNOBS = ("width", "height", "fps", "n_onions", "blemished_fraction", "lighting_variation",
                 "lighting_switches_per_episode", "belt_speed_m_s", "passerby_rate_per_min",
                 "passerby_crossings_per_episode", "passerby_stop_s", "screen_camera", "screen_side", "screen_share",
                 "shadows", "rig_seed", "mount_error_m", "mount_error_deg",
                 "lens_distortion", "cameras")
SENSOR_KNOBS = {
    "depth": (DepthSensorModel, ("noise_at_1m_m", "occlusion_shadows", "flying_pixel_probability",
                                 "range_falloff_start_m", "surface_dropout")),
    "color": (ColorSensorModel, ("read_noise_dn", "shot_noise_dn", "blur_sigma_px", "exposure_time_s",
                                 "exposure_response_s")),
}


def sensor_options(command):
    """The sensor models' options, each passed on as `<model>__<field>`."""
    for model, (config_cls, names) in reversed(SENSOR_KNOBS.items()):
        for name in reversed(names):
            command = knob_option(config_cls, name, dest=f"{model}__{name}")(command)
    return command


def cell_config(config_cls, knobs: dict):
    """A cell's config (SortingCellConfig, AssemblyCellConfig, CalibrationCellConfig) of the CLI's values
    (None = the default), the sensor models' among them under `<model>__<field>`."""
    nested = {}
    for model, (sensor_cls, names) in SENSOR_KNOBS.items():
        values = {name: knobs.pop(f"{model}__{name}", None) for name in names}
        if any(v is not None for v in values.values()):
            nested[model] = build_config(sensor_cls, values)
    return build_config(config_cls, knobs, **nested)


def sorting_config(knobs: dict) -> SortingCellConfig:
    return cell_config(SortingCellConfig, knobs)


def image_transport_options(default: str, why: str):
    """--image-transport and --jpeg-quality; `why` says why this verb's default is what it is."""
    from hrcdata.recording.writer import DEFAULT_JPEG_QUALITY, IMAGE_TRANSPORTS

    def add(command):
        command = click.option("--jpeg-quality", type=click.IntRange(1, 100), default=DEFAULT_JPEG_QUALITY,
                               show_default=True, help="JPEG quality of the colour images (compressed transport).")(command)
        return click.option("--image-transport", type=click.Choice(IMAGE_TRANSPORTS), default=default, show_default=True,
                            help="compressed: colour as JPEG on <colour topic>/compressed, depth as lossless PNG on "
                                 f"<depth topic>/compressedDepth, as image_transport records them; raw: "
                                 f"sensor_msgs/Image. {why}")(command)
    return add


def episode_batch_options(seconds_default: float, seconds_help: str):
    """--episodes, --seconds, --seed, --out, --overwrite, --append: a batch of a cell's episodes."""
    def add(command):
        for option in reversed((
            click.option("--episodes", type=int, default=1, show_default=True,
                         help="Number of episodes (one MCAP file each), at most 100000."),
            click.option("--seconds", type=float, default=seconds_default, show_default=True, help=seconds_help),
            click.option("--seed", type=int, default=0, show_default=True,
                         help="Batch seed; episode k uses SeedSequence(seed).spawn(n)[k]."),
            click.option("--out", "out_dir", type=click.Path(path_type=Path), required=True,
                         help="Output folder (created if missing; OUT/manifest.json says which run wrote which file)."),
            overwrite_option("an existing OUT folder, all of it"),
            click.option("--append", is_flag=True, help="Add this run's episodes to an existing OUT (use another --seed)."),
        )):
            command = option(command)
        return command
    return add


def batch_run_options(command):
    """--start-time, --jobs, --executor / --scheduler, --compression: how a batch runs and writes."""
    for option in reversed((
        click.option("--start-time", default=None, metavar="ISO|now",
                     help="Wall-clock time of each episode's first frame, ISO 8601 (UTC unless it says) or 'now' "
                          "[default: 2026-01-01T00:00:00Z: fixed, so that a seed gives the same bytes]."),
        jobs_option, executor_options,
        click.option("--compression", type=click.Choice(["lz4", "zstd", "none"]), default="lz4", show_default=True,
                     help="MCAP chunk compression."),
    )):
        command = option(command)
    return command


@record.command("sorting")
@episode_batch_options(10.0, "Simulated length of each episode.")
@knob_options(SortingCellConfig, SORTING_KNOBS)
@sensor_options
@batch_run_options
@image_transport_options("compressed", "Compressed files hold 0.27-0.29 of raw ones' bytes, colour within "
                         "about 2 grey levels, depth exact (BENCHMARKS.md, \"Compressed recording\").")
@click.option("--typed", is_flag=True,
              help="The typed cell (sorting-typed domain, thesis ch. 8): the human tires and rests and shows "
                   "thumbs gestures, the Panda switches between its two speeds; files sorting-typed_<seed>_<k>.mcap "
                   "with the types, gestures and modes in /groundtruth/agents.")
@quiet_option
def sorting(episodes, seconds, seed, out_dir, overwrite, append, start_time, jobs, executor, scheduler, compression,
            image_transport, jpeg_quality, typed, quiet, **knobs):
    """Record onion-sorting episodes (three RGB-D cameras).

    Writes OUT/sorting_<seed>_<k>.mcap for k = 0..episodes-1; episode k is simulated
    with the seed SeedSequence(seed).spawn(episodes)[k] (see hrcdata.recording.batch).
    The cameras are D435-like (640x480 colour with noise, exposure, blur and lens
    distortion; depth with disparity noise, occlusion shadows, flying pixels and a
    range fall-off); --rig-seed fixes the rig's mount errors and lenses, the same in
    every episode recorded with it.
    An existing OUT is refused unless --overwrite or --append. SIGTERM or Ctrl-C stops
    every worker and leaves no partial file (exit 143 / 130).
    """
    from hrcdata.sim.cells import CellFactory

    if overwrite and append:
        raise BadInputError("--overwrite replaces OUT and --append adds to it: pass one of them")
    if typed:
        from hrcdata.sim.cells.sorting.typed import TypedSortingCellConfig
        cell, config = "sorting-typed", cell_config(TypedSortingCellConfig, knobs)
    else:
        cell, config = "sorting", sorting_config(knobs)
    return _record_batch(CellFactory(cell, config), out_dir, episodes=episodes, seconds=seconds, seed=seed,
                         overwrite=overwrite, append=append, start_time=start_time, jobs=jobs, executor=executor,
                         scheduler=scheduler, compression=compression, image_transport=image_transport,
                         jpeg_quality=jpeg_quality, quiet=quiet)


# The assembly cell's knobs, in the order --help lists them (from AssemblyCellConfig).
ASSEMBLY_KNOBS = ("width", "height", "fps", "order", "robot_step_s", "human_step_s", "human_walk_speed_m_s",
                  "stock_jitter_m", "stock_jitter_deg", "completion_signal_s", "lighting_variation",
                  "lighting_switches_per_episode", "shadows", "rig_seed", "mount_error_m", "mount_error_deg",
                  "lens_distortion", "cameras")


@record.command("assembly")
@episode_batch_options(75.0, "Simulated length of each episode (the expert team assembles the table in about 70 s "
                             "at the default step times).")
@knob_options(AssemblyCellConfig, ASSEMBLY_KNOBS)
@sensor_options
@batch_run_options
@image_transport_options("compressed", "As `record sorting`: real rigs record compressed.")
@quiet_option
def assembly(episodes, seconds, seed, out_dir, overwrite, append, start_time, jobs, executor, scheduler, compression,
             image_transport, jpeg_quality, quiet, **knobs):
    """Record table-assembly episodes (three RGB-D cameras, thesis 7.3.2).

    Writes OUT/assembly_<seed>_<k>.mcap for k = 0..episodes-1 (seeds as `record
    sorting`). The task's scripted expert team assembles the table: the robot picks and
    places the parts and calls the human (the lamp) for each screwing; the human walks
    in, screws while the robot holds, and walks out when it has nothing to do. The
    subtasks' order is drawn per episode from its seed (--order random) or is the pilot
    study's task1 / task2. Every file carries the rig (hrcdata.rig), the parts' AprilTag
    layout (hrcdata.tags) and the ground truth under /groundtruth (parts, screws, the
    team and each agent's TaskName, TaskStatus, Collab and action).
    An existing OUT is refused unless --overwrite or --append.
    """
    from hrcdata.sim.cells import CellFactory

    if overwrite and append:
        raise BadInputError("--overwrite replaces OUT and --append adds to it: pass one of them")
    config = cell_config(AssemblyCellConfig, knobs)
    return _record_batch(CellFactory("assembly", config), out_dir, episodes=episodes, seconds=seconds, seed=seed,
                         overwrite=overwrite, append=append, start_time=start_time, jobs=jobs, executor=executor,
                         scheduler=scheduler, compression=compression, image_transport=image_transport,
                         jpeg_quality=jpeg_quality, quiet=quiet)


def _record_batch(factory, out_dir, *, episodes, seconds, seed, overwrite, append, start_time, jobs, executor,
                  scheduler, compression, image_transport, jpeg_quality, quiet) -> int:
    """Record `episodes` of `factory`'s cell into OUT under the --out rule (module docstring)."""
    from hrcdata.fileio import write_dir_atomically
    from hrcdata.outputs import check_output, output_lock
    from hrcdata.recording.batch import (check_batch_arguments, check_disk, estimate_batch, format_bytes,
                                         format_duration, record_episodes)

    config = factory.config
    jobs = resolve_jobs_for_cli(jobs, episodes)
    runner = make_executor(executor, scheduler)
    check_batch_arguments(episodes, seconds, seed, jobs, compression, fps=config.fps, image_transport=image_transport,
                          jpeg_quality=jpeg_quality)
    start_ns = parse_start_time(start_time)
    out = check_output(out_dir, kind="dir", overwrite=overwrite, append=append, can_append=True)
    estimate = estimate_batch(factory, episodes, seconds, compression, jobs, image_transport)
    check_disk(out, estimate)
    if estimate.wall_seconds > 60 and not quiet:
        click.echo(f"hrcdata: this batch takes about {format_duration(estimate.wall_seconds)} on {jobs} "
                   f"core{'s' * (jobs > 1)} and {format_bytes(estimate.bytes)} of disk", err=True)
    batch = dict(episodes=episodes, seconds=seconds, seed=seed, cell_factory=factory, jobs=jobs,
                 compression=compression, progress=not quiet, start_ns=start_ns, executor=runner,
                 image_transport=image_transport, jpeg_quality=jpeg_quality)
    # SIGTERM / Ctrl-C: hrcdata.cli.main turns them into a clean exit (143 / 130); the
    # batch stops its workers, which remove the episodes they were writing.
    with output_lock(out):
        if overwrite and out.is_dir() and any(out.iterdir()):
            results = []  # the new folder takes the old one's place only once it is complete
            write_dir_atomically(out, lambda tmp: results.append(record_episodes(tmp, **batch)))
            result = results[0].moved_to(out)
        else:
            result = record_episodes(out, **batch)
    return _report_batch(result)


# Chosen by tools/bench_handeye.py --recorded, both ways (BENCHMARKS.md, "Compressed recording").
CALIBRATION_IMAGE_TRANSPORT = "compressed"
CALIBRATION_IMAGE_TRANSPORT_WHY = (
    "Hand-eye holds on JPEG: every camera's error within 0.025 deg / 0.5 mm of raw's, all under 0.5 deg / 5 mm, "
    "and the board corners reproject as well (BENCHMARKS.md, \"Compressed recording\").")
CALIBRATION_KNOBS = ("setup", "poses", "hold_frames", "move_seconds", "width", "height", "fps", "rig_seed",
                     "mount_error_m", "mount_error_deg", "lens_distortion")


@record.command("calibration")
@click.option("--rig", "rig", type=click.Choice(tuple(RIG_CELLS)), default="sorting-cell", show_default=True,
              help="The rig calibrated: the sorting cell's cameras in its room, or the assembly cell's over its bench.")
@knob_options(CalibrationCellConfig, CALIBRATION_KNOBS)
@sensor_options
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the poses and the sensor noise.")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), required=True,
              help="Output folder (created if missing; OUT/manifest.json says which run wrote which file).")
@overwrite_option("an existing OUT folder, all of it")
@click.option("--start-time", default=None, metavar="ISO|now",
              help="Wall-clock time of the first frame, ISO 8601 or 'now' [default: 2026-01-01T00:00:00Z].")
@click.option("--compression", type=click.Choice(["lz4", "zstd", "none"]), default="lz4", show_default=True,
              help="MCAP chunk compression.")
@image_transport_options(CALIBRATION_IMAGE_TRANSPORT, CALIBRATION_IMAGE_TRANSPORT_WHY)
@quiet_option
def calibration(rig, seed, out_dir, overwrite, start_time, compression, image_transport, jpeg_quality, quiet, **knobs):
    """Record a hand-eye calibration run in the sorting (default) or the assembly cell's rig.

    eye-to-hand (default): a ChArUco board on the Panda's flange is shown to each of the
    rig's three cameras in turn, --poses poses each, every pose held still for
    --hold-frames frames; eye-in-hand: a wrist camera (cam_wrist) looks at a board on the
    belt (or bench) from --poses viewpoints. The cameras, their lenses and mount errors
    are those of `record sorting` (--rig assembly-cell: `record assembly`) with the same
    --rig-seed. Writes OUT/calibration_<seed>_000.mcap (--rig assembly-cell:
    OUT/assembly-calibration_<seed>_000.mcap) with the camera topics, /tf, /tf_static,
    /joint_states and /groundtruth/cameras (the true camera poses); next: `hrcdata
    calibrate hand-eye` on that file.
    """
    from hrcdata.sim.cells import CellFactory, config_class

    cell = RIG_CELLS[rig]
    config = cell_config(config_class(cell), knobs)
    return _record_batch(CellFactory(cell, config), out_dir, episodes=1, seconds=config.seconds, seed=seed,
                         overwrite=overwrite, append=False, start_time=start_time, jobs=1, executor="process",
                         scheduler=None, compression=compression, image_transport=image_transport,
                         jpeg_quality=jpeg_quality, quiet=quiet)


def parse_start_time(text: str | None) -> int:
    """ns since the Unix epoch of --start-time (None: the fixed default)."""
    import datetime

    from hrcdata.recording.batch import DEFAULT_START_NS

    if text is None:
        return DEFAULT_START_NS
    if text == "now":
        return time.time_ns()
    try:
        when = datetime.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise BadInputError(f"--start-time must be an ISO 8601 time (e.g. 2026-03-01T09:30:00Z) or 'now', "
                            f"got {text!r}") from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=datetime.timezone.utc)
    ns = int(when.timestamp() * 1e9)
    if not 0 <= ns < (2**31 - 1) * 10**9:
        raise BadInputError(f"--start-time must lie between 1970 and 2038 (ROS 2 time is int32 seconds), got {text!r}")
    return ns


def _report_batch(result) -> int:
    written = result.written
    if written:
        click.echo(f"wrote {len(written)} recording{'s' * (len(written) != 1)} to {result.out_dir} "
                   f"(listed in {result.out_dir / 'manifest.json'}):")
        for path in written:
            click.echo(f"  {path}")
        click.echo(f"next: `hrcdata record info {written[0]}` summarises a recording; `rerun {written[0]}` "
                   f"(or Foxglove) opens it in a viewer")
    for failed in result.failures:
        if failed.traceback:  # a bug, not bad input: keep where it happened
            click.echo(failed.traceback.rstrip(), err=True)
        click.echo(f"hrcdata: error: episode {failed.index} (seed {failed.seed}) failed: {failed.error}", err=True)
    if result.failures:
        click.echo(f"hrcdata: {len(result.failures)} of {len(result.episodes)} episodes failed", err=True)
        return EXIT_PARTIAL_FAILURE
    return 0


record.add_command(info)
