"""Benchmark: part poses from AprilTags in the assembly cell against the ground truth.

    .venv/bin/python tools/bench_assembly_poses.py [--seeds 7300-7319] [--width 640 --height 480]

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
calibration: what perception adds) and (b) the rig's published /tf_static (its mount
errors of 4 mm and 1°, uncalibrated). Prints one JSON line: medians and 90th
percentiles of position (mm) and rotation (°) per camera and overall, with and without
the depth refinement, and the share of parts a camera shows (>= 200 px) that get a pose.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hrcdata.geometry import invert_transform
from hrcdata.perception.apriltags import (PartPoseConfig, TagDetector, TagLayout, estimate_part_poses,
                                          rotation_error_deg)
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


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="7300-7319")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    args = ap.parse_args(argv)
    seeds = seeds_arg(args.seeds)
    config = AssemblyCellConfig(width=args.width, height=args.height)
    detector = TagDetector()
    variants = {"depth": PartPoseConfig(), "no_depth": PartPoseConfig(depth=False)}
    err = {v: {"camera": {}, "base_true": [], "base_published": []} for v in variants}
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
                visible = {o["id"] for o in cam_truth["objects"] if o["pixels"] >= MIN_PIXELS}
                detections = detector.detect(frame.color)
                depth_m = frame.depth_mm.astype(float) / 1000.0
                for variant, pose_config in variants.items():
                    poses = estimate_part_poses(detections, layout, frame.intrinsics, depth_m, pose_config)
                    per_cam = err[variant]["camera"].setdefault(name, {"position_mm": [], "rotation_deg": []})
                    for part, pose in poses.items():
                        T_true_cam = invert_transform(T_world_cam) @ truth[part]
                        per_cam["position_mm"].append(1000 * np.linalg.norm(pose.T_camera_part[:3, 3] - T_true_cam[:3, 3]))
                        per_cam["rotation_deg"].append(rotation_error_deg(pose.T_camera_part, T_true_cam))
                        T_true_base = T_base_world @ truth[part]
                        for key, T_wc in (("base_true", T_world_cam), ("base_published", T_world_cam_pub)):
                            T_est_base = T_base_world @ T_wc @ pose.T_camera_part
                            err[variant][key].append(1000 * np.linalg.norm(T_est_base[:3, 3] - T_true_base[:3, 3]))
                    if variant == "depth":
                        shown[name] = shown.get(name, 0) + len(visible)
                        posed[name] = posed.get(name, 0) + len(visible & set(poses))
    out = {"bench": "assembly_poses", "seeds": args.seeds, "size": f"{args.width}x{args.height}",
           "seconds": round(time.perf_counter() - t0, 1)}
    for variant, e in err.items():
        all_pos = [x for c in e["camera"].values() for x in c["position_mm"]]
        all_rot = [x for c in e["camera"].values() for x in c["rotation_deg"]]
        out[variant] = {
            "camera_frame": {"all": {"position_mm": stats(all_pos), "rotation_deg": stats(all_rot)},
                             **{c: {"position_mm": stats(v["position_mm"]), "rotation_deg": stats(v["rotation_deg"])}
                                for c, v in e["camera"].items()}},
            "base_frame_true_calibration_mm": stats(e["base_true"]),
            "base_frame_published_tf_static_mm": stats(e["base_published"]),
        }
    out["posed_share"] = {c: round(posed[c] / shown[c], 3) if shown[c] else None for c in shown}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
