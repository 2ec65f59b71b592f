"""Recording throughput against a bare getCameraImage loop, and bytes per minute, by image transport.

    nice .venv/bin/python tools/bench_recording.py            # 640x480 (the default D435 mode), 10 Hz, 3 cameras
    nice .venv/bin/python tools/bench_recording.py --width 320 --height 240
    nice .venv/bin/python tools/bench_recording.py --profile  # + cProfile of one recording

The cell runs with its default configuration: every sensor model on (colour noise,
exposure, blur, motion blur, vignetting, lens distortion; D435-like depth), the
ground truth of what each camera sees included. Chunk compression lz4 (the default).

Each repeat records one episode per image transport (--transports: compressed, the
default of `record`, and raw), in an order that rotates from repeat to repeat. After
every tick the same cell renders the reference (`cell.render_reference()`: every camera
once with a bare p.getCameraImage, same size / renderer / flags / matrices / light), so
load changes on a shared machine hit both sides alike. Per tick, in this order:
1. `cell.step()` (decide, render, sensor models, ground truth) -> t_step; meanwhile the
   writer's encoding process encodes the previous tick's images (compressed), as in a
   real recording, where it runs beside the simulation;
2. `writer.flush()`: the wait for that encoding, if the step was the quicker, and the
   writing of that tick -> t_write;
3. the reference render, while no encoding runs -> t_render;
4. `writer.write_tick()`: messages (raw: CDR, chunk compression, file; compressed: the
   images handed to the encoding process) -> t_write.
The finish (close, fsync) counts to t_write. t_record = t_step + t_write; overhead =
t_record / t_render - 1, median over repeats (budget: <= 0.25). The flush each tick
keeps at most one tick encoding (the writer itself lets the simulation run 3 ahead).

Size: file bytes per minute of simulated time, per transport, and the ratio compressed /
raw from the same run (target <= 1/8); colour and depth bytes per camera frame. Colour
error: the mean absolute error of the compressed recording's colour against the raw
one's (same seed, same pixels before encoding), and for each --jpeg-qualities the size
and error of the raw frames encoded at that quality, to choose the default. Prints one
JSON line.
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
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from hrcdata.recording import Recording
from hrcdata.recording.batch import record_episode
from hrcdata.recording.compressed import encode_color_jpeg
from hrcdata.recording.encoding import encoding_process as _encoding_process
from hrcdata.recording.writer import DEFAULT_JPEG_QUALITY, EpisodeWriter
from hrcdata.sim.cells import CellFactory


@dataclass
class Timing:
    """Seconds summed over the ticks of one interleaved episode."""

    step_s: float = 0.0    # cell.step(): decide, render, degrade, ground truth
    write_s: float = 0.0   # EpisodeWriter: messages, CDR, encoding waits, compression, file (incl. finish)
    render_s: float = 0.0  # cell.render_reference(): the bare getCameraImage loop

    @property
    def overhead(self) -> float:
        return (self.step_s + self.write_s) / self.render_s - 1


def time_interleaved(factory: CellFactory, seed: int, ticks: int, path: Path, transport: str,
                     quality: int) -> tuple[Timing, int]:
    """Record `ticks` ticks, rendering the reference after each (module docstring)."""
    timing = Timing()
    clock = time.perf_counter
    with factory(seed) as cell:
        cell.render_reference()  # warm-up: the first render builds TinyRenderer's caches
        t0 = clock()
        writer = EpisodeWriter(path, static_transforms=cell.static_transforms(), image_transport=transport,
                               jpeg_quality=quality)
        timing.write_s += clock() - t0
        ticks_iter = cell.run(seconds=ticks / cell.config.fps)
        for _ in range(ticks):
            t0 = clock()
            tick = next(ticks_iter)
            t1 = clock()
            writer.flush()
            t2 = clock()
            cell.render_reference()
            t3 = clock()
            writer.write_tick(tick)
            t4 = clock()
            timing.step_s += t1 - t0
            timing.write_s += (t2 - t1) + (t4 - t3)
            timing.render_s += t3 - t2
        t0 = clock()
        writer.close()
        timing.write_s += clock() - t0
        return timing, len(cell.camera_names)


def image_bytes(path: Path) -> dict[str, float]:
    """Mean bytes per camera frame of the colour and the depth payloads."""
    from mcap.reader import make_reader

    sizes: dict[str, list[int]] = {"color": [], "depth": []}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if "/color/image_raw" in channel.topic:
                sizes["color"].append(len(message.data))
            elif "/depth/image_raw" in channel.topic:
                sizes["depth"].append(len(message.data))
    return {kind: statistics.mean(v) for kind, v in sizes.items()}


def colour_frames(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """(colour, depth metres) of every camera frame, in order."""
    with Recording(path) as rec:
        return [(synced[c].color, synced[c].depth_m) for synced in rec.frames() for c in sorted(synced.frames)]


def colour_error(raw_path: Path, compressed_path: Path) -> dict[str, float]:
    raw, compressed = colour_frames(raw_path), colour_frames(compressed_path)
    errors = [np.abs(c.astype(np.int16) - r.astype(np.int16)).mean() for (r, _), (c, _) in zip(raw, compressed)]
    depth_exact = all(np.array_equal(rd, cd, equal_nan=True) for (_, rd), (_, cd) in zip(raw, compressed))
    return {"color_mae_mean": round(float(np.mean(errors)), 3), "color_mae_max": round(float(np.max(errors)), 3),
            "depth_pixel_exact": depth_exact}


def quality_sweep(raw_path: Path, qualities: list[int]) -> dict[str, dict[str, float]]:
    """Per JPEG quality: bytes per colour frame and mean absolute error, over the raw frames."""
    frames = [color for color, _ in colour_frames(raw_path)]
    out = {}
    for q in qualities:
        sizes, errors = [], []
        for rgb in frames:
            data = encode_color_jpeg(rgb, q)
            back = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
            sizes.append(len(data))
            errors.append(np.abs(back.astype(np.int16) - rgb.astype(np.int16)).mean())
        out[str(q)] = {"color_bytes_per_frame": round(float(np.mean(sizes))), "color_mae": round(float(np.mean(errors)), 3)}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--transports", default="compressed,raw", help="comma-separated: compressed, raw")
    parser.add_argument("--jpeg-quality", type=int, default=DEFAULT_JPEG_QUALITY)
    parser.add_argument("--jpeg-qualities", default="70,80,85,90,95", help="the colour sweep (size and error)")
    parser.add_argument("--profile", action="store_true", help="cProfile one compressed recording; top functions to stderr")
    args = parser.parse_args()

    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    factory = CellFactory("sorting", SortingCellConfig(width=args.width, height=args.height, fps=args.fps))
    transports = args.transports.split(",")
    ticks = int(round(args.seconds * args.fps))
    minutes = ticks / args.fps / 60
    t0 = time.perf_counter()  # started before timing: a batch's worker starts it once for all its episodes
    _encoding_process().submit([(np.zeros((2, 2, 3), np.uint8), np.zeros((2, 2), np.uint16))], 90).result()
    encoder_start_s = time.perf_counter() - t0
    timings: dict[str, list[Timing]] = {t: [] for t in transports}
    result: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {t: Path(tmp) / f"{t}.mcap" for t in transports}
        for repeat in range(args.repeats):
            for t in transports[repeat % len(transports):] + transports[: repeat % len(transports)]:
                paths[t].unlink(missing_ok=True)
                timing, cameras = time_interleaved(factory, args.seed, ticks, paths[t], t, args.jpeg_quality)
                timings[t].append(timing)
        for t in transports:
            result[f"overhead_{t}"] = round(statistics.median(x.overhead for x in timings[t]), 4)
            result[f"overhead_{t}_repeats"] = [round(x.overhead, 4) for x in timings[t]]
            result[f"step_ms_per_tick_{t}"] = round(1000 * statistics.median(x.step_s for x in timings[t]) / ticks, 1)
            result[f"write_ms_per_tick_{t}"] = round(1000 * statistics.median(x.write_s for x in timings[t]) / ticks, 2)
            size = paths[t].stat().st_size
            result[f"file_mb_per_minute_{t}"] = round(size / minutes / 1e6, 1)
            result[f"file_bytes_per_camera_frame_{t}"] = round(size / (ticks * cameras))
            result.update({f"{kind}_bytes_per_camera_frame_{t}": round(v) for kind, v in image_bytes(paths[t]).items()})
        every = [x for t in transports for x in timings[t]]
        result["render_ms_per_tick"] = round(1000 * statistics.median(x.render_s for x in every) / ticks, 1)
        if {"compressed", "raw"} <= set(transports):
            result["size_ratio_compressed_to_raw"] = round(paths["compressed"].stat().st_size / paths["raw"].stat().st_size, 4)
            result.update(colour_error(paths["raw"], paths["compressed"]))
            result["jpeg_sweep"] = quality_sweep(paths["raw"], [int(q) for q in args.jpeg_qualities.split(",")])
        if args.profile:
            profiler = cProfile.Profile()
            profiler.enable()
            record_episode(factory, args.seed, args.seconds, Path(tmp) / "profile.mcap", image_transport="compressed")
            profiler.disable()
            pstats.Stats(profiler, stream=sys.stderr).sort_stats("cumulative").print_stats(30)
    result.update(
        benchmark="recording", width=args.width, height=args.height, fps=args.fps, cameras=cameras, ticks=ticks,
        repeats=args.repeats, jpeg_quality=args.jpeg_quality, compression="lz4", budget=0.25, size_target=0.125,
        encoder_start_s=round(encoder_start_s, 2), load_average=[round(x, 2) for x in os.getloadavg()],
    )
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
