"""Benchmark: tracking onions through passer-by occlusions (MOTA, IDF1, ID switches).

    .venv/bin/python tools/bench_tracking.py [RECORDING.mcap ...] [--episodes 3 --seconds 40 --passerby-rate 6]

Until the learned detector lands, detections are simulated from ground truth
(tools/perception_truth.py): every onion the depth shows at least half unoccluded is
detected with probability 0.9 (0.5 when partly hidden), its box jittered by 1 px +
5 % of its size, its label flipped 10 % of the time; false positives arrive at 0.3 a
frame (random onion-sized boxes) plus one persistent clutter box per camera that fires
in 60 % of frames. The ground truth is the same visible onions with their true boxes
and ids (a new id when the cell moves an onion from the belt's end back to its
start). Scored on all onions in view and, separately, without those piled in the
bins. Runs on the two cameras passers-by walk in front of (cam_robot, cam_human),
one tracker per camera, and compares the tracker with two references in the same run:
without appearance, and SORT-like (a track dies after one missed frame, no
appearance). Prints one JSON line.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perception_truth import (InstanceIds, project_objects, read_groundtruth, recording_arguments,  # noqa: E402
                              recordings_or_record)

from hrcdata.detectors.mot_metrics import FrameTracks, evaluate_tracking  # noqa: E402
from hrcdata.detectors.tracking import Detection, MultiObjectTracker, TrackerConfig  # noqa: E402
from hrcdata.recording.reader import Recording  # noqa: E402

CAMERAS = ("cam_robot", "cam_human")
TRACKERS = {
    "ours": TrackerConfig(),
    "no_appearance": TrackerConfig(use_appearance=False),
    "sort_like": TrackerConfig(max_age_s=0.1, use_appearance=False),
}


def simulated_detections(visible, rng, width, height, clutter_box):
    dets = []
    for obj in visible:
        p_detect = 0.9 if obj.visible_share >= 0.8 else 0.5
        if rng.random() > p_detect:
            continue
        u0, v0, u1, v1 = obj.box
        w, h = (u1 - u0) * (1 + rng.normal(scale=0.05)), (v1 - v0) * (1 + rng.normal(scale=0.05))
        cu, cv = 0.5 * (u0 + u1) + rng.normal(), 0.5 * (v0 + v1) + rng.normal()
        label = "onion_good" if rng.random() < 0.9 else "onion_blemished"
        dets.append(Detection((cu - w / 2, cv - h / 2, cu + w / 2, cv + h / 2), float(rng.uniform(0.5, 1.0)), label))
    for _ in range(rng.poisson(0.3)):
        s = rng.uniform(9, 15)
        u, v = rng.uniform(0, width - s), rng.uniform(0, height - s)
        dets.append(Detection((u, v, u + s, v + s), float(rng.uniform(0.3, 0.7)), "onion_good"))
    if rng.random() < 0.6:
        jitter = rng.normal(size=4)
        dets.append(Detection(tuple(np.asarray(clutter_box) + jitter), float(rng.uniform(0.3, 0.6)), "glove"))
    rng.shuffle(dets)
    return dets


def measure(paths, seed: int, exclude_bins: bool = False) -> dict:
    sequences = {name: [] for name in TRACKERS}
    gaps = 0
    for k, path in enumerate(paths):
        with Recording(path) as rec:
            truth = read_groundtruth(rec)
            frames = list(rec.frames())
        for camera in CAMERAS:
            rng = np.random.default_rng([seed, k, CAMERAS.index(camera)])
            # Ids of different sequences must not meet in the one accumulator.
            offset = 1000 * (k * len(CAMERAS) + CAMERAS.index(camera))
            trackers = {name: MultiObjectTracker(config) for name, config in TRACKERS.items()}
            clutter = (rng.uniform(20, 280), rng.uniform(20, 200))
            clutter_box = (clutter[0], clutter[1], clutter[0] + 12, clutter[1] + 12)
            instance = InstanceIds()
            was_visible: set[int] = set()
            ever: set[int] = set()
            for synced in frames:
                frame = synced.frames[camera]
                gt = truth[synced.stamp_ns]
                objs = project_objects(gt["objects"], gt["cameras"][camera], frame.depth_m)
                # Instance ids of every object, seen or not, so a wrap while hidden counts.
                instances = {o.object_id: instance(o.object_id, o.position_world) for o in objs}
                visible = [o for o in objs if o.visible_share >= 0.5 and o.depth_pixels >= 5
                           and not (exclude_bins and o.status.endswith("_bin"))]
                ids = {instances[o.object_id] for o in visible}
                gaps += len((ids & ever) - was_visible)  # reappearances after being hidden
                ever |= ids
                was_visible = ids
                dets = simulated_detections(visible, rng, frame.intrinsics.width, frame.intrinsics.height, clutter_box)
                gt_ids = [offset + instances[o.object_id] for o in visible]
                gt_boxes = np.array([o.box for o in visible]).reshape(-1, 4)
                for name, tracker in trackers.items():
                    out = tracker.update(dets, synced.stamp_ns, frame.color)
                    sequences[name].append(FrameTracks(gt_ids, gt_boxes, [offset + 500 + o.track_id for o in out],
                                                       np.array([o.box for o in out]).reshape(-1, 4)))
    # One accumulator per tracker over all cameras and episodes (ids kept apart by the
    # sequence offset; a sequence's frames follow the last one's).
    results = {}
    for name, frames in sequences.items():
        m = evaluate_tracking(frames)
        results[name] = {"mota": round(m["mota"], 4), "idf1": round(m["idf1"], 4), "id_switches": int(m["num_switches"]),
                         "false_positives": int(m["num_false_positives"]), "misses": int(m["num_misses"]),
                         "gt_boxes": int(m["num_objects"])}
    return {"reappearances_after_occlusion": gaps, "trackers": results, "idf1": results["ours"]["idf1"],
            "ratio_idf1_ours_to_sort_like": round(results["ours"]["idf1"] / results["sort_like"]["idf1"], 3)}


def main():
    parser = recording_arguments(__doc__, episodes=3, seconds=40.0, seed=901)
    parser.add_argument("--passerby-rate", type=float, default=6.0, help="passers-by per minute when recording")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = recordings_or_record(args.recordings, Path(tmp), args.seed, args.episodes, args.seconds,
                                     ("--passerby-rate", str(args.passerby_rate)))
        # All onions in view, and without those lying piled in the bins (sorted already,
        # touching each other: boxes overlapping more than IoU 0.5 among themselves).
        print(json.dumps({"bench": "tracking", "recordings": len(paths), "cameras": list(CAMERAS),
                          "all_onions": measure(paths, seed=0),
                          "belt_and_hands": measure(paths, seed=0, exclude_bins=True)}))


if __name__ == "__main__":
    main()
