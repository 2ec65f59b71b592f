"""Benchmark: the perception pipeline with a real detector on held-out recordings.

    .venv/bin/python tools/bench_perception.py [RECORDING.mcap ...] [--detector centernet,classical]
        [--weights W] [--episodes 1 --seconds 15 --seed 902 --width 640 --height 480] [--online]

Without recordings it records held-out sorting episodes first (one process, timed:
the renderer's rate in this run; --keep DIR keeps them), 6 passers-by a minute; with
recordings it times the renderer on a short recording of the same size made now.
Then, in this process:

1. perception (`perception.perceive_recording`: decode, detect, track,
   localise) over every camera, timed: camera frames per second on one core, and
   its ratio to the renderer's camera frames per second;
2. tracking on cam_robot and cam_human (the passer-by cameras) against the truth
   boxes of `detectors.labels` (slivers under 25 px ignored: frames where they are
   the only match neither count as miss nor as false positive), a new ground-truth id
   when the cell moves an onion from the belt's end back to its start; py-motmetrics,
   IoU 0.5: MOTA, IDF1, ID switches;
3. localisation of onions on the belt with the detector's boxes: every tracked
   detection whose box matches (IoU >= 0.5) a true onion on the belt at least 90 %
   unoccluded, localised by each ROI method (thesis, centre pixel, ROI median, ROI
   max) in the same loop, against /groundtruth/objects; once with the camera poses of
   /tf_static (the rig's published mounts, off by its mount errors) and once with a
   calibration holding the true poses (localisation alone, as after a perfect
   `hrcdata calibrate`); with --calibration CALIB.yaml (what `hrcdata record calibration`
   -> `hrcdata calibrate hand-eye` wrote for the same --rig-seed) a third time with its
   poses: the user's whole path.
The same steps run with the true boxes as detections (`tests/perception_inputs.
TruthDetector`: the detector's training labels) as the reference that separates the
tracker and the localisation from the detector. With --online every run is made a
second time with the online tracker alone (`perception.ONLINE_TRACKING`, the
tracking of before 2026-12-24's two stages), the reference in the same run. Prints one
JSON line.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from perception_inputs import TruthDetector  # noqa: E402
from perception_truth import ON_BELT, InstanceIds, project_objects, recording_arguments  # noqa: E402

from hrcdata.calibration.files import Calibration, CameraCalibration, read_calibration, write_calibration  # noqa: E402
from hrcdata.detectors.labels import frame_labels  # noqa: E402
from hrcdata.detectors.mot_metrics import FrameTracks, evaluate_tracking, iou_matrix  # noqa: E402
from hrcdata.geometry import transform_points  # noqa: E402
from hrcdata.perception.localisation import DepthROIConfig, depth_roi_point  # noqa: E402
from hrcdata.detectors import load_detector  # noqa: E402
from hrcdata.perception import ONLINE_TRACKING, PerceptionConfig, perceive_recording  # noqa: E402
from hrcdata.rigs import default_rig  # noqa: E402
from hrcdata.rigs.spec import Workspace  # noqa: E402
from hrcdata.recording.reader import Recording  # noqa: E402
from hrcdata.recording.streams import transform_between  # noqa: E402

BASE_FRAME = "panda_link0"
TRACKING_CAMERAS = ("cam_robot", "cam_human")
METHODS = {"thesis": DepthROIConfig(method="thesis"), "center": DepthROIConfig(method="center"),
           "median": DepthROIConfig(method="median"), "max": DepthROIConfig(method="max")}


def record(out: Path, args, episodes: int, seconds: float, seed: int) -> tuple[list[Path], float]:
    """Recordings, and the renderer's camera frames per second (one process)."""
    hrcdata = Path(sys.executable).with_name("hrcdata")
    start = time.perf_counter()
    subprocess.run([str(hrcdata), "record", "sorting", "--episodes", str(episodes), "--seconds", str(seconds),
                    "--seed", str(seed), "--width", str(args.width), "--height", str(args.height),
                    "--passerby-rate", "6", "--jobs", "1", "--quiet", "--out", str(out)], check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    paths = sorted(out.glob("*.mcap"))
    return paths, camera_frames(paths) / wall


def camera_frames(paths) -> int:
    n = 0
    for p in paths:
        with Recording(p) as rec:
            n += sum(int(rec.message_count(c.color) or 0) for c in rec.cameras)
    return n


def truth_of(path) -> tuple[dict, np.ndarray]:
    with Recording(path) as rec:
        by_stamp: dict[int, dict] = {}
        for gt in rec.groundtruth(["objects", "cameras"]):
            by_stamp.setdefault(gt.stamp_ns, {})[gt.key] = gt.data
        return by_stamp, transform_between(rec.static_transforms(), BASE_FRAME, "world")


def true_calibration(path, truth, T_base_world, out: Path) -> Path:
    first = truth[min(truth)]["cameras"]
    with Recording(path) as rec:
        intrinsics = dict(rec.intrinsics)
    cameras = {n: CameraCalibration("eye-to-hand", T_base_world @ np.asarray(c["T_world_camera"]), "truth",
                                    intrinsics=intrinsics[n]) for n, c in first.items()}
    return write_calibration(out, Calibration(BASE_FRAME, cameras))


def match(boxes_a, boxes_b, threshold=0.5) -> dict[int, int]:
    """Greedy IoU matching a -> b (IoU >= threshold)."""
    if not len(boxes_a) or not len(boxes_b):
        return {}
    iou = iou_matrix(boxes_a, boxes_b)
    out, used = {}, set()
    for flat in np.argsort(-iou, axis=None):
        i, j = np.unravel_index(flat, iou.shape)
        if iou[i, j] < threshold:
            break
        if i not in out and j not in used:
            out[int(i)] = int(j)
            used.add(int(j))
    return out


def tracking_frames(tracks, truth, camera: str, offset: int, exclude_bins: bool = False) -> list[FrameTracks]:
    """Per frame of `camera`: truth ids and boxes (slivers, and with `exclude_bins` the
    onions lying in the bins, dropped along with tracks that match only them), the
    tracker's ids and boxes."""
    instance = InstanceIds()
    rows = tracks[tracks["camera"] == camera]
    by_stamp = {s: g for s, g in rows.groupby("stamp_ns")}
    positions = None
    frames = []
    for stamp in sorted(truth):
        positions = {o["id"]: np.asarray(o["position"]) for o in truth[stamp]["objects"]}
        in_bin = {o["id"] for o in truth[stamp]["objects"] if o["status"].endswith("_bin")} if exclude_bins else set()
        labels = frame_labels(truth[stamp]["cameras"][camera])
        labels = type(labels)(labels.boxes, labels.classes, labels.ignore | np.isin(labels.object_ids, list(in_bin)),
                              labels.object_ids)
        g = by_stamp.get(stamp)
        t_ids = [] if g is None else list(offset + 500 + g["track_id"].to_numpy())
        t_boxes = np.empty((0, 4)) if g is None else g[["u0", "v0", "u1", "v1"]].to_numpy()
        ids = [offset + instance(oid, positions[oid]) if oid in positions else offset + 400
               for oid in labels.object_ids]
        # A tracked box on an ignored sliver is neither a hit nor a false positive.
        ignored = labels.boxes[labels.ignore]
        on_sliver = set(match(t_boxes, ignored).keys()) - set(match(t_boxes, labels.boxes[~labels.ignore]).keys())
        keep = [k for k in range(len(t_ids)) if k not in on_sliver]
        frames.append(FrameTracks([i for i, ig in zip(ids, labels.ignore) if not ig], labels.boxes[~labels.ignore],
                                  [t_ids[k] for k in keep], t_boxes[keep].reshape(-1, 4)))
    return frames


def localisation_errors(path, tracks, truth, poses: dict[str, np.ndarray], T_base_world) -> dict[str, list]:
    errors = {m: [] for m in METHODS}
    onion_rows = tracks[tracks["label"].str.startswith("onion")]
    by_key = {k: g for k, g in onion_rows.groupby(["camera", "stamp_ns"])}
    with Recording(path) as rec:
        for synced in rec.frames():
            gt = truth[synced.stamp_ns]
            for camera, frame in synced.frames.items():
                g = by_key.get((camera, frame.stamp_ns))
                if g is None:
                    continue
                objs = [o for o in project_objects(gt["objects"], gt["cameras"][camera], frame.depth_m)
                        if o.status in ON_BELT and o.visible_share >= 0.9 and o.depth_pixels >= 10]
                boxes = g[["u0", "v0", "u1", "v1"]].to_numpy()
                for i, j in match(boxes, np.array([o.box for o in objs]).reshape(-1, 4)).items():
                    p_true = transform_points(T_base_world, objs[j].position_world)
                    for name, config in METHODS.items():
                        p = transform_points(poses[camera], depth_roi_point(boxes[i], frame.depth_m, frame.intrinsics, config))
                        errors[name].append(float(np.linalg.norm(p - p_true)))
    return errors


def summary(values) -> dict:
    v = np.asarray(values, float)
    ok = v[np.isfinite(v)]
    if not len(ok):
        return {"n": int(len(v)), "median_m": None}
    return {"n": int(len(v)), "median_m": round(float(np.median(ok)), 5), "p90_m": round(float(np.percentile(ok, 90)), 5),
            "nan_share": round(float(np.mean(~np.isfinite(v))), 4)}


def measure(paths, make_detector, tmp: Path, calibrated: dict[str, np.ndarray] | None = None,
            config: PerceptionConfig = PerceptionConfig()) -> dict:
    """Tracking, localisation and perception speed of one detector over the recordings
    (`calibrated`: camera -> T_base_camera of a calibration file, localised with too)."""
    seq: dict[str, list] = {}
    no_bins: list = []
    errors_tf, errors_true = {m: [] for m in METHODS}, {m: [] for m in METHODS}
    errors_calibrated = {m: [] for m in METHODS}
    perceive_s, frames = 0.0, 0
    for k, path in enumerate(paths):
        truth, T_base_world = truth_of(path)
        calibration = true_calibration(path, truth, T_base_world, tmp / f"true_{k}.yaml")
        detector = make_detector(path)
        start = time.perf_counter()
        tracks = perceive_recording(path, detector, calibration=calibration, config=config)
        perceive_s += time.perf_counter() - start
        frames += camera_frames([path])
        for c, camera in enumerate(TRACKING_CAMERAS):
            seq.setdefault(camera, []).extend(tracking_frames(tracks, truth, camera, 1000 * (k * 2 + c)))
            no_bins.extend(tracking_frames(tracks, truth, camera, 1000 * (k * 2 + c), exclude_bins=True))
        with Recording(path) as rec:
            static = rec.static_transforms()
            published = {n: transform_between(static, BASE_FRAME, f"{n}_color_optical_frame") for n in rec.camera_names}
        first = truth[min(truth)]["cameras"]
        true_poses = {n: T_base_world @ np.asarray(c["T_world_camera"]) for n, c in first.items()}
        pose_sets = [(errors_tf, published), (errors_true, true_poses)]
        if calibrated is not None:
            pose_sets.append((errors_calibrated, calibrated))
        for into, poses in pose_sets:
            for m, v in localisation_errors(path, tracks, truth, poses, T_base_world).items():
                into[m].extend(v)
    out = {"tracking": {}}
    for camera, frames_ in [("all", [f for c in TRACKING_CAMERAS for f in seq[c]]), ("without_bins", no_bins),
                            *seq.items()]:
        m = evaluate_tracking(frames_)
        out["tracking"][camera] = {"mota": round(m["mota"], 4), "idf1": round(m["idf1"], 4),
                                   "id_switches": int(m["num_switches"]), "false_positives": int(m["num_false_positives"]),
                                   "misses": int(m["num_misses"]), "gt_boxes": int(m["num_objects"])}
    out["localisation_true_poses"] = {k: summary(v) for k, v in errors_true.items()}
    out["localisation_tf_static"] = {k: summary(v) for k, v in errors_tf.items()}
    if calibrated is not None:
        out["localisation_calibrated"] = {k: summary(v) for k, v in errors_calibrated.items()}
    out["perception_camera_fps_one_core"] = round(frames / perceive_s, 2)
    return out


def main():
    parser = recording_arguments(__doc__, episodes=1, seconds=15.0, seed=902)
    parser.add_argument("--detector", default="centernet,classical",
                        help="detectors to run, comma-separated (centernet, classical)")
    parser.add_argument("--weights", default=None, help="CenterNet weights, also those of the fused detector [default: the shipped ones]")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--render-seconds", type=float, default=10.0,
                        help="with RECORDINGS given: length of the recording that times the renderer")
    parser.add_argument("--no-blemish", action="store_true",
                        help="the detectors' own onion classes, without the shipped blemish classifier")
    parser.add_argument("--calibration", default=None,
                        help="a calibration YAML of the same rig (hrcdata calibrate hand-eye): localise with its poses too")
    parser.add_argument("--keep", default=None, help="copy the recordings made here into this folder")
    parser.add_argument("--workspace", default=None,
                        help="perceive's --workspace (a cell's name, FRAME:x0,x1,y0,y1,z0,z1 or none) [default: anywhere]")
    parser.add_argument("--online", action="store_true",
                        help="also each detector with the online tracker alone (`perception.ONLINE_TRACKING`: "
                             "no stitching, no tentative rows), the reference for the two-stage tracking")
    parser.add_argument("--classical", action="append", default=[], metavar="KNOB=VALUE",
                        help="also the classical detector with this ClassicalConfig knob changed (an int or a float), "
                             "as its own run in the same run: the reference for a change of a threshold (repeatable)")
    args = parser.parse_args()
    kinds = [k.strip() for k in args.detector.split(",") if k.strip()]
    detectors = {k: load_detector(k, args.weights if k in ("centernet", "fused") else None, not args.no_blemish) for k in kinds}
    for change in args.classical:
        knob, _, value = change.partition("=")
        detectors[f"classical[{change}]"] = load_detector("classical", None, not args.no_blemish,
                                                          **{knob: float(value) if "." in value else int(value)})
    calibrated = None
    if args.calibration:
        calibration = read_calibration(args.calibration)
        calibrated = {n: c.transform for n, c in calibration.cameras.items() if c.setup == "eye-to-hand"}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.recordings:  # the renderer's rate from a short recording made now
            paths = [Path(p) for p in args.recordings]
            _, render_fps = record(tmp / "ref", args, 1, args.render_seconds, args.seed + 1)
        else:
            paths, render_fps = record(tmp / "rec", args, args.episodes, args.seconds, args.seed)
            if args.keep:
                Path(args.keep).mkdir(parents=True, exist_ok=True)
                for p in paths:
                    shutil.copy2(p, Path(args.keep) / p.name)
        runs = {**{k: (lambda path, d=d: d) for k, d in detectors.items()}, "truth_boxes": TruthDetector}
        result = {"bench": "perception", "detectors": kinds, "recordings": len(paths),
                  "camera_frames": camera_frames(paths), "render_camera_fps_one_core": None if render_fps is None else round(render_fps, 2)}
        workspace = (None if args.workspace in (None, "none") else default_rig(args.workspace).workspace
                     if args.workspace == "sorting" else Workspace.parse(args.workspace))
        result["workspace"] = args.workspace
        configs = {name: PerceptionConfig(workspace=workspace) for name in runs}
        if args.online:
            for name in list(runs):
                runs[f"{name}_online"] = runs[name]
                configs[f"{name}_online"] = replace(ONLINE_TRACKING, workspace=workspace)
        for name, make in runs.items():
            result[name] = measure(paths, make, tmp, calibrated, configs[name])
            if render_fps is not None:
                result[name]["ratio_perception_to_render"] = round(result[name]["perception_camera_fps_one_core"] / render_fps, 3)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
