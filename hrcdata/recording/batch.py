"""Record batches of simulated episodes to MCAP files, in parallel, with progress.

`record_episodes` is what `hrcdata record sorting` and `hrcdata demo` call. Episode k
of a batch with seed S gets the seed `episode_seed(S, k)`: numpy's
`SeedSequence(S).spawn(n)[k].generate_state(1)[0]` (derived directly, without
spawning the k before it), so episodes are independent streams, and the same S gives
the same files whatever the number of jobs. A failed episode does not stop the
batch; the result lists it and leaves no file behind. A batch holds at most
`MAX_EPISODES` episodes.

SIGTERM: `hrcdata.interrupts.exit_on_sigterm()` (the CLI, for every verb, and every worker process) turns
it into `SystemExit(143)`, so writers unwind and remove their partial files; on any
interrupt the parent terminates its workers, which clean up the same way.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import shutil
import tempfile
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hrcdata.errors import BadInputError, HrcdataError
from hrcdata.parallel import Executor, WorkerDied, live_progress, report_progress, resolve_jobs, run_pool
from hrcdata.recording.manifest import owner_of, read_manifest, write_manifest
from hrcdata.recording.writer import (DEFAULT_COMPRESSION, DEFAULT_IMAGE_TRANSPORT, DEFAULT_JPEG_QUALITY, COMPRESSIONS,
                                      RecordingStats, check_image_transport, write_episode)
from hrcdata.sim.cells import Cell, CellFactory
from hrcdata.types import SimTick


@dataclass(frozen=True)
class EpisodeResult:
    index: int
    seed: int
    path: Path
    ticks: int = 0
    file_bytes: int = 0
    sha256: str | None = None
    error: str | None = None  # one line; None when the episode was written
    traceback: str | None = None  # for an unexpected exception (a bug), where it happened

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class BatchResult:
    out_dir: Path
    episodes: tuple[EpisodeResult, ...]

    @property
    def failures(self) -> tuple[EpisodeResult, ...]:
        return tuple(e for e in self.episodes if not e.ok)

    @property
    def written(self) -> tuple[Path, ...]:
        return tuple(e.path for e in self.episodes if e.ok)

    def moved_to(self, out_dir: Path) -> "BatchResult":
        """The same batch after its folder was renamed to `out_dir`."""
        return BatchResult(Path(out_dir), tuple(dataclasses.replace(e, path=Path(out_dir) / e.path.name)
                                                for e in self.episodes))


# Upper bound of --episodes: ~a week of 10 s episodes back to back on one core, and
# few enough that the batch's bookkeeping (one result per episode) stays small.
MAX_EPISODES = 100_000
# Recordings start at this wall-clock time unless told otherwise (2026-01-01T00:00:00Z):
# a real epoch for the tools that show dates, fixed so that a seed gives the same bytes.
DEFAULT_START_NS = 1_767_225_600 * 10**9


def episode_seed(seed: int, index: int) -> int:
    """Seed (uint32) of episode `index` of a batch: that of SeedSequence(seed).spawn(n)[index],
    for any n > index, computed without spawning the others."""
    return int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0])


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """Independent per-episode seeds (uint32) derived from the batch seed."""
    return [episode_seed(seed, k) for k in range(episodes)]


def episode_path(out_dir: Path, cell_name: str, seed: int, index: int) -> Path:
    """`<out>/<cell>_<batch seed>_<episode index, 3 digits>.mcap`."""
    return Path(out_dir) / f"{cell_name}_{seed}_{index:03d}.mcap"


# ----------------------------------------------------------------------------- one episode
@dataclass(frozen=True)
class EpisodeJob:
    """One episode of a batch: what `run_episode_job` records, with the batch's metadata
    (the cell, seeds, the rig record), wherever it runs (a worker of `record_episodes`,
    or `hrcdata.extraction.simulated`, which extracts it in the same worker)."""

    index: int
    batch_seed: int
    seed: int
    seconds: float
    path: Path
    compression: str
    cell_factory: Callable[[int], Cell]
    start_ns: int = DEFAULT_START_NS
    image_transport: str = DEFAULT_IMAGE_TRANSPORT
    jpeg_quality: int = DEFAULT_JPEG_QUALITY


def record_episode(
    cell_factory: Callable[[int], Cell],
    seed: int,
    seconds: float,
    path: Path,
    *,
    compression: str = DEFAULT_COMPRESSION,
    metadata: dict[str, dict[str, str]] | None = None,
    on_tick: Callable[[SimTick], None] | None = None,
    start_ns: int = DEFAULT_START_NS,
    image_transport: str = DEFAULT_IMAGE_TRANSPORT,
    jpeg_quality: int = DEFAULT_JPEG_QUALITY,
) -> RecordingStats:
    """Simulate one episode of `seconds` and write it to `path`, its first frame at `start_ns`,
    its images in `image_transport` ("compressed": JPEG of `jpeg_quality` and PNG depth; "raw")."""
    cell = cell_factory(seed)
    try:
        return write_episode(path, cell.run(seconds=seconds), static_transforms=cell.static_transforms(),
                             metadata=metadata, compression=compression, on_tick=on_tick, start_ns=start_ns,
                             image_transport=image_transport, jpeg_quality=jpeg_quality)
    finally:
        cell.close()


def run_episode_job(job: EpisodeJob) -> EpisodeResult:
    describe = getattr(job.cell_factory, "describe", dict)()
    metadata = {
        "hrcdata": {
            **describe,
            "batch_seed": str(job.batch_seed),
            "episode": str(job.index),
            "seed": str(job.seed),
            "seconds": repr(float(job.seconds)),
            "start_ns": str(job.start_ns),
        }
    }
    rig = getattr(job.cell_factory, "rig", lambda: None)()
    if rig is not None:  # the rig travels with the file: perceive and extract read it from there
        from hrcdata.rigs.spec import RIG_RECORD
        metadata[RIG_RECORD] = rig.metadata_record()
    metadata.update(getattr(job.cell_factory, "records", dict)())  # e.g. the assembly parts' tag layout
    try:
        stats = record_episode(job.cell_factory, job.seed, job.seconds, job.path, compression=job.compression,
                               metadata=metadata, on_tick=lambda _tick: report_progress(1), start_ns=job.start_ns,
                               image_transport=job.image_transport, jpeg_quality=job.jpeg_quality)
        digest = sha256_of(job.path)
    except (HrcdataError, OSError) as err:  # bad input or a full disk: one line, the batch goes on
        return EpisodeResult(job.index, job.seed, job.path, error=" ".join(f"{type(err).__name__}: {err}".split()))
    except Exception as err:  # a bug: the batch goes on, and the result keeps the traceback
        return EpisodeResult(job.index, job.seed, job.path, error=" ".join(f"{type(err).__name__}: {err}".split()),
                             traceback=traceback.format_exc())
    return EpisodeResult(job.index, job.seed, job.path, ticks=stats.ticks, file_bytes=stats.file_bytes, sha256=digest)


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ----------------------------------------------------------------------------- batches
def check_output_dir(out_dir: Path) -> Path:
    """Create `out_dir` if needed and prove it is writable, or raise one clear line."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out_dir):
            pass
    except OSError as err:
        raise HrcdataError(f"cannot write to output directory {out_dir} ({err.strerror or err}); pass a writable --out") from None
    return out_dir


# Measured on the development machine (BENCHMARKS.md, "Recording"): file bytes per raw
# RGB-D byte by compression (the sensor models' noise leaves little to compress), and
# seconds per camera frame (render + sensor models) ~ a + b·pixels. Compressed transport
# ("Compressed recording"): JPEG colour and PNG depth files hold 0.24 (640x480) to 0.26
# (320x240) of the raw RGB-D bytes, whatever the chunk compression (it finds little left).
_COMPRESSED_SHARE = {"lz4": 0.94, "zstd": 0.66, "none": 1.0}
_COMPRESSED_TRANSPORT_SHARE = 0.26
_RENDER_S = (0.01, 5.0e-7)


@dataclass(frozen=True)
class BatchEstimate:
    ticks: int
    bytes: int
    cpu_seconds: float
    wall_seconds: float


def estimate_batch(cell_factory, episodes: int, seconds: float, compression: str, jobs: int,
                   image_transport: str = DEFAULT_IMAGE_TRANSPORT) -> BatchEstimate:
    """Rough size and time of a batch, from the cell's image size, rate and cameras."""
    config = getattr(cell_factory, "config", None)
    width, height = getattr(config, "width", 320), getattr(config, "height", 240)
    fps, cameras = getattr(config, "fps", 10.0), getattr(config, "n_cameras", 1)
    ticks = episodes * max(1, round(seconds * fps))
    raw = width * height * 5 + 4_000  # rgb8 + 16UC1 + camera_info and a share of /tf and ground truth
    share = _COMPRESSED_TRANSPORT_SHARE if image_transport == "compressed" else _COMPRESSED_SHARE.get(compression, 1.0)
    size = int(ticks * cameras * raw * share)
    cpu = ticks * cameras * (_RENDER_S[0] + _RENDER_S[1] * width * height)
    return BatchEstimate(ticks, size, cpu, cpu / max(1, min(jobs, episodes)))


def check_disk(out_dir: Path, estimate: BatchEstimate) -> None:
    """Refuse a batch the disk under `out_dir` cannot hold."""
    probe = Path(out_dir)
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if estimate.bytes > 0.95 * free:
        raise BadInputError(f"this batch needs about {format_bytes(estimate.bytes)} but {probe} has "
                            f"{format_bytes(free)} free; record fewer or shorter episodes, smaller images, "
                            f"or use --compression zstd")


def format_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n:.1f} TB"


def format_duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def check_batch_arguments(
    episodes: int, seconds: float, seed: int, jobs: int | None, compression: str, fps: float | None = None,
    image_transport: str = DEFAULT_IMAGE_TRANSPORT, jpeg_quality: int = DEFAULT_JPEG_QUALITY,
) -> int:
    """Raise one clear line for impossible batch arguments; return the number of jobs.

    fps: the tick rate in use; an episode must then hold at least one tick
    (round(seconds * fps) >= 1, as the cells count ticks). An fps that is not a
    positive number is left for the cell's own config check to report.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= MAX_EPISODES:
        raise BadInputError(f"episodes must be an integer in [1, {MAX_EPISODES}], got {episodes!r}; record larger sets in several batches with different seeds")
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise BadInputError(f"seconds must be a positive number, got {seconds!r}")
    if isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0 and round(seconds * fps) < 1:
        raise BadInputError(
            f"an episode of {seconds:g} s at {fps:g} fps holds no frame (round(seconds * fps) = 0); use --seconds >= {1 / fps:g}"
        )
    if seed < 0:
        raise BadInputError(f"seed must be >= 0, got {seed}")
    if compression not in COMPRESSIONS:
        raise BadInputError(f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}")
    try:
        check_image_transport(image_transport, jpeg_quality)
    except ValueError as err:
        raise BadInputError(str(err)) from None
    return resolve_jobs(jobs, episodes)[0]


def record_episodes(
    out_dir: str | os.PathLike,
    *,
    episodes: int,
    seconds: float,
    seed: int = 0,
    cell_factory: Callable[[int], Cell] | None = None,
    jobs: int | None = None,
    compression: str = DEFAULT_COMPRESSION,
    progress: bool = True,
    start_ns: int = DEFAULT_START_NS,
    executor: Executor | None = None,
    image_transport: str = DEFAULT_IMAGE_TRANSPORT,
    jpeg_quality: int = DEFAULT_JPEG_QUALITY,
) -> BatchResult:
    """Record `episodes` episodes of `seconds` each into `out_dir`, and add the run to
    the folder's manifest (`hrcdata.recording.manifest`).

    cell_factory(seed) makes a cell (default: `CellFactory("sorting")`, the sorting cell
    with its default config; any callable returning a `hrcdata.sim.cells.Cell`);
    jobs: worker processes (default: the available cores, at most one per episode;
    1 runs in this process; `executor` may send the episodes to a Dask cluster instead,
    `hrcdata.parallel`). start_ns: wall-clock time of each episode's first frame.
    image_transport: "compressed" (JPEG colour of `jpeg_quality`, PNG compressedDepth) or "raw".
    A file the batch would write that already exists is refused before any work.
    Progress goes to stderr. Returns every episode's result; failures do not raise.
    """
    cell_factory = cell_factory if cell_factory is not None else CellFactory("sorting")
    fps = getattr(cell_factory, "fps", None)
    jobs = check_batch_arguments(episodes, seconds, seed, jobs, compression, fps=fps, image_transport=image_transport,
                                 jpeg_quality=jpeg_quality)
    out = check_output_dir(Path(out_dir))
    cell_name = getattr(cell_factory, "name", "episode")
    manifest = read_manifest(out)
    for k in range(episodes):
        path = episode_path(out, cell_name, seed, k)
        if path.exists():
            run = owner_of(manifest, path.name)
            raise BadInputError(f"{path} exists ({f'written by run {run}' if run else 'not in the manifest'}); "
                                f"record with another --seed, or into another folder")
    # Made as they are needed, so a large batch starts its first episode at once.
    work = (
        EpisodeJob(k, seed, episode_seed(seed, k), float(seconds), episode_path(out, cell_name, seed, k), compression,
                    cell_factory, start_ns, image_transport, jpeg_quality)
        for k in range(episodes)
    )
    total_ticks = episodes * max(1, round(seconds * (fps or 10.0)))
    results: list[EpisodeResult] = []

    live = live_progress(executor, jobs)

    def keep(job: EpisodeJob, result) -> None:
        if isinstance(result, WorkerDied):
            result = EpisodeResult(job.index, job.seed, job.path, error=result.error)
        results.append(result)
        if not live:  # a cluster reports an episode when it is done
            bar.advance(result.ticks)

    run = {"run": 1 + max((r["run"] for r in manifest["runs"]), default=0), "started_utc": _utc_now(),
           **getattr(cell_factory, "describe", dict)(), "seed": seed, "episodes": episodes, "seconds": float(seconds),
           "compression": compression, "image_transport": image_transport,
           **({"jpeg_quality": int(jpeg_quality)} if image_transport == "compressed" else {}),
           "start_ns": int(start_ns), "hrcdata_version": _version()}
    complete = False
    try:
        with _Progress(progress, total_ticks, f"recording {episodes} episode{'s' * (episodes > 1)}") as bar:
            # Ctrl-C / SIGTERM: run_pool stops the workers, which remove the episodes they were writing.
            run_pool(run_episode_job, work, jobs, on_result=keep, on_progress=bar.advance if live else None,
                     executor=executor)
        complete = True
    finally:  # also when interrupted: the manifest lists what was finished
        done = sorted((r for r in results if r.ok), key=lambda r: r.index)
        run.update(finished_utc=_utc_now(), complete=complete, files=[
            {"name": r.path.name, "episode": r.index, "seed": r.seed, "ticks": r.ticks, "bytes": r.file_bytes,
             "sha256": r.sha256} for r in done])
        if done or complete:
            manifest["runs"].append(run)
            write_manifest(out, manifest)
    return BatchResult(out, tuple(sorted(results, key=lambda r: r.index)))


def _utc_now() -> str:
    import datetime
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _version() -> str:
    from hrcdata import __version__
    return __version__


class _Progress:
    """A rich progress bar on stderr, or nothing."""

    def __init__(self, enabled: bool, total: int, description: str):
        self._progress = None
        if enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._progress = Progress(
                TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("ticks"), TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self._task = self._progress.add_task(description, total=total)

    def advance(self, n: int) -> None:
        if self._progress is not None:
            self._progress.advance(self._task, n)

    def __enter__(self) -> "_Progress":
        if self._progress is not None:
            self._progress.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._progress.stop()
