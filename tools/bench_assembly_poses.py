"""Benchmark: part poses from AprilTags in the assembly cell against the ground truth.

    .venv/bin/python tools/bench_assembly_poses.py [--seeds 7300-7319] [--width 640 --height 480]
        [--rig-seed 0] [--calibration CALIB.yaml]

For every seed, an assembly cell (`hrcdata.sim.cells.assembly`, its default D435-grade
rig: noise, blur, lens distortion, mount errors) is set to a stage of the assembly the
seed draws (k of the four supports and legs at their goal poses on the base, in the
task's order; the others in stock, where the seed's jitter put them), one frame is
rendered, and in every camera `hrcdata.perception.apriltags` detects the tags and
estimates each part's pose from all of its visible tags (pycolmap's LO-RANSAC and
refinement, then the depth refinement), with nothing of the truth but the image,
depth, camera_info and the tag layout.

Errors against /groundtruth's part poses: in each camera's frame (the true camera
pose), and in the robot base frame through (a) the true camera poses (a perfect
calibration: what perception adds), (b) the rig's published /tf_static (its mount
errors of 4 mm and 1°, uncalibrated) and, with --calibration, (c) that calibration
YAML's T_base_camera (what `hrcdata calibrate hand-eye` made of `hrcdata record
calibration --rig assembly-cell` with the same --rig-seed; each entry is checked to be
that camera's, as perception checks it, and its intrinsics, the calibration
recording's camera_info, are the ones the poses are estimated with). Prints one JSON
line: medians and 90th percentiles of position (mm) and rotation (°) per camera and
overall, with and without the depth refinement, and the share of parts a camera shows
(>= 200 px) that get a pose.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hrcdata.calibration.files import read_calibration
from hrcdata.geometry import invert_transform
from hrcdata.perception.apriltags import PartPoseConfig, TagDetector, estimate_part_poses, rotation_error_deg
from hrcdata.perception.tag_layout import TagLayout
from hrcdata.sim.cells.assembly.cell import AssemblyCell
from hrcdata.sim.cells.assembly.config import GOAL_POSES, AssemblyCellConfig

ORDER = ("support_1", "support_2", "leg_1", "leg_2")
MIN_PIXELS = 200


def seeds_arg(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def stats(values) -> dict:
    v = np.asarray(values, float)
    if not len(v):
        return {"n": 0}
    return {"n": int(len(v)), "median": round(float(np.median(v)), 2), "p90": round(float(np.percentile(v, 90)), 2)}


def per_camera_stats(errors: dict) -> dict:
    """{camera: {"position_mm": [...], "rotation_deg": [...]}} -> the stats of all cameras
    together ("all") and of each."""
    cameras = {c: {k: stats(v[k]) for k in ("position_mm", "rotation_deg")} for c, v in errors.items()}
    together = {k: stats([x for v in errors.values() for x in v[k]]) for k in ("position_mm", "rotation_deg")}
    return {"all": together, **cameras}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="7300-7319")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--rig-seed", type=int, default=0, help="the rig's lenses and mount errors (as record assembly)")
    ap.add_argument("--calibration", default=None, metavar="CALIB.yaml",
                    help="also into the base frame through this calibration (of the same rig seed and image size)")
    args = ap.parse_args(argv)
    seeds = seeds_arg(args.seeds)
    config = AssemblyCellConfig(width=args.width, height=args.height, rig_seed=args.rig_seed)
    calibration = read_calibration(args.calibration) if args.calibration else None
    detector = TagDetector()
    variants = {"depth": PartPoseConfig(), "no_depth": PartPoseConfig(depth=False)}
    bases = ("true_camera_poses", "published_tf_static") + (("calibration",) if calibration else ())
    err = {v: {"camera": {}, "base": {b: {} for b in bases}} for v in variants}
    shown, posed = {}, {}
    t0 = time.perf_counter()
    for seed in seeds:
        rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
        with AssemblyCell(config, seed=seed) as cell:
            layout = TagLayout.from_dict(cell.tag_layout(), "the cell's tag layout")
            stage = int(rng.integers(0, len(ORDER) + 1))
            for name in ORDER[:stage]:
                cell.set_part_pose(name, GOAL_POSES[name], "placed")
            tick = cell.step()
            T_base_world = invert_transform(cell.T_world_base())
            truth = {p["id"]: np.asarray(p["T_world_part"]) for p in tick.groundtruth["parts"]}
            for name, frame in tick.cameras.items():
                cam_truth = tick.groundtruth["cameras"][name]
                T_world_cam = np.asarray(cam_truth["T_world_camera"])
                T_world_cam_pub = np.asarray(cam_truth["T_world_camera_published"])
                intrinsics = frame.intrinsics
                T_world_cam_by = {"true_camera_poses": T_world_cam, "published_tf_static": T_world_cam_pub}
                if calibration is not None:
                    entry = calibration.camera(name, frame.intrinsics)  # refused if another camera's
                    if entry.setup != "eye-to-hand":
                        raise SystemExit(f"{args.calibration}: camera {name!r} is not calibrated eye-to-hand")
                    intrinsics = entry.intrinsics or intrinsics
                    T_world_cam_by["calibration"] = invert_transform(T_base_world) @ entry.transform
                visible = {o["id"] for o in cam_truth["objects"] if o["pixels"] >= MIN_PIXELS}
                detections = detector.detect(frame.color)
                depth_m = frame.depth_mm.astype(float) / 1000.0
                for variant, pose_config in variants.items():
                    poses = estimate_part_poses(detections, layout, intrinsics, depth_m, pose_config)
                    per_cam = err[variant]["camera"].setdefault(name, {"position_mm": [], "rotation_deg": []})
                    for part, pose in poses.items():
                        T_true_cam = invert_transform(T_world_cam) @ truth[part]
                        per_cam["position_mm"].append(1000 * np.linalg.norm(pose.T_camera_part[:3, 3] - T_true_cam[:3, 3]))
                        per_cam["rotation_deg"].append(rotation_error_deg(pose.T_camera_part, T_true_cam))
                        T_true_base = T_base_world @ truth[part]
                        for key, T_wc in T_world_cam_by.items():
                            T_est_base = T_base_world @ T_wc @ pose.T_camera_part
                            per_base = err[variant]["base"][key].setdefault(name, {"position_mm": [], "rotation_deg": []})
                            per_base["position_mm"].append(1000 * np.linalg.norm(T_est_base[:3, 3] - T_true_base[:3, 3]))
                            per_base["rotation_deg"].append(rotation_error_deg(T_est_base, T_true_base))
                    if variant == "depth":
                        shown[name] = shown.get(name, 0) + len(visible)
                        posed[name] = posed.get(name, 0) + len(visible & set(poses))
    out = {"bench": "assembly_poses", "seeds": args.seeds, "size": f"{args.width}x{args.height}",
           "rig_seed": args.rig_seed, "calibration": args.calibration, "seconds": round(time.perf_counter() - t0, 1)}
    for variant, e in err.items():
        out[variant] = {"camera_frame": per_camera_stats(e["camera"]),
                        "base_frame": {b: per_camera_stats(by_camera) for b, by_camera in e["base"].items()}}
    out["posed_share"] = {c: round(posed[c] / shown[c], 3) if shown[c] else None for c in shown}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
