"""Benchmark: the extracted steps' `occluded` flag against the cell's visibility truth.

    .venv/bin/python tools/bench_occlusion_flag.py --out runs/occlusion [--episodes 4 --seconds 40]
        [--seed 8300] [--width 320 --height 240] [--labeler sanet] [--jobs 2] [--min-pixels 20]
        [--record-args "--screen-camera cam_robot"] [--name DATASET] [--cameras deciding|facing] [RECORDINGS...]

Records `--episodes` episodes with `hrcdata record sorting` (the cell's defaults: every
episode has a passer-by who stops in front of a camera; `--record-args` adds options),
unless RECORDINGS are given; extracts them with `hrcdata extract --labeler LABELER`
(the shipped weights, the classical detector) and scores the dataset's `occluded` flag
against the visibility truth of the recordings (`hrcdata.extraction.occlusion_truth`:
a step is truly occluded when its agent's hand and held onion show fewer than
`--min-pixels` pixels in every camera that decides it, in every frame of the decision
at the step's middle frame). Prints one JSON line: per agent and pooled, steps,
flagged, truly occluded, TP / FP / FN, precision and recall; per agent, why each
wrongly flagged step's decision was not truly occluded (`false_positives`:
`occlusion_truth.WRONG_FLAG_CAUSES`); per true decision the share of the truly occluded
ones whose step is flagged; the wall times and the load
average. `--cameras facing` scores against the facing camera's view alone (a
diagnostic: the network's camera). Recordings and the dataset under --out are kept
(delete them to measure anew).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

HRCDATA = os.environ.get("HRCDATA_CLI", str(Path(sys.executable).parent / "hrcdata"))


def _run(args: list[str]) -> float:
    print("+ hrcdata " + " ".join(args), file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    subprocess.run([HRCDATA, *args], check=True)
    return time.perf_counter() - t0


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recordings", nargs="*", help="recordings to score (default: record them under --out)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--seconds", type=float, default=40.0)
    p.add_argument("--seed", type=int, default=8300)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--labeler", default="sanet")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--min-pixels", type=int, default=None)
    p.add_argument("--cameras", default="deciding", choices=("deciding", "facing"),
                   help="whose views the truth counts: the cameras that decide each agent (its facing and its "
                        "verdict camera), or, as a diagnostic, its facing camera only")
    p.add_argument("--record-args", default="", help="more `hrcdata record sorting` options, one string")
    p.add_argument("--extract-args", default="", help="more `hrcdata extract` options, one string")
    p.add_argument("--name", default=None, help="the dataset's folder under --out [default: dataset-LABELER]")
    a = p.parse_args(argv)
    from hrcdata.extraction.occlusion_truth import MIN_PIXELS, score_dataset

    load_before = os.getloadavg()
    times = {}
    recordings = [str(r) for r in a.recordings]
    if not recordings:
        folder = a.out / "recordings"
        if not folder.exists():
            times["record_s"] = _run(["record", "sorting", "--episodes", str(a.episodes), "--seconds", str(a.seconds),
                                      "--seed", str(a.seed), "--width", str(a.width), "--height", str(a.height),
                                      "--jobs", str(a.jobs), "--quiet", "--out", str(folder),
                                      *shlex.split(a.record_args)])
        recordings = sorted(str(f) for f in folder.glob("*.mcap"))
    dataset = a.out / (a.name or f"dataset-{a.labeler}")
    if not dataset.exists():
        times["extract_s"] = _run(["extract", *recordings, "--labeler", a.labeler, "--jobs", str(a.jobs), "--out",
                                   str(dataset), *shlex.split(a.extract_args)])
    scores = score_dataset(dataset, recordings, a.min_pixels if a.min_pixels is not None else MIN_PIXELS, a.cameras)
    result = {"recordings": recordings, "labeler": a.labeler, "record_args": a.record_args, **scores,
              **{k: round(v, 1) for k, v in times.items()},
              "load_before": [round(x, 2) for x in load_before], "load_after": [round(x, 2) for x in os.getloadavg()]}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
