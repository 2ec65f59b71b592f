"""Recording throughput against a bare getCameraImage loop, and bytes per frame.

    .venv/bin/python tools/bench_recording.py            # 640x480 (the default D435 mode), 10 Hz, 3 cameras
    .venv/bin/python tools/bench_recording.py --width 320 --height 240
    .venv/bin/python tools/bench_recording.py --profile  # + cProfile of one recording

The cell runs with its default configuration: every sensor model on (colour noise,
exposure, blur, motion blur, vignetting, lens distortion; D435-like depth), the
ground truth of what each camera sees included.

Each repeat records one episode with each chunk compression; after every tick the
same cell renders the reference right away (`cell.render_reference()`: every camera
once with a bare p.getCameraImage, same size / renderer / flags / matrices / light),
so load changes on a shared machine hit both sides alike:
- t_record = cell.step() (decide, render, sensor models, ground truth) + the writer
  (messages, CDR, chunk compression, file, finish);
- t_render = the reference renders.
overhead = median over repeats of t_record / t_render - 1 (budget: <= 0.25); step and
write milliseconds per tick say which side the overhead comes from.
Bytes: per camera frame, colour and depth separately (raw, and compressed as the
writer's chunks would be), and file bytes / (frames * cameras); crc_ms_per_tick is the
part of the writer's time spent on chunk CRCs. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import statistics
import sys
import tempfile
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import lz4.frame
import zstandard
from mcap.reader import make_reader

from hrcdata.recording.batch import record_episode
from hrcdata.sim.cells import CellFactory
from hrcdata.recording.writer import DEFAULT_CHUNK_SIZE, EpisodeWriter

COMPRESSORS = {"lz4": lz4.frame.compress, "zstd": zstandard.compress}


@dataclass
class Timing:
    """Seconds summed over the ticks of one interleaved episode."""

    step_s: float = 0.0    # cell.step(): decide, render, degrade, ground truth
    write_s: float = 0.0   # EpisodeWriter: messages, CDR, compression, file (incl. finish)
    render_s: float = 0.0  # cell.render_reference(): the bare getCameraImage loop

    @property
    def overhead(self) -> float:
        return (self.step_s + self.write_s) / self.render_s - 1


def time_interleaved(factory: CellFactory, seed: int, ticks: int, path: Path, compression: str) -> tuple[Timing, int]:
    """Record `ticks` ticks, rendering the reference right after each one (same scene,
    same moment, so load changes on a shared machine hit both sides alike)."""
    timing = Timing()
    clock = time.perf_counter
    with factory(seed) as cell:
        cell.render_reference()  # warm-up: the first render builds TinyRenderer's caches
        t0 = clock()
        writer = EpisodeWriter(path, static_transforms=cell.static_transforms(), compression=compression)
        timing.write_s += clock() - t0
        ticks_iter = cell.run(seconds=ticks / cell.config.fps)
        for _ in range(ticks):
            t0 = clock()
            tick = next(ticks_iter)
            t1 = clock()
            writer.write_tick(tick)
            t2 = clock()
            cell.render_reference()
            t3 = clock()
            timing.step_s += t1 - t0
            timing.write_s += t2 - t1
            timing.render_s += t3 - t2
        t0 = clock()
        writer.close()
        timing.write_s += clock() - t0
        return timing, len(cell.camera_names)


def image_bytes(path: Path, compression: str) -> dict[str, float]:
    """Raw and chunk-compressed bytes per camera frame of colour and depth images."""
    payload: dict[str, list[bytes]] = {"color": [], "depth": []}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            kind = "color" if channel.topic.endswith("/color/image_raw") else "depth" if channel.topic.endswith("/depth/image_raw") else None
            if kind:
                payload[kind].append(message.data)
    out = {}
    for kind, messages in payload.items():
        blob = b"".join(messages)
        compressed = sum(len(COMPRESSORS[compression](blob[i : i + DEFAULT_CHUNK_SIZE])) for i in range(0, len(blob), DEFAULT_CHUNK_SIZE))
        out[f"{kind}_raw_bytes_per_frame"] = len(blob) / len(messages)
        out[f"{kind}_{compression}_bytes_per_frame"] = compressed / len(messages)
    return out


def crc_ms_per_tick(path: Path, ticks: int) -> float:
    """Milliseconds per tick of the chunk CRCs (crc32 over the uncompressed message
    bytes, as the writer computes them), median of 5."""
    with open(path, "rb") as f:
        blob = b"".join(message.data for _, _, message in make_reader(f).iter_messages())
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        zlib.crc32(blob)
        runs.append(time.perf_counter() - t0)
    return 1000 * statistics.median(runs) / ticks


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--compression", default="lz4,zstd", help="comma-separated: lz4, zstd, none")
    parser.add_argument("--profile", action="store_true", help="cProfile one lz4 recording; top functions to stderr")
    args = parser.parse_args()

    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    factory = CellFactory("sorting", SortingCellConfig(width=args.width, height=args.height, fps=args.fps))
    compressions = args.compression.split(",")
    ticks = int(round(args.seconds * args.fps))
    timings: dict[str, list[Timing]] = {c: [] for c in compressions}
    result: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for c in compressions[repeat % len(compressions):] + compressions[: repeat % len(compressions)]:
                timing, cameras = time_interleaved(factory, args.seed, ticks, Path(tmp) / f"{c}.mcap", c)
                timings[c].append(timing)
        for c in compressions:
            path = Path(tmp) / f"{c}.mcap"
            result[f"overhead_{c}"] = round(statistics.median(t.overhead for t in timings[c]), 4)
            result[f"overhead_{c}_repeats"] = [round(t.overhead, 4) for t in timings[c]]
            result[f"write_ms_per_tick_{c}"] = round(1000 * statistics.median(t.write_s for t in timings[c]) / ticks, 2)
            result[f"file_bytes_per_camera_frame_{c}"] = round(path.stat().st_size / (ticks * cameras))
            if c in COMPRESSORS:
                result.update({k: round(v) for k, v in image_bytes(path, c).items()})
        every = [t for c in compressions for t in timings[c]]
        result["render_ms_per_tick"] = round(1000 * statistics.median(t.render_s for t in every) / ticks, 2)
        result["step_ms_per_tick"] = round(1000 * statistics.median(t.step_s for t in every) / ticks, 2)
        result["crc_ms_per_tick"] = round(crc_ms_per_tick(Path(tmp) / f"{compressions[0]}.mcap", ticks), 2)
        if args.profile:
            profiler = cProfile.Profile()
            profiler.enable()
            record_episode(factory, args.seed, args.seconds, Path(tmp) / "profile.mcap", compression="lz4")
            profiler.disable()
            pstats.Stats(profiler, stream=sys.stderr).sort_stats("cumulative").print_stats(30)
    result.update(
        benchmark="recording", width=args.width, height=args.height, fps=args.fps, cameras=cameras, ticks=ticks,
        repeats=args.repeats, budget=0.25, load_average=[round(x, 2) for x in os.getloadavg()],
    )
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
