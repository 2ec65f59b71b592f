"""What the sorting cell's cameras see, per camera, over rendered episodes; prints one JSON line.

    nice .venv/bin/python tools/bench_cell.py                       # 3 episodes of 10 s at 640x480
    nice .venv/bin/python tools/bench_cell.py --png frames/         # + a few frames as PNG

Figures (all from the recorded ground truth unless said otherwise):
- onion size per camera: the larger side of the truth box of each visible onion that is
  at least 80 % visible (pixels / the area of its mesh projected through K and D), in
  pixels: median, 5th and 95th percentile; "onion_in_zone_px": the same for onions on
  the belt in the work area of the agent a side camera faces (the projected mesh's box,
  whether or not something hides it: what the camera would see);
- blemish size: the equivalent diameter 2·sqrt(n/pi) of the visible blemish pixels n of
  every onion whose blemish the truth calls visible, and "blemish_facing_px": the
  projected blemish patch's larger side for blemishes that face the camera (cos > 0.7);
- share of frames in which the robot, the human, the glove and the gripper are visible
  (any pixel) and, for the agents, wholly in frame (every keypoint inside the image);
- passer-by crossings (stretches of frames with passer-by pixels in a side camera) and
  lamp switches per episode;
- depth noise against distance: the D435-like model on fronto-parallel planes at the
  cameras' focal length, RMS error over the central 80 % of the image (Intel's method),
  against the D400-series datasheet's "RMS error <= 2 % at 2 m" (Intel RealSense D400
  Series Product Family Datasheet, document 337029, depth quality specification);
- the recording overhead over bare rendering with every model on (the interleaved
  measurement of tools/bench_recording.py, one short lz4 episode).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import trimesh

from hrcdata.geometry import invert_transform, quat_to_matrix
from hrcdata.sim.cells import CellFactory
from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig
from hrcdata.sim.depth import DepthDegrader
from hrcdata.sim.lens import project_points
from hrcdata.tasks.sorting.regions import REGIONS

FACING = {"cam_robot": "human", "cam_human": "robot"}
D435_RMS_AT_2M = 0.02  # fraction of z, datasheet upper bound


def percentiles(values) -> dict:
    if not len(values):
        return {"n": 0}
    p5, p50, p95 = np.percentile(values, [5, 50, 95])
    return {"median": round(float(p50), 1), "p5": round(float(p5), 1), "p95": round(float(p95), 1), "n": len(values)}


def projected(points_world, cam, T_camera_world) -> np.ndarray:
    p = points_world @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
    return project_points(p, cam.intrinsics.K, cam.intrinsics.distortion)


def episode_figures(config: SortingCellConfig, seed: int, seconds: float, png: Path | None) -> dict:
    out = {name: {"onion": [], "onion_in_zone": [], "blemish": [], "blemish_facing": [],
                  "visible": {k: 0 for k in ("robot", "human", "glove", "gripper")},
                  "in_frame": {"robot": 0, "human": 0}} for name in ("cam_robot", "cam_human", "cam_overhead")}
    crossing, lamp, frames = [], [], 0
    with SortingCell(config, seed=seed) as cell:
        patches = {o.index: np.asarray(trimesh.load(o.shape.blemish_path, force="mesh").vertices)
                   for o in cell.onions if o.shape.blemished}
        bodies = {o.index: o for o in cell.onions}
        saved = []
        for k, tick in enumerate(cell.run(seconds)):
            frames += 1
            truth = tick.groundtruth
            objects = {o["id"]: o for o in truth["objects"]}
            lamp.append(truth["lighting"]["lamp_on"])
            crossing.append(any(truth["cameras"][c]["passerby_pixel_fraction"] > 0 for c in FACING))
            for name, cam_truth in truth["cameras"].items():
                cam = cell.cameras[name]
                T = invert_transform(np.asarray(cam_truth["T_world_camera"]))
                fig = out[name]
                for group in fig["visible"]:
                    fig["visible"][group] += cam_truth["bodies"][group]["visible"]
                for group in fig["in_frame"]:
                    fig["in_frame"][group] += cam_truth["bodies"][group]["keypoints_in_frame"] == 1.0
                for seen in cam_truth["objects"]:
                    o = objects[seen["id"]]
                    onion = bodies[o["body"]]
                    R = quat_to_matrix(o["orientation_xyzw"])
                    position = np.asarray(o["position"])
                    uv = projected(onion.shape.vertices @ R.T + position, cam, T)
                    if seen["visible"]:
                        area = cv2.contourArea(cv2.convexHull(np.round(uv * 8).astype(np.int32))) / 64.0
                        if seen["pixels"] >= 0.8 * area:
                            u0, v0, u1, v1 = seen["box"]
                            fig["onion"].append(max(u1 - u0, v1 - v0) + 1)
                    if seen["blemish_visible"]:
                        fig["blemish"].append(2 * np.sqrt(seen["blemish_pixels"] / np.pi))
                    agent = FACING.get(name)
                    if agent and o["status"] in ("on_belt", "returned_to_belt"):
                        lay = REGIONS[agent]
                        if lay.pick_x[0] <= position[0] <= lay.pick_x[1] and lay.zone_y[0] <= position[1] <= lay.zone_y[1]:
                            fig["onion_in_zone"].append(float(np.ptp(uv, axis=0).max()))
                    if o["blemished"] and not o["status"].endswith("_bin") and abs(position[0]) < 0.9:
                        d = R @ np.asarray(o["blemish_direction"])
                        to_camera = cam.T_world_camera[:3, 3] - position
                        if d @ to_camera / np.linalg.norm(to_camera) > 0.7:
                            fig["blemish_facing"].append(float(np.ptp(projected(patches[o["body"]] @ R.T + position,
                                                                                cam, T), axis=0).max()))
            if png is not None and k % max(1, int(seconds * config.fps) // 4) == 0:
                saved.append((k, np.hstack([tick.cameras[n].color for n in cell.camera_names])))
        if png is not None:
            png.mkdir(parents=True, exist_ok=True)
            for k, image in saved:
                cv2.imwrite(str(png / f"seed{seed}_t{k / config.fps:05.1f}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    crossings = sum(1 for a, b in zip([False] + crossing, crossing) if b and not a)
    switches = sum(1 for a, b in zip(lamp, lamp[1:]) if a != b)
    return {"cameras": out, "frames": frames, "crossings": crossings, "switches": switches}


def depth_noise(config: SortingCellConfig, fx: float) -> list[dict]:
    """RMS error of the depth model on fronto-parallel planes, central 80 % of the image."""
    h, w = config.height, config.width
    degrader = DepthDegrader(config.depth, h, w, seed=0, fx=fx)
    roi = (slice(int(0.1 * h), int(0.9 * h)), slice(int(0.1 * w), int(0.9 * w)))
    rows = []
    for z in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0):
        frames = [degrader(np.full((h, w), z, np.float32))[roi].astype(float) for _ in range(5)]
        values = np.concatenate([f[f > 0] for f in frames]) / 1000.0
        fill = float(np.mean([np.mean(f > 0) for f in frames]))
        rms = float(np.sqrt(np.mean((values - z) ** 2))) if len(values) else float("nan")
        rows.append({"z_m": z, "rms_mm": round(1000 * rms, 1), "rms_percent": round(100 * rms / z, 2),
                     "model_percent": round(100 * config.depth.rms_error_m(z) / z, 2), "fill_rate": round(fill, 3)})
    return rows


def recording_overhead(config: SortingCellConfig, seconds: float) -> dict:
    spec = importlib.util.spec_from_file_location("bench_recording", Path(__file__).with_name("bench_recording.py"))
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench  # its dataclasses look their module up
    spec.loader.exec_module(bench)
    with tempfile.TemporaryDirectory() as tmp:
        timing, _ = bench.time_interleaved(CellFactory("sorting", config), 0, int(round(seconds * config.fps)),
                                           Path(tmp) / "e.mcap", "lz4")
    return {"overhead_lz4": round(timing.overhead, 4), "render_ms_per_tick": round(1000 * timing.render_s / (seconds * config.fps), 1)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--overhead-seconds", type=float, default=3.0)
    parser.add_argument("--png", type=Path, default=None, help="save a few frames of each episode here")
    args = parser.parse_args()

    load_before = [round(x, 2) for x in os.getloadavg()]
    config = SortingCellConfig(width=args.width, height=args.height)
    episodes = [episode_figures(config, args.seed + k, args.seconds, args.png) for k in range(args.episodes)]
    result: dict = {"benchmark": "cell", "width": args.width, "height": args.height, "episodes": args.episodes,
                    "seconds": args.seconds, "cameras": {}}
    frames = sum(e["frames"] for e in episodes)
    for name in episodes[0]["cameras"]:
        merged = {key: sum((e["cameras"][name][key] for e in episodes), []) for key in
                  ("onion", "onion_in_zone", "blemish", "blemish_facing")}
        result["cameras"][name] = {
            "onion_px": percentiles(merged["onion"]), "onion_in_zone_px": percentiles(merged["onion_in_zone"]),
            "blemish_px": percentiles(merged["blemish"]), "blemish_facing_px": percentiles(merged["blemish_facing"]),
            "visible_share": {g: round(sum(e["cameras"][name]["visible"][g] for e in episodes) / frames, 3)
                              for g in ("robot", "human", "glove", "gripper")},
            "in_frame_share": {g: round(sum(e["cameras"][name]["in_frame"][g] for e in episodes) / frames, 3)
                               for g in ("robot", "human")},
        }
    result["passerby_crossings_per_episode"] = [e["crossings"] for e in episodes]
    result["lamp_switches_per_episode"] = [e["switches"] for e in episodes]
    with SortingCell(SortingCellConfig(width=args.width, height=args.height), seed=0) as cell:
        fx = cell.cameras["cam_robot"].render_intrinsics.fx
    result["depth_noise"] = depth_noise(config, fx)
    at_2m = next(r for r in result["depth_noise"] if r["z_m"] == 2.0)["rms_percent"]
    result["depth_rms_at_2m_percent"] = at_2m
    result["d435_datasheet_rms_at_2m_percent"] = 100 * D435_RMS_AT_2M
    result["depth_rms_at_2m_over_datasheet"] = round(at_2m / (100 * D435_RMS_AT_2M), 3)
    result.update(recording_overhead(config, args.overhead_seconds))
    result["load_average_before"] = load_before
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
