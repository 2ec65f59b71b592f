"""Benchmark: the detectors on held-out episodes, and perception throughput against the renderer.

    nice -n 10 .venv/bin/python tools/bench_detector.py [HELD_OUT.mcap ...] [--weights W] [--every 1]
        [--blemish shipped|W]

Without recordings it records 2 x 10 s held-out sorting episodes (seed 400, 640x480,
every default). On every camera frame (every `--every`-th synchronised frame) it runs
the learned detector (the shipped weights, or `--weights`) and the classical baseline
and scores both against the auto-labels (`hrcdata.detectors.evaluation`: pycocotools
AP@0.5 per class, blemish accuracy of matched onions, onion confusion). With
--blemish, both again with the blemish classifier on their onion boxes
(`detectors.blemish.ClassifiedDetector`; "shipped" for the shipped weights); without
it the detectors' own onion classes only.

Throughput, on one core (torch with one thread): perception per camera frame =
detect (the learned detector at perception's score threshold 0.3) + the tracker's
update (one `MultiObjectTracker` per camera) + depth-ROI localisation of every
detection; against the renderer's rate per core measured in the same run, interleaved:
every 10th frame the sorting cell (same size, same cameras) renders its reference
(`cell.render_reference()`: one bare `getCameraImage` per camera), so load changes hit
both. ratio = perception camera frames per second / rendered camera frames per second;
>= 1 means perception never bottlenecks dataset building. Prints one JSON line.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perception_truth import recording_arguments, recordings_or_record  # noqa: E402


def main() -> int:
    parser = recording_arguments(__doc__, episodes=2, seconds=10.0, seed=400)
    parser.add_argument("--weights", default=None, help="CenterNet weights [default: the shipped ones]")
    parser.add_argument("--every", type=int, default=1, help="use every n-th synchronised frame")
    parser.add_argument("--blemish", default=None,
                        help="also run both detectors with this blemish classifier ('shipped' or a weights file)")
    parser.add_argument("--fused", action="store_true", help="with --blemish: also the fused detector")
    parser.add_argument("--render-every", type=int, default=10, help="render the reference every n-th frame")
    args = parser.parse_args()

    import tempfile

    import torch

    torch.set_num_threads(1)
    from hrcdata.detectors.evaluation import DetectionTally
    from hrcdata.detectors.labels import labelled_frames
    from hrcdata.detectors.loading import DEFAULT_WEIGHTS, load_detector
    from hrcdata.detectors.tracking import MultiObjectTracker
    from hrcdata.perception.localisation import localise_boxes
    from hrcdata.recording import Recording
    from hrcdata.sim.cells import CellFactory
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    with tempfile.TemporaryDirectory() as tmp:
        paths = recordings_or_record(args.recordings, Path(tmp) / "heldout", args.seed, args.episodes, args.seconds)
        # name -> (the detector scored for AP, the one timed in perception)
        runs = {"centernet": (load_detector("centernet", args.weights, False, score_threshold=0.05),
                              load_detector("centernet", args.weights, False, score_threshold=0.3)),
                "classical": (load_detector("classical", None, False),) * 2}
        if args.blemish:
            blemish = True if args.blemish == "shipped" else args.blemish
            runs["centernet+blemish"] = (load_detector("centernet", args.weights, blemish, score_threshold=0.05),
                                         load_detector("centernet", args.weights, blemish, score_threshold=0.3))
            runs["classical+blemish"] = (load_detector("classical", None, blemish),) * 2
            if args.fused:
                runs["fused+blemish"] = (load_detector("fused", args.weights, blemish, score_threshold=0.05),
                                         load_detector("fused", args.weights, blemish, score_threshold=0.3))
        tallies = {name: DetectionTally() for name in runs}
        perception_s = {name: 0.0 for name in runs}
        with Recording(paths[0]) as rec:
            intrinsics = dict(rec.intrinsics)
            width, height = next(iter(intrinsics.values())).width, next(iter(intrinsics.values())).height
        factory = CellFactory("sorting", SortingCellConfig(width=width, height=height))
        render_s, rendered = 0.0, 0
        frames = 0
        with factory(0) as cell:
            cell.render_reference()  # warm-up: TinyRenderer builds its caches
            for path in paths:
                trackers = {name: {c: MultiObjectTracker() for c in intrinsics} for name in perception_s}
                for lf in labelled_frames(path, every=args.every):
                    k = intrinsics[lf.camera]
                    for name, (det, _) in runs.items():
                        dets = det.detect(lf.color, lf.depth_m)
                        tallies[name].add(lf.labels, dets, lf.color.shape[1], lf.color.shape[0])
                    for name, (_, det) in runs.items():
                        t0 = time.perf_counter()
                        dets = det.detect(lf.color, lf.depth_m)
                        trackers[name][lf.camera].update(dets, lf.stamp_ns, lf.color)
                        localise_boxes([d.box for d in dets], lf.depth_m, k, np.eye(4))
                        perception_s[name] += time.perf_counter() - t0
                    frames += 1
                    if frames % args.render_every == 0:
                        t0 = time.perf_counter()
                        cell.render_reference()
                        render_s += time.perf_counter() - t0
                        rendered += len(cell.camera_names)
        render_fps = rendered / render_s if render_s else float("nan")
        out = {"recordings": [Path(p).name for p in paths], "camera_frames": frames,
               "weights": str(args.weights or DEFAULT_WEIGHTS.name), "size": f"{width}x{height}",
               "renderer_camera_fps_per_core": round(render_fps, 3)}
        for name, tally in tallies.items():
            r = tally.result()
            fps = frames / perception_s[name]
            out[name] = {"ap50": {k: round(v, 4) for k, v in r["ap50"].items()}, "map50": round(r["map50"], 4),
                         "blemish_accuracy": round(r["blemish_accuracy"], 4),
                         "onion_recall_at_iou50": round(r["onion_recall_at_iou50"], 4),
                         "confusion": r["confusion"]["counts"], "true_boxes": r["true_boxes"],
                         "perception_camera_fps_per_core": round(fps, 3),
                         "perception_over_renderer": round(fps / render_fps, 3)}
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
