"""Simulated episodes straight to steps: record, extract and score in one worker.

A batch of simulated episodes that only needs their steps (the demo, a large training
set) need not keep a recording of each: `simulate_and_extract` gives each worker whole
episodes; a worker records its episode (`hrcdata.recording.batch`, the same file
`hrcdata record` writes for that seed and index), extracts it through the `Pipeline`,
builds its ground-truth trajectories, runs the `scorers` on it while the file is at
hand (each `scorer(recording_path, steps) -> dict`), and deletes the file unless the
episode is one to keep (with `keep_tracks`, a kept episode's perception tracks, those
its steps were labelled from, are written beside it: no second perception pass). Kept
episodes are written to `keep_dir` in the batch's image transport; the others go raw
(nothing to encode or decode) to `scratch_dir` and live there only while their worker
reads them. Nothing is read twice: the extraction reads
each recording once (`extract_episode`).

The cell comes in as a picklable factory (`hrcdata.sim.cells.CellFactory`: this module
imports no simulator). A failing episode is one line in `failures`; the others go on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from hrcdata.extraction.episodes import EpisodeSteps, groundtruth_episode
from hrcdata.extraction.pipeline import Pipeline, extract_episode
from hrcdata.fileio import atomic_output_file


@dataclass(frozen=True)
class SimulatedBatch:
    """What to simulate and how to extract it (picklable: workers build their own)."""

    cell_factory: Callable
    pipeline: Pipeline
    episodes: int
    seconds: float
    seed: int
    keep_dir: Path                     # the recordings kept (`keep`), as `hrcdata record` writes them
    scratch_dir: Path                  # the others, each deleted once its worker has read it
    keep: tuple[int, ...] = (0,)       # indices of the episodes whose recording is kept
    image_transport: str = "compressed"
    scorers: tuple = ()                # scorer(recording path, EpisodeSteps) -> dict, before the file goes
    keep_tracks: bool = False          # a kept episode's perception tracks too, beside its recording


@dataclass
class SimulatedEpisode:
    index: int
    seed: int
    steps: EpisodeSteps | None = None
    truth: EpisodeSteps | None = None   # the ground truth through the same step rule
    scores: dict = field(default_factory=dict)
    recording: Path | None = None       # where it is kept (None: deleted)
    tracks: Path | None = None          # its tracks.parquet (`keep_tracks`, kept episodes)
    file_bytes: int = 0
    seconds: dict = field(default_factory=dict)   # record, extract, score: wall seconds in the worker
    error: str | None = None


@dataclass(frozen=True)
class _Item:
    batch: SimulatedBatch
    index: int


def _episode(item: _Item) -> SimulatedEpisode:
    from hrcdata.errors import HrcdataError
    from hrcdata.recording.batch import DEFAULT_COMPRESSION, EpisodeJob, episode_path, episode_seed, run_episode_job

    b, k = item.batch, item.index
    kept = k in b.keep
    folder = Path(b.keep_dir if kept else b.scratch_dir)
    folder.mkdir(parents=True, exist_ok=True)
    name = getattr(b.cell_factory, "name", "episode")
    seed = episode_seed(b.seed, k)
    path = episode_path(folder, name, b.seed, k)
    out = SimulatedEpisode(k, seed)
    clock = time.perf_counter()
    try:
        job = EpisodeJob(k, b.seed, seed, float(b.seconds), path, DEFAULT_COMPRESSION if kept else "none",
                          b.cell_factory, image_transport=b.image_transport if kept else "raw")
        recorded = run_episode_job(job)
        out.seconds["record"] = round(time.perf_counter() - clock, 2)
        if recorded.error:
            out.error = f"{path}: {recorded.error}"
            return out
        out.file_bytes = int(recorded.file_bytes or 0)
        clock = time.perf_counter()
        perception, labeler = b.pipeline.build()
        perceived = []
        keep_tracks = kept and b.keep_tracks
        out.steps = extract_episode(path, perception, labeler, b.pipeline.config, sha256=recorded.sha256,
                                    rig=b.pipeline.rig, on_perceived=perceived.append if keep_tracks else None)
        if keep_tracks and perceived:
            out.tracks = tracks_path(path)
            with atomic_output_file(out.tracks, "wb") as f:
                perceived[0].tracks.to_parquet(f, index=False)
        out.truth = groundtruth_episode(path, b.pipeline.config, task=out.steps.task)
        out.seconds["extract"] = round(time.perf_counter() - clock, 2)
        clock = time.perf_counter()
        for scorer in b.scorers:
            out.scores.update(scorer(path, out.steps))
        out.seconds["score"] = round(time.perf_counter() - clock, 2)
        out.recording = path if kept else None
    except HrcdataError as err:
        out.error = str(err)
    finally:
        if not kept:
            path.unlink(missing_ok=True)
    return out


def tracks_path(recording: Path) -> Path:
    """Where `keep_tracks` puts a kept recording's tracks: beside it, `<stem>.tracks.parquet`."""
    return Path(recording).with_suffix(".tracks.parquet")


def simulate_and_extract(batch: SimulatedBatch, jobs: int = 1, on_done: Callable[[SimulatedEpisode], None] | None = None
                         ) -> list[SimulatedEpisode]:
    """Every episode of `batch` (module docstring), in `jobs` processes, in index order."""
    from hrcdata.parallel import WorkerDied, run_pool

    done: dict[int, SimulatedEpisode] = {}

    def keep(item: _Item, result) -> None:
        if isinstance(result, WorkerDied):
            result = SimulatedEpisode(item.index, 0, error=f"episode {item.index}: {result.error}")
        done[item.index] = result
        if on_done is not None:
            on_done(result)

    run_pool(_episode, [_Item(batch, k) for k in range(batch.episodes)], jobs, on_result=keep)
    return [done[k] for k in sorted(done)]
