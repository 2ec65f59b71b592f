"""The tracker alone: perception fed the detector's training labels (truth boxes) on
recordings, tracking scored per passer-by camera against the ground truth (the same
scoring as tools/bench_perception.py). Separates the tracker from the detector, for
developing the tracker on some episodes and reporting on others; `--detector classical`
(or fused, centernet) feeds a real detector's boxes instead, to choose settings for the
whole perception on development episodes.

    .venv/bin/python tools/bench_tracker_truth_boxes.py det300/sorting_300_00{0,1,2,3}.mcap
    .venv/bin/python tools/bench_tracker_truth_boxes.py REC.mcap --config '{"size_std": 0.05}'
    .venv/bin/python tools/bench_tracker_truth_boxes.py REC.mcap --detector classical --stitch none
    .venv/bin/python tools/bench_tracker_truth_boxes.py REC.mcap --online   # the tracking of before

--config overrides fields of perception's `TrackerConfig` (JSON), --stitch those of its
`StitchConfig` (JSON, or "none": the tracker's ids as they are). Prints a markdown table (IDF1,
MOTA, ID switches per recording and camera; the mean IDF1 and the IDF1 of all sequences
pooled) and one JSON line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_perception import TRACKING_CAMERAS, tracking_frames, truth_of  # noqa: E402
from perception_inputs import TruthDetector  # noqa: E402

from hrcdata.detectors import load_detector  # noqa: E402
from hrcdata.detectors.mot_metrics import evaluate_tracking  # noqa: E402
from hrcdata.detectors.tracklets import StitchConfig  # noqa: E402
from hrcdata.perception import ONLINE_TRACKING, PerceptionConfig, perceive_recording  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+")
    parser.add_argument("--config", default="{}", help="TrackerConfig fields to override, as JSON")
    parser.add_argument("--stitch", default=None,
                        help='StitchConfig fields to override, as JSON, or "none" [default: the starting config\'s linking]')
    parser.add_argument("--online", action="store_true",
                        help="start from the online tracker alone (`perception.ONLINE_TRACKING`) instead of perception's default")
    parser.add_argument("--detector", default="truth", help="truth (the default: truth boxes), classical, fused, centernet")
    args = parser.parse_args()
    default = ONLINE_TRACKING if args.online else PerceptionConfig()
    if args.stitch is None:
        stitch = default.stitch
    elif args.stitch == "none":
        stitch = None
    else:
        stitch = dataclasses.replace(default.stitch or StitchConfig(), **json.loads(args.stitch))
    config = dataclasses.replace(default, tracker=dataclasses.replace(default.tracker, **json.loads(args.config)),
                                 stitch=stitch)
    detector = None if args.detector == "truth" else load_detector(args.detector)
    rows, pooled = [], []
    for k, path in enumerate(map(Path, args.recordings)):
        truth, _ = truth_of(path)
        tracks = perceive_recording(path, detector or TruthDetector(path), cameras=list(TRACKING_CAMERAS), config=config)
        for c, camera in enumerate(TRACKING_CAMERAS):
            frames = tracking_frames(tracks, truth, camera, 1000 * (2 * k + c))
            pooled += frames
            m = evaluate_tracking(frames)
            rows.append({"recording": path.name, "camera": camera, "idf1": round(m["idf1"], 3),
                         "mota": round(m["mota"], 3), "id_switches": int(m["num_switches"])})
    print("| recording | camera | IDF1 | MOTA | ID switches |\n| --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['recording']} | {r['camera']} | {r['idf1']:.3f} | {r['mota']:.3f} | {r['id_switches']} |")
    mean = sum(r["idf1"] for r in rows) / len(rows)
    whole = evaluate_tracking(pooled)
    print(f"\nmean IDF1 {mean:.4f} over {len(rows)} sequences; pooled IDF1 {whole['idf1']:.4f}, "
          f"ID switches {int(whole['num_switches'])}, misses {int(whole['num_misses'])}, "
          f"false positives {int(whole['num_false_positives'])}")
    print(json.dumps({"bench": "tracker_truth_boxes", "detector": args.detector, "online": args.online,
                      "config": json.loads(args.config),
                      "stitch": args.stitch, "rows": rows, "mean_idf1": round(mean, 4),
                      "pooled_idf1": round(whole["idf1"], 4)}))


if __name__ == "__main__":
    main()
