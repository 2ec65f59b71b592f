"""The tracker alone: perception fed the detector's training labels (truth boxes) on
recordings, tracking scored per passer-by camera against the ground truth (the same
scoring as tools/bench_perception.py). Separates the tracker from the detector, for
developing the tracker on some episodes and reporting on others.

    .venv/bin/python tools/bench_tracker_truth_boxes.py det300/sorting_300_00{0,1,2,3}.mcap
    .venv/bin/python tools/bench_tracker_truth_boxes.py REC.mcap --config '{"size_std": 0.05}'

--config overrides fields of perception's `TrackerConfig` (JSON), --stitch those of its
`StitchConfig` (JSON, or "none": the tracker's ids as they are). Prints a markdown table (IDF1,
MOTA, ID switches per recording and camera; the mean IDF1) and one JSON line.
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

from hrcdata.detectors.mot_metrics import evaluate_tracking  # noqa: E402
from hrcdata.labelers.perception import PerceptionConfig, perceive_recording  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+")
    parser.add_argument("--config", default="{}", help="TrackerConfig fields to override, as JSON")
    parser.add_argument("--stitch", default="{}", help='StitchConfig fields to override, as JSON, or "none"')
    args = parser.parse_args()
    default = PerceptionConfig()
    stitch = None if args.stitch == "none" else dataclasses.replace(default.stitch, **json.loads(args.stitch))
    config = dataclasses.replace(default, tracker=dataclasses.replace(default.tracker, **json.loads(args.config)),
                                 stitch=stitch)
    rows = []
    for path in map(Path, args.recordings):
        truth, _ = truth_of(path)
        tracks = perceive_recording(path, TruthDetector(path), cameras=list(TRACKING_CAMERAS), config=config)
        for camera in TRACKING_CAMERAS:
            m = evaluate_tracking(tracking_frames(tracks, truth, camera, 0))
            rows.append({"recording": path.name, "camera": camera, "idf1": round(m["idf1"], 3),
                         "mota": round(m["mota"], 3), "id_switches": int(m["num_switches"])})
    print("| recording | camera | IDF1 | MOTA | ID switches |\n| --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['recording']} | {r['camera']} | {r['idf1']:.3f} | {r['mota']:.3f} | {r['id_switches']} |")
    mean = sum(r["idf1"] for r in rows) / len(rows)
    print(f"\nmean IDF1 {mean:.4f} over {len(rows)} sequences")
    print(json.dumps({"bench": "tracker_truth_boxes", "config": json.loads(args.config), "stitch": args.stitch, "rows": rows,
                      "mean_idf1": round(mean, 4)}))


if __name__ == "__main__":
    main()
