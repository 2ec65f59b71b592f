"""Benchmark: hand-eye accuracy of every method, both set-ups, with realistic corner noise.

    .venv/bin/python tools/bench_handeye.py [--poses 15] [--trials 10] [--corner-noise 0.3]

Each trial draws a calibration session with a known answer
(hrcdata.calibration.synthetic: eye-in-hand, a wrist camera 0.35-0.6 m from a board on
the table; eye-to-hand, a fixed camera 0.7-1.1 m from a board on the gripper) seen by a
640x480 camera with distortion, and observes the board two ways:
- "projected": ChArUco corners projected with OpenCV at the true pose plus Gaussian
  noise (--corner-noise px), then solvePnP;
- "rendered": the board rendered at that pose (hrcdata.calibration.charuco.render_board,
  with sensor noise 2 grey levels and 0.6 px blur), detected by cv2.aruco's
  CharucoDetector, then solvePnP: real detection error, no noise model.
The robot's poses carry 0.1 mm / 0.02 deg of noise (encoder repeatability). Prints
one JSON line: per set-up, observation kind and method, the median rotation (deg)
and translation (mm) error of the camera's extrinsic over the trials; the error of
what the residual ranking keeps (what `hrcdata calibrate hand-eye` writes); and the
ratio of the best method's rotation error to Tsai's (the classic) in the same run.

    .venv/bin/python tools/bench_handeye.py --recorded [--poses 15] [--fps 5] [--width 640 --height 480]

The recorded path instead: `hrcdata record calibration` for both set-ups (PyBullet,
the sorting cell's rig with its lens distortion and mount errors, the sensor models
on), then what `hrcdata calibrate hand-eye RECORDING` does (board detection in the
still frames, PnP with camera_info, /tf, every method), each camera's every method
against its true pose from /groundtruth/cameras: rotation (deg) and translation (mm)
error, and which method the left-out ranking keeps. --rig assembly-cell records the
assembly cell's rig instead (`record calibration --rig assembly-cell`).

    .venv/bin/python tools/bench_handeye.py --recorded --recording REC.mcap [--calibration CALIB.yaml]

scores a recording `hrcdata record calibration` wrote (its set-up and knobs from its
metadata) the same way and, with --calibration, each camera of the YAML `hrcdata
calibrate hand-eye REC.mcap` wrote against the same truth.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.calibration.charuco import BoardDetector, CharucoTarget, estimate_board_pose, project_corners, render_board
from hrcdata.calibration.handeye import METHODS, SETUPS, HandEyeData, PosePair, solve_all_methods
from hrcdata.calibration.synthetic import pose_error, synthetic_hand_eye_scene
from hrcdata.geometry import CameraIntrinsics, make_transform

CAMERA = CameraIntrinsics(640, 480, 615.0, 612.0, 321.3, 238.2, (-0.12, 0.05, 0.0008, -0.0004, 0.0))
TARGET = CharucoTarget()


def robot_noise(T: np.ndarray, rng) -> np.ndarray:
    turn = Rotation.from_rotvec(np.radians(0.02) * rng.normal(size=3) / np.sqrt(3)).as_matrix()
    return T @ make_transform(turn, rng.normal(scale=0.0001 / np.sqrt(3), size=3))


def observe(scene, kind: str, corner_noise: float, rng, detector: BoardDetector) -> HandEyeData:
    pairs = []
    for pair in scene.pairs:
        if kind == "projected":
            corners = project_corners(TARGET, CAMERA, pair.T_camera_target, corner_noise, rng)
        else:
            image = render_board(TARGET, CAMERA, pair.T_camera_target, background=120, noise_std=2.0, blur_sigma_px=0.6,
                                 rng=rng)
            corners = detector.detect(image)
        pose = estimate_board_pose(corners, CAMERA) if corners is not None else None
        if pose is not None:
            pairs.append(PosePair(robot_noise(pair.T_base_gripper, rng), pose.T_camera_target))
    return HandEyeData(scene.setup, tuple(pairs))


def recorded(args) -> dict:
    """The recorded calibration path, both set-ups (module docstring)."""
    import tempfile
    import time
    from pathlib import Path

    from hrcdata.recording.batch import record_episode
    from hrcdata.sim.cells import CellFactory, config_class
    from hrcdata.sim.cells.calibration.config import RIG_CELLS, SETUPS as CELL_SETUPS

    if args.recording:  # score a recording made by `hrcdata record calibration` (and the YAML made of it)
        import json as json_

        from hrcdata.recording.reader import Recording

        with Recording(args.recording) as recording:
            meta = recording.metadata.get("hrcdata", {})
        described = json_.loads(meta.get("config", "{}"))
        setup = described.get("setup", "eye-to-hand")
        rig = next((r for r, c in RIG_CELLS.items() if c == meta.get("cell")), None)
        return {"bench": "handeye_recorded", "recording": args.recording, "calibration": args.calibration, "rig": rig,
                "episode_seed": meta.get("seed"), **{k: described.get(k) for k in (
                    "poses", "width", "height", "fps", "move_seconds", "hold_frames", "rig_seed")},
                "setups": {setup: score_recording(Path(args.recording), setup, args.calibration)}}
    out = {"bench": "handeye_recorded", "rig": args.rig, "poses_per_camera": args.poses, "width": args.width,
           "height": args.height, "fps": args.fps, "move_seconds": args.move_seconds, "hold_frames": args.hold_frames,
           "rig_seed": args.rig_seed, "seed": args.seed, "image_transport": args.image_transport,
           "jpeg_quality": args.jpeg_quality, "setups": {}}
    cell = RIG_CELLS[args.rig]
    with tempfile.TemporaryDirectory(prefix="bench_handeye_") as tmp:
        for setup in args.setups or CELL_SETUPS:
            config = config_class(cell)(setup=setup, poses=args.poses, width=args.width, height=args.height,
                                        fps=args.fps, move_seconds=args.move_seconds, hold_frames=args.hold_frames,
                                        rig_seed=args.rig_seed)
            path = Path(tmp) / f"{setup}.mcap"
            t0 = time.perf_counter()
            stats = record_episode(CellFactory(cell, config), args.seed, config.seconds, path,
                                   image_transport=args.image_transport, jpeg_quality=args.jpeg_quality)
            t_record = time.perf_counter() - t0
            out["setups"][setup] = {"ticks": stats.ticks, "record_s": round(t_record, 1),
                                    **score_recording(path, setup)}
    return out


def score_recording(path, setup: str, calibration_yaml: str | None = None) -> dict:
    """What `hrcdata calibrate hand-eye` does on a calibration recording, every method of
    every camera against its true pose from /groundtruth/cameras; with `calibration_yaml`
    (a file `calibrate hand-eye` wrote of this recording) also each of its cameras."""
    import time

    from hrcdata.calibration.handeye import calibrate_hand_eye
    from hrcdata.calibration.recorded import hand_eye_data_from_recording, true_camera_extrinsic
    from hrcdata.cli.calibrate import board_target

    t0 = time.perf_counter()
    found = hand_eye_data_from_recording(path, board_target(setup, None, None, None, None))
    cameras = {}
    for name, cam in found.cameras.items():
        if cam.data is None:
            cameras[name] = {"note": cam.note}
            continue
        solution = calibrate_hand_eye(cam.data)
        _, truth = true_camera_extrinsic(path, name)
        table = {}
        for r in solution.results:
            rot, trans = pose_error(r.T_camera, truth)
            table[r.method] = {"rotation_deg": round(rot, 4), "translation_mm": round(trans * 1e3, 3),
                               "loo_reprojection_mrad": round(r.residuals.loo_reprojection_rms_mrad, 4)}
        best = solution.best.method
        cameras[name] = {"poses_with_board": cam.stations_seen, "rejected": cam.rejected, "methods": table,
                         "skipped": solution.skipped, "selected": best,
                         "selected_rotation_deg": table[best]["rotation_deg"],
                         "selected_translation_mm": table[best]["translation_mm"],
                         "ratio_selected_to_tsai_rotation": round(
                             table[best]["rotation_deg"] / table["tsai"]["rotation_deg"], 4)
                         if "tsai" in table else None}
    out = {"calibrate_s": round(time.perf_counter() - t0, 1), "still_poses": found.stations, "cameras": cameras}
    if calibration_yaml:
        from hrcdata.calibration.files import read_calibration
        from hrcdata.recording.reader import Recording

        calibration = read_calibration(calibration_yaml)
        with Recording(path) as recording:
            intrinsics = recording.intrinsics
        for name in sorted(calibration.cameras):
            entry = calibration.camera(name, intrinsics.get(name))
            _, truth = true_camera_extrinsic(path, name)
            rot, trans = pose_error(entry.transform, truth)
            cameras.setdefault(name, {})["yaml"] = {"method": entry.method, "rotation_deg": round(rot, 4),
                                                    "translation_mm": round(trans * 1e3, 3)}
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recorded", action="store_true", help="the recorded calibration path (module docstring)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--fps", type=float, default=5.0, help="recorded: frame rate of the run")
    parser.add_argument("--move-seconds", type=float, default=0.8, help="recorded: time of each move")
    parser.add_argument("--hold-frames", type=int, default=3, help="recorded: frames held at each pose")
    parser.add_argument("--rig-seed", type=int, default=0, help="recorded: the rig (lenses, mount errors)")
    parser.add_argument("--setups", nargs="+", choices=SETUPS, help="recorded: only these set-ups [default: both]")
    parser.add_argument("--rig", choices=("sorting-cell", "assembly-cell"), default="sorting-cell",
                        help="recorded: the rig calibrated (as `record calibration --rig`)")
    parser.add_argument("--recording", default=None, metavar="MCAP",
                        help="recorded: score this `record calibration` recording instead of recording one")
    parser.add_argument("--calibration", default=None, metavar="CALIB.yaml",
                        help="with --recording: also score this calibration YAML made of it (`calibrate hand-eye`)")
    parser.add_argument("--image-transport", choices=("compressed", "raw"), default="compressed",
                        help="recorded: how the images are written (as `record calibration --image-transport`)")
    parser.add_argument("--jpeg-quality", type=int, default=90, help="recorded: JPEG quality of compressed colour")
    parser.add_argument("--poses", type=int, default=15)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--corner-noise", type=float, default=0.3, help="px, for the projected corners")
    parser.add_argument("--rendered-trials", type=int, default=4, help="trials with rendered boards (slow: ~1 s a view)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.recorded:
        print(json.dumps(recorded(args)))
        return
    detector = BoardDetector(TARGET)
    out = {"bench": "handeye", "poses": args.poses, "corner_noise_px": args.corner_noise, "setups": {}}
    for setup in SETUPS:
        out["setups"][setup] = {}
        for kind, trials in (("projected", args.trials), ("rendered", args.rendered_trials)):
            errors = {m: [] for m in METHODS}
            selected, picked = [], []
            seen = []
            for trial in range(trials):
                rng = np.random.default_rng([args.seed, SETUPS.index(setup), trial])
                scene = synthetic_hand_eye_scene(setup, args.poses, seed=int(rng.integers(1 << 31)))
                data = observe(scene, kind, args.corner_noise, rng, detector)
                seen.append(len(data.pairs))
                results = solve_all_methods(data)
                for result in results:
                    errors[result.method].append(pose_error(result.T_camera, scene.X))
                # What `hrcdata calibrate hand-eye` would keep: the lowest residual.
                selected.append(pose_error(results[0].T_camera, scene.X))
                picked.append(results[0].method)
            table = {}
            for method, errs in errors.items():
                if errs:
                    e = np.array(errs)
                    table[method] = {"rotation_deg": round(float(np.median(e[:, 0])), 4),
                                     "translation_mm": round(float(np.median(e[:, 1])) * 1e3, 3)}
            best = min(table, key=lambda m: table[m]["rotation_deg"])
            sel = np.array(selected)
            out["setups"][setup][kind] = {"trials": trials, "views_with_board": int(np.sum(seen)), "methods": table,
                                          "selected_by_residual": sorted(set(picked)),
                                          "selected_rotation_deg": round(float(np.median(sel[:, 0])), 4),
                                          "selected_translation_mm": round(float(np.median(sel[:, 1])) * 1e3, 3),
                                          "best": best, "best_rotation_deg": table[best]["rotation_deg"],
                                          "best_translation_mm": table[best]["translation_mm"],
                                          "ratio_best_to_tsai_rotation": round(table[best]["rotation_deg"]
                                                                               / table["tsai"]["rotation_deg"], 4)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
