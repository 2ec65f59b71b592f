"""`hrcdata inspect` on a 30 s episode: .rrd size, and logging time per frame as a ratio
to reading the same recording with `Recording.frames()` in the same run.

    .venv/bin/python tools/bench_inspect.py [RECORDING] [--seconds 30] [--seed 3] [--repeats 2]

Without RECORDING, records one sorting episode (320x240, 10 Hz, 3 cameras) first.
Tracks for every camera are made from the ground truth (`perception_truth`: the true
onions in view, boxes of their projected spheres, centres in the base frame), so the
boxes and 3D points are part of what is timed. Interleaved and repeated (medians):
- read: `Recording.frames()` over every frame (decoded colour and depth): the reference;
- inspect: the whole `hrcdata inspect REC --tracks T --save X.rrd` path at the defaults
  (JPEG 95 colour, depth in metres, clouds of <= 5000 points per camera frame), file
  written, checked and renamed;
then, once each, the variants that show where the .rrd's bytes go: no clouds; raw
colour; no clouds and every 3rd frame.
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perception_truth import project_objects, read_groundtruth, recordings_or_record  # noqa: E402

from hrcdata.frames import WORLD_FRAME  # noqa: E402
from hrcdata.datasets.inspection import FrameOptions, Inspection, classify_inputs, log_inspection  # noqa: E402
from hrcdata.geometry import transform_points  # noqa: E402
from hrcdata.recording import Recording  # noqa: E402
from hrcdata.recording.streams import transform_between  # noqa: E402

BASE_FRAME = "panda_link0"


def read_frames(path: Path) -> int:
    with Recording(path) as rec:
        return sum(1 for _ in rec.frames())


def write_tracks(path: Path, out: Path) -> int:
    """tracks.parquet of every camera from the ground truth (module docstring)."""
    truth, blemished = read_groundtruth_with_depth(path)
    with Recording(path) as rec:
        T_base_world = transform_between(rec.static_transforms(), BASE_FRAME, WORLD_FRAME)
    rows = []
    for (stamp, camera), (objects, cam_truth, depth) in truth.items():
        for obj in project_objects(objects, cam_truth, depth):
            x, y, z = transform_points(T_base_world, obj.position_world)
            rows.append({"stamp_ns": stamp, "camera": camera, "track_id": int(obj.object_id.split("_")[-1]) + 1,
                         "label": "onion_blemished" if obj.object_id in blemished else "onion_good",
                         "score": 0.9, "u0": obj.box[0], "v0": obj.box[1], "u1": obj.box[2], "v1": obj.box[3],
                         "x": x, "y": y, "z": z, "frame": BASE_FRAME})
    pd.DataFrame(rows).astype({"stamp_ns": np.int64, "track_id": np.int64}).to_parquet(out, index=False)
    return len(rows)


def read_groundtruth_with_depth(path: Path) -> tuple[dict, set[str]]:
    """(stamp, camera) -> (objects, camera truth, depth) of every camera frame, and the
    ids of the blemished onions."""
    out, blemished = {}, set()
    with Recording(path) as rec:
        by_stamp = read_groundtruth(rec)
        for synced in rec.frames():
            gt = by_stamp[synced.stamp_ns]
            blemished |= {o["id"] for o in gt["objects"] if o["blemished"]}
            for camera, frame in synced.frames.items():
                out[(synced.stamp_ns, camera)] = (gt["objects"], gt["cameras"][camera], frame.depth_m)
    return out, blemished


def inspect_once(path: Path, tracks: Path | None, out: Path, options: FrameOptions) -> tuple[float, int]:
    start = time.perf_counter()
    inputs = classify_inputs([path], tracks=[tracks] if tracks else [])
    with Inspection.open(inputs, options) as inspection:
        summary = log_inspection(inspection, save=out)
    return time.perf_counter() - start, summary.recording.frames_logged


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", nargs="?")
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_inspect_"))
    path = recordings_or_record([args.recording] if args.recording else [], work / "rec", args.seed, 1, args.seconds)[0]
    tracks = work / "tracks.parquet"
    track_rows = write_tracks(path, tracks)
    read_frames(path)  # warm the page cache for both
    reads, inspects, frames = [], [], 0
    for k in range(args.repeats):
        start = time.perf_counter()
        frames = read_frames(path)
        reads.append(time.perf_counter() - start)
        seconds, logged = inspect_once(path, tracks, work / "full.rrd", FrameOptions())
        inspects.append(seconds)
    with Recording(path) as rec:
        cameras = len(rec.camera_names)
    sizes = {"full": (work / "full.rrd").stat().st_size}
    for name, options in (("no_clouds", FrameOptions(cloud_points=0)), ("raw_colour", FrameOptions(jpeg_quality=0)),
                          ("no_clouds_every_3", FrameOptions(cloud_points=0, every=3))):
        inspect_once(path, tracks, work / f"{name}.rrd", options)
        sizes[name] = (work / f"{name}.rrd").stat().st_size
    read_s, inspect_s = statistics.median(reads), statistics.median(inspects)
    mb = {k: round(v / 1e6, 1) for k, v in sizes.items()}
    print(json.dumps({
        "recording": str(path), "recording_mb": round(path.stat().st_size / 1e6, 1), "seconds": args.seconds,
        "frames": frames, "cameras": cameras, "track_rows": track_rows, "repeats": args.repeats,
        "read_s": round(read_s, 2), "inspect_s": round(inspect_s, 2),
        "read_ms_per_frame": round(1000 * read_s / frames, 1), "inspect_ms_per_frame": round(1000 * inspect_s / frames, 1),
        "ratio_inspect_to_read": round(inspect_s / read_s, 2),
        "rrd_mb": mb["full"], "rrd_mb_no_clouds": mb["no_clouds"], "rrd_mb_raw_colour": mb["raw_colour"],
        "rrd_mb_no_clouds_every_3": mb["no_clouds_every_3"],
        "clouds_mb": round(mb["full"] - mb["no_clouds"], 1),
    }))


if __name__ == "__main__":
    main()
