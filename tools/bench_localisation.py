"""Benchmark: 3D error of onions on the belt, thesis depth ROI against its baselines.

    .venv/bin/python tools/bench_localisation.py [RECORDING.mcap ...] [--episodes 2 --seconds 30 --seed 900]

Without recordings it records held-out sorting episodes first (`hrcdata record
sorting`, degraded depth: noise growing with z², edge/dark/speckle holes). For every
camera frame (every --stride-th) and every onion on the belt that the depth shows
unoccluded (tools/perception_truth.py), each method localises the onion from its box
(the projected ground-truth sphere, and the same box with detector-like noise: centre
and size jitter of 1 px + 5 % of the size) in the robot base frame through /tf_static,
and is compared with /groundtruth/objects. Prints one JSON line: median / p90 error per
method, NaN share, and the ratio of the thesis ROI's median to the centre pixel's.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perception_truth import (ON_BELT, project_objects, read_groundtruth, recording_arguments,  # noqa: E402
                              recordings_or_record)

from hrcdata.calibration.extrinsics import TransformTree  # noqa: E402
from hrcdata.frames import optical_frame  # noqa: E402
from hrcdata.geometry import transform_points  # noqa: E402
from hrcdata.perception.localisation import DepthROIConfig, depth_roi_point  # noqa: E402
from hrcdata.recording.reader import Recording  # noqa: E402

BASE_FRAME = "panda_link0"
METHODS = {
    "thesis": DepthROIConfig(method="thesis"),
    "thesis_no_surface_correction": DepthROIConfig(method="thesis", radius_m=0.0),
    "center": DepthROIConfig(method="center"),
    "median": DepthROIConfig(method="median"),
    "max": DepthROIConfig(method="max"),
}


def noisy_box(box, rng):
    u0, v0, u1, v1 = box
    w, h = u1 - u0, v1 - v0
    cu, cv = 0.5 * (u0 + u1) + rng.normal(scale=1.0), 0.5 * (v0 + v1) + rng.normal(scale=1.0)
    w, h = w * (1 + rng.normal(scale=0.05)), h * (1 + rng.normal(scale=0.05))
    return (cu - w / 2, cv - h / 2, cu + w / 2, cv + h / 2)


def measure(paths, stride: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    errors = {f"{m}/{b}": [] for m in METHODS for b in ("truth_box", "noisy_box")}
    per_camera: dict[str, list] = {}
    n_onions = 0
    for path in paths:
        with Recording(path) as rec:
            truth = read_groundtruth(rec)
            tree = TransformTree(rec.static_transforms(), source=f"{path} /tf_static")
            T_base_world = tree.lookup(BASE_FRAME, "world")
            for k, synced in enumerate(rec.frames()):
                if k % stride:
                    continue
                gt = truth[synced.stamp_ns]
                for camera, frame in synced.frames.items():
                    T_base_camera = tree.lookup(BASE_FRAME, optical_frame(camera))
                    for obj in project_objects(gt["objects"], gt["cameras"][camera], frame.depth_m):
                        if obj.status not in ON_BELT or not obj.visible_share >= 0.9 or obj.depth_pixels < 10:
                            continue
                        n_onions += 1
                        p_true = transform_points(T_base_world, obj.position_world)
                        boxes = {"truth_box": obj.box, "noisy_box": noisy_box(obj.box, rng)}
                        for name, config in METHODS.items():
                            for kind, box in boxes.items():
                                p = transform_points(T_base_camera, depth_roi_point(box, frame.depth_m, frame.intrinsics, config))
                                e = float(np.linalg.norm(p - p_true))
                                errors[f"{name}/{kind}"].append(e)
                                if name == "thesis" and kind == "truth_box":
                                    per_camera.setdefault(camera, []).append(e)

    def summary(values):
        v = np.asarray(values)
        ok = v[np.isfinite(v)]
        return {"median_m": round(float(np.median(ok)), 5), "p90_m": round(float(np.percentile(ok, 90)), 5),
                "nan_share": round(float(np.mean(~np.isfinite(v))), 4)}

    result = {"bench": "localisation", "onion_views": n_onions, "recordings": len(paths),
              "methods": {k: summary(v) for k, v in errors.items()},
              "thesis_median_by_camera_m": {c: round(float(np.nanmedian(v)), 5) for c, v in sorted(per_camera.items())}}
    m = result["methods"]
    result["ratio_thesis_to_center_median"] = round(m["thesis/truth_box"]["median_m"] / m["center/truth_box"]["median_m"], 3)
    result["thesis_median_m"] = m["thesis/truth_box"]["median_m"]
    result["thesis_noisy_box_median_m"] = m["thesis/noisy_box"]["median_m"]
    return result


def main():
    parser = recording_arguments(__doc__, episodes=2, seconds=30.0, seed=900)
    parser.add_argument("--stride", type=int, default=3, help="use every n-th frame")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = recordings_or_record(args.recordings, Path(tmp), args.seed, args.episodes, args.seconds)
        print(json.dumps(measure(paths, args.stride, seed=0)))


if __name__ == "__main__":
    main()
