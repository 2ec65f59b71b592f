"""Benchmark: `hrcdata perceive` on the user's path, against the simulator's truth.

    .venv/bin/python tools/bench_perceive_truth.py --out runs/perceive-truth
        [--seed 9301 --seconds 20 --width 640 --height 480 --rig-seed 0] [--radius-m 0.03] [--min-pixels 25]

What a user does, through the CLI only: `hrcdata record calibration` (eye-to-hand, the
rig of --rig-seed), `hrcdata calibrate hand-eye`, `hrcdata record sorting` (an episode
no development run used, the same rig), then `hrcdata perceive --calibration CALIB`
twice in this run: with the rig's defaults (the recording's own rig: its workspace
drops what is localised outside the cell) and with `--workspace none` (perceive's
default before the rig, the reference). Existing recordings under --out are kept.

Against /groundtruth (never read by perceive), per run:
- precision: the share of onion rows (label onion_*, localised) within --radius-m of a
  true onion of that frame (base frame: the truth's world positions through
  /tf_static's world -> base, which holds no mount error);
- recall: of the true onions a camera sees in a frame (/groundtruth/cameras: visible,
  at least --min-pixels pixels), the share with a localised onion row of that camera
  and frame within --radius-m;
- scene recall: of the true onions at least one camera sees in a frame (as above), the
  share with a localised onion row of any camera in that frame within --radius-m (what
  the labelers read: one scene per frame, from every camera);
- median error: of the onion rows within --radius-m, the distance to the nearest true
  onion (and over every localised onion row, for reference).
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HRCDATA = os.environ.get("HRCDATA_CLI", str(Path(sys.executable).parent / "hrcdata"))


def _run(args: list[str]) -> None:
    print("+ hrcdata " + " ".join(args), file=sys.stderr, flush=True)
    subprocess.run([HRCDATA, *args], check=True)


def _truth(path: Path):
    """stamp -> (camera -> [(object id, pixels, visible)], object id -> world position), T_base_world."""
    from hrcdata.recording import Recording
    from hrcdata.recording.streams import transform_between

    by_stamp: dict[int, dict] = {}
    with Recording(path) as rec:
        for m in rec.groundtruth(["objects", "cameras"]):
            by_stamp.setdefault(m.stamp_ns, {})[m.key] = m.data
        static = rec.static_transforms()
        base = next(t.child for t in static if t.child.startswith("panda_link0"))
        T_base_world = transform_between(static, base, "world")
    return by_stamp, T_base_world


def _onions(objects) -> dict[str, np.ndarray]:
    items = objects.get("onions", objects) if isinstance(objects, dict) else objects
    return {o["id"]: np.asarray(o["position"], float) for o in items if str(o.get("id", "")).startswith("onion")}


def score(tracks_file: Path, recording: Path, radius_m: float, min_pixels: int) -> dict:
    import pandas as pd

    from hrcdata.geometry import transform_points

    tracks = pd.read_parquet(tracks_file)
    by_stamp, T_base_world = _truth(recording)
    onion_rows = tracks[tracks["label"].str.startswith("onion") & tracks[["x", "y", "z"]].notna().all(axis=1)]
    dist_all, near, found, seen = [], [], 0, 0
    for (stamp, camera), rows in onion_rows.groupby(["stamp_ns", "camera"]):
        truth = by_stamp.get(int(stamp), {})
        onions = _onions(truth.get("objects", []))
        if not onions:
            continue
        ids = list(onions)
        true_base = transform_points(T_base_world, np.stack([onions[i] for i in ids]))
        points = rows[["x", "y", "z"]].to_numpy(float)
        d = np.linalg.norm(points[:, None, :] - true_base[None, :, :], axis=2)
        dist_all.extend(d.min(axis=1).tolist())
    rows_by_frame = {k: v[["x", "y", "z"]].to_numpy(float) for k, v in onion_rows.groupby(["stamp_ns", "camera"])}
    rows_by_stamp = {int(k): v[["x", "y", "z"]].to_numpy(float) for k, v in onion_rows.groupby("stamp_ns")}
    cameras = sorted(set(tracks["camera"]))
    scene_seen, scene_found = 0, 0
    for stamp, truth in by_stamp.items():
        onions = _onions(truth.get("objects", []))
        in_view = set()
        for camera in cameras:
            view = truth.get("cameras", {}).get(camera, {})
            for obj in view.get("objects", []):
                oid = str(obj.get("id", ""))
                if not oid.startswith("onion") or not obj.get("visible") or obj.get("pixels", 0) < min_pixels:
                    continue
                if oid not in onions:
                    continue
                seen += 1
                in_view.add(oid)
                points = rows_by_frame.get((stamp, camera))
                if points is not None and len(points):
                    target = transform_points(T_base_world, onions[oid][None])[0]
                    if np.linalg.norm(points - target, axis=1).min() <= radius_m:
                        found += 1
        points = rows_by_stamp.get(int(stamp))
        for oid in in_view:
            scene_seen += 1
            target = transform_points(T_base_world, onions[oid][None])[0]
            if points is not None and np.linalg.norm(points - target, axis=1).min() <= radius_m:
                scene_found += 1
    dist_all = np.asarray(dist_all)
    near = dist_all[dist_all <= radius_m]
    return {"onion_rows": int(len(dist_all)), "precision": round(float(len(near) / len(dist_all)), 4) if len(dist_all) else None,
            "recall": round(found / seen, 4) if seen else None, "visible_onions": seen,
            "scene_recall": round(scene_found / scene_seen, 4) if scene_seen else None, "scene_onions": scene_seen,
            "median_error_mm": round(float(np.median(near)) * 1000, 2) if len(near) else None,
            "median_error_all_rows_mm": round(float(np.median(dist_all)) * 1000, 2) if len(dist_all) else None}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--seed", type=int, default=9301)
    p.add_argument("--seconds", type=float, default=20)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--rig-seed", type=int, default=0)
    p.add_argument("--radius-m", type=float, default=0.03)
    p.add_argument("--min-pixels", type=int, default=25)
    p.add_argument("--jobs", type=int, default=2)
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    size = ["--width", str(a.width), "--height", str(a.height), "--rig-seed", str(a.rig_seed)]
    calib_rec, calib = a.out / "calibration", a.out / "calib.yaml"
    if not calib_rec.exists():
        _run(["record", "calibration", *size, "--quiet", "--out", str(calib_rec)])
    if not calib.exists():
        _run(["calibrate", "hand-eye", str(next(calib_rec.glob("*.mcap"))), "--out", str(calib)])
    episode = a.out / "episode"
    if not episode.exists():
        _run(["record", "sorting", "--episodes", "1", "--seconds", str(a.seconds), "--seed", str(a.seed), *size,
              "--jobs", "1", "--quiet", "--out", str(episode)])
    recording = next(episode.glob("*.mcap"))
    result = {"bench": "perceive_truth", "seed": a.seed, "seconds": a.seconds, "size": f"{a.width}x{a.height}",
              "rig_seed": a.rig_seed, "radius_m": a.radius_m, "min_pixels": a.min_pixels, "runs": {}}
    for name, extra in (("rig_defaults", []), ("workspace_none", ["--workspace", "none"])):
        out = a.out / f"perceive-{name}"
        _run(["perceive", str(recording), "--calibration", str(calib), *extra, "--overwrite", "--jobs", str(a.jobs),
              "--quiet", "--out", str(out)])
        result["runs"][name] = score(out / "tracks.parquet", recording, a.radius_m, a.min_pixels)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
