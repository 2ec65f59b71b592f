"""Dec-AIRL on a dataset extracted from recordings against the same learner on the
ground-truth steps of the same episodes (issue 11's figure on extracted data).

    .venv/bin/python tools/bench_dec_airl_extracted.py RECORDINGS... [--detector classical]
        [--labeler sanet] [--jobs 2] [--seeds 0,1] [--learner dec-airl]

1. `hrcdata extract`'s pipeline on RECORDINGS (perception with `--detector`, the
   `--labeler`, the step rule): the extracted sorting-team dataset, noisy and occluded;
2. the ground-truth trajectories of the same recordings through the same step rule
   (`extraction.groundtruth_episode`): the reference;
3. the team learner with its defaults on each (`TeamDemonstrations.from_dataset`: the
   agents' own decisions joined by stamp, joint steps with an occluded agent left out
   and counted), over `--seeds`. LBA per agent against the expert policy (the same
   183 joint states for both datasets), and the joint-pair counts.
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+", type=Path)
    parser.add_argument("--detector", choices=("classical", "centernet"), default="classical")
    parser.add_argument("--labeler", choices=("sanet", "rules"), default="sanet")
    parser.add_argument("--learner", default="dec-airl")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seeds", default="0")
    args = parser.parse_args(argv)

    import torch

    from hrcdata.extraction import Pipeline, PipelineOptions, extract_batch, groundtruth_episode, to_dataset
    from hrcdata.irl.team_data import TeamDemonstrations
    from hrcdata.irl.team_learners import make_team_learner

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    batch = extract_batch(args.recordings, Pipeline(perception="detector", labeler=args.labeler,
                                                    options=PipelineOptions(detector=args.detector)), jobs=args.jobs)
    if batch.failures:
        print(f"failed: {batch.failures}", file=sys.stderr)
    extract_s = time.perf_counter() - t0
    datasets = {"extracted": to_dataset(batch.episodes, {}),
                "ground_truth": to_dataset([groundtruth_episode(e.path) for e in batch.episodes], {})}
    result = {"benchmark": "dec_airl_extracted", "learner": args.learner, "detector": args.detector,
              "labeler": args.labeler, "recordings": len(batch.episodes), "extract_s": round(extract_s, 1)}
    for name, ds in datasets.items():
        demos = TeamDemonstrations.from_dataset(ds, where=name)
        runs = []
        for seed in (int(s) for s in args.seeds.split(",")):
            t1 = time.perf_counter()
            model = make_team_learner(args.learner, seed=seed).fit(demos)
            runs.append({"seed": seed, "lba_robot": model.metrics_["robot"]["lba"],
                         "lba_human": model.metrics_["human"]["lba"], "fit_s": round(time.perf_counter() - t1, 1)})
        result[name] = {"counts": demos.counts, "runs": runs,
                        "lba_robot_mean": round(float(np.mean([r["lba_robot"] for r in runs])), 4),
                        "lba_human_mean": round(float(np.mean([r["lba_human"] for r in runs])), 4)}
    print(json.dumps(result, sort_keys=True, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
