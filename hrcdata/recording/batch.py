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

import math
import multiprocessing
import os
import pickle
import queue as queue_module
import signal
import tempfile
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from itertools import chain, islice
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from hrcdata.errors import BadInputError, HrcdataError
from hrcdata.interrupts import exit_on_sigterm
from hrcdata.recording.writer import DEFAULT_COMPRESSION, COMPRESSIONS, RecordingStats, write_episode
from hrcdata.sim.cells import Cell, CellFactory
from hrcdata.types import SimTick


@dataclass(frozen=True)
class EpisodeResult:
    index: int
    seed: int
    path: Path
    ticks: int = 0
    file_bytes: int = 0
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


# Upper bound of --episodes: ~a week of 10 s episodes back to back on one core, and
# few enough that the batch's bookkeeping (one result per episode) stays small.
MAX_EPISODES = 100_000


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
class _EpisodeJob:
    index: int
    batch_seed: int
    seed: int
    seconds: float
    path: Path
    compression: str
    cell_factory: Callable[[int], Cell]


def record_episode(
    cell_factory: Callable[[int], Cell],
    seed: int,
    seconds: float,
    path: Path,
    *,
    compression: str = DEFAULT_COMPRESSION,
    metadata: dict[str, dict[str, str]] | None = None,
    on_tick: Callable[[SimTick], None] | None = None,
) -> RecordingStats:
    """Simulate one episode of `seconds` and write it to `path`."""
    cell = cell_factory(seed)
    try:
        return write_episode(
            path, cell.run(seconds=seconds), static_transforms=cell.static_transforms(), metadata=metadata, compression=compression, on_tick=on_tick
        )
    finally:
        cell.close()


_progress_queue = None  # set in worker processes


def _init_worker(progress_queue) -> None:
    global _progress_queue
    _progress_queue = progress_queue
    exit_on_sigterm()
    # Ctrl-C reaches the whole process group: the parent then terminates the workers
    # (SIGTERM above), rather than each printing its own KeyboardInterrupt traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_job(job: _EpisodeJob, on_tick: Callable[[SimTick], None] | None = None) -> EpisodeResult:
    if on_tick is None and _progress_queue is not None:
        progress_queue = _progress_queue

        def on_tick(_tick):
            progress_queue.put(1)

    describe = getattr(job.cell_factory, "describe", dict)()
    metadata = {
        "hrcdata": {
            **describe,
            "batch_seed": str(job.batch_seed),
            "episode": str(job.index),
            "seed": str(job.seed),
            "seconds": repr(float(job.seconds)),
        }
    }
    try:
        stats = record_episode(job.cell_factory, job.seed, job.seconds, job.path, compression=job.compression, metadata=metadata, on_tick=on_tick)
    except (HrcdataError, OSError) as err:  # bad input or a full disk: one line, the batch goes on
        return EpisodeResult(job.index, job.seed, job.path, error=" ".join(f"{type(err).__name__}: {err}".split()))
    except Exception as err:  # a bug: the batch goes on, and the result keeps the traceback
        return EpisodeResult(job.index, job.seed, job.path, error=" ".join(f"{type(err).__name__}: {err}".split()),
                             traceback=traceback.format_exc())
    except (KeyboardInterrupt, SystemExit) as stop:
        # The writer has removed its partial file by now. A worker process must end here:
        # the pool would catch this and hand the worker its next episode.
        if _progress_queue is not None:
            os._exit(stop.code if isinstance(stop, SystemExit) and isinstance(stop.code, int) else 130)
        raise
    return EpisodeResult(job.index, job.seed, job.path, ticks=stats.ticks, file_bytes=stats.file_bytes)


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


def check_batch_arguments(
    episodes: int, seconds: float, seed: int, jobs: int | None, compression: str, fps: float | None = None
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
    jobs = min(episodes, os.cpu_count() or 1) if jobs is None else jobs
    if jobs < 1:
        raise BadInputError(f"jobs must be >= 1, got {jobs}")
    return jobs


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
) -> BatchResult:
    """Record `episodes` episodes of `seconds` each into `out_dir`.

    cell_factory(seed) makes a cell (default: `CellFactory("sorting")`, the sorting cell
    with its default config; any callable returning a `hrcdata.sim.cells.Cell`);
    jobs: worker processes (default min(episodes, CPU count); 1 runs in this process).
    Progress goes to stderr. Returns every episode's result; failures do not raise.
    """
    cell_factory = cell_factory if cell_factory is not None else CellFactory("sorting")
    fps = getattr(cell_factory, "fps", None)
    jobs = check_batch_arguments(episodes, seconds, seed, jobs, compression, fps=fps)
    out = check_output_dir(Path(out_dir))
    cell_name = getattr(cell_factory, "name", "episode")
    # Made as they are needed, so a large batch starts its first episode at once.
    work = (
        _EpisodeJob(k, seed, episode_seed(seed, k), float(seconds), episode_path(out, cell_name, seed, k), compression, cell_factory)
        for k in range(episodes)
    )
    total_ticks = episodes * max(1, round(seconds * (fps or 10.0)))
    with _Progress(progress, total_ticks, f"recording {episodes} episode{'s' * (episodes > 1)}") as bar:
        if jobs == 1:
            results = [_run_job(job, on_tick=lambda _t: bar.advance(1)) for job in work]
        else:
            results = _run_parallel(work, jobs, bar)
    return BatchResult(out, tuple(sorted(results, key=lambda r: r.index)))


def _run_parallel(work: Iterator[_EpisodeJob], jobs: int, bar: "_Progress") -> list[EpisodeResult]:
    first = next(work)
    try:  # fail once, clearly, rather than once per episode inside the pool
        pickle.dumps(first.cell_factory)
    except Exception as err:
        raise TypeError(f"cell_factory must be picklable to run in worker processes (or pass jobs=1): {err}") from None
    work = chain([first], work)
    # spawn, not fork: the parent may hold threads (torch, rich) or a PyBullet client.
    context = multiprocessing.get_context("spawn")
    progress_queue = context.Queue()
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_init_worker, initargs=(progress_queue,))
    try:
        results = _drain(pool, work, jobs, progress_queue, bar)
    except BaseException:  # Ctrl-C, SIGTERM (SystemExit) or a bug: stop the workers, which drop their partial files
        _terminate_workers(pool)
        raise
    pool.shutdown()
    while True:  # ticks reported just before the last episode finished
        try:
            bar.advance(progress_queue.get_nowait())
        except queue_module.Empty:
            return results


def _drain(pool: ProcessPoolExecutor, work: Iterator[_EpisodeJob], jobs: int, progress_queue, bar: "_Progress") -> list[EpisodeResult]:
    """Run every job on the pool, keeping 2 per worker queued (not the whole batch)."""
    futures = {}
    results = []

    def submit(count: int) -> None:
        for job in islice(work, count):
            futures[pool.submit(_run_job, job)] = job

    submit(2 * jobs)
    while futures:
        try:
            bar.advance(progress_queue.get(timeout=0.2))
        except queue_module.Empty:
            pass
        done = [f for f in futures if f.done()]
        for future in done:
            job = futures.pop(future)
            try:
                results.append(future.result())
            except Exception as err:  # the worker process itself died
                results.append(EpisodeResult(job.index, job.seed, job.path, error=f"worker failed: {type(err).__name__}: {err}"))
        submit(len(done))
    return results


def _terminate_workers(pool: ProcessPoolExecutor, grace_s: float = 10.0) -> None:
    """SIGTERM every worker (each unwinds and removes its partial file), then reap them."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # CPython keeps them here
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(grace_s)
        if process.is_alive():
            process.kill()
            process.join()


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
