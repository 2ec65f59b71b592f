"""Dec-AIRL on 25k expert joint pairs: LBA with the defaults, wall time to LBA >= 0.9,
and the discriminator/generator update-ratio sweep.

    nice python tools/bench_dec_airl.py                       # defaults, dec-airl vs central-airl
    nice python tools/bench_dec_airl.py --sweep 1,2,5,10,20   # disc_updates per generator iteration
    nice python tools/bench_dec_airl.py --threads 2           # torch threads per run
    nice python tools/bench_dec_airl.py --ablation --pairs 1000,25000 --seeds 0

``--ablation`` adds ``central-airl+interaction``: the centralised learner with the
interaction factors in its actors' input (``global_with_interaction``), to measure what
the MMDP state's lack of them does under a noisy view of the human.

Default mode: for each seed and data size, both learners train with their defaults on the first
250 episodes (25,000 joint pairs) of that seed's expert dataset; LBA is checked after
every iteration (its cost, < 1 ms, is inside the timings). Reported per learner: the
final LBA of both agents, the wall time and iteration at which both agents first
reach LBA >= 0.9 (the figure), and adverse interactions per episode beside the
scripted human with its prediction seen flipped at 0.3 (robot's interaction factor
sensed / inferred, ``team_metrics.execute``); the centralised learner, run in the same process
between the Dec-AIRL runs, is the same-run reference (``time_ratio_dec_to_central``).

Sweep mode: Dec-AIRL with ``disc_updates`` set to each value (everything else
default, ``--iterations`` each), iterations and wall time to LBA >= 0.9 and the final
LBA per value, mean over seeds; the reference is the default setting in the same run.

Prints one JSON line; the load average is recorded beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import numpy as np
import torch

from hrcdata.irl import team_metrics
from hrcdata.irl.dec_airl import AIRLConfig, CentralAIRL, DecAIRL
from hrcdata.irl.domains import sorting_team
from hrcdata.irl.team_experiments import prefix_demonstrations

TARGET = 0.9
FLIP = 0.3


class CentralAIRLWithInteraction(CentralAIRL):
    """Ablation: the centralised learner also sees both interaction factors."""

    name = "central-airl+interaction"
    actor_input = "global_with_interaction"


def train(cls, demos, config) -> dict:
    """Fit with LBA after every iteration; the first iteration with both agents >= TARGET."""
    reached = {}

    def watch(m):
        if not reached and min(m["lba_robot"], m["lba_human"]) >= TARGET:
            reached.update(iteration=m["iteration"], seconds=m["elapsed_s"])

    t0 = time.perf_counter()
    model = cls(config).fit(demos, progress=watch, log_every=1)
    fit_s = time.perf_counter() - t0
    O = sorting_team.observation_model(FLIP)
    sensed = team_metrics.execute(model.policies_, observation_model=O, seed=config.seed + 1)
    inferred = team_metrics.execute(model.policies_, observation_model=O, interaction="inferred", seed=config.seed + 1)
    return {"lba_robot": model.metrics_["robot"]["lba"], "lba_human": model.metrics_["human"]["lba"],
            "fit_s": fit_s, "iterations": model.n_iter_,
            "iteration_to_target": reached.get("iteration"), "seconds_to_target": reached.get("seconds"),
            "adverse_noisy_sensed": sensed["adverse_mean"], "adverse_noisy_inferred": inferred["adverse_mean"]}


def summary(runs: list[dict]) -> dict:
    out = {"runs": len(runs), "reached_target": sum(r["iteration_to_target"] is not None for r in runs)}
    for key in ("lba_robot", "lba_human", "fit_s", "adverse_noisy_sensed", "adverse_noisy_inferred"):
        out[key] = round(float(np.mean([r[key] for r in runs])), 4)
    out["lba_min"] = round(float(min(min(r["lba_robot"], r["lba_human"]) for r in runs)), 4)
    hit = [r for r in runs if r["iteration_to_target"] is not None]
    out["seconds_to_target"] = round(float(np.mean([r["seconds_to_target"] for r in hit])), 1) if hit else None
    out["seconds_to_target_max"] = round(float(max(r["seconds_to_target"] for r in hit)), 1) if hit else None
    out["iteration_to_target"] = round(float(np.mean([r["iteration_to_target"] for r in hit])), 1) if hit else None
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--pairs", default="25000", help="comma-separated data sizes (default mode)")
    parser.add_argument("--ablation", action="store_true", help="also run central-airl+interaction")
    parser.add_argument("--sweep", default=None, help="comma-separated disc_updates values")
    parser.add_argument("--iterations", type=int, default=None, help="per run (default: the learner's)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    seeds = [int(s) for s in args.seeds.split(",")]
    load_start = os.getloadavg()
    base = AIRLConfig() if args.iterations is None else AIRLConfig(iterations=args.iterations)
    sizes = [int(p) for p in args.pairs.split(",")]
    result = {"bench": "dec_airl", "pairs": sizes, "flip_rate": FLIP, "seeds": seeds, "threads": args.threads,
              "target_lba": TARGET, "iterations": base.iterations,
              "steps_per_iteration": base.ppo.n_envs * base.ppo.n_steps}
    if args.sweep is None:
        learners = {"dec-airl": DecAIRL, "central-airl": CentralAIRL}
        if args.ablation:
            learners[CentralAIRLWithInteraction.name] = CentralAIRLWithInteraction
        for size in sizes:
            runs = {name: [] for name in learners}
            for seed in seeds:
                demos = prefix_demonstrations(seed, max(sizes), size, 100)
                for name, cls in learners.items():  # interleaved: load changes hit all alike
                    runs[name].append(train(cls, demos, dataclasses.replace(base, seed=seed)))
            entry = {name: summary(r) for name, r in runs.items()}
            d, c = entry["dec-airl"]["seconds_to_target"], entry["central-airl"]["seconds_to_target"]
            entry["time_ratio_dec_to_central"] = round(d / c, 3) if d and c else None
            result[str(size)] = entry
        result["goal_seconds"] = 900
    else:
        values = [int(v) for v in args.sweep.split(",")]
        per_value = {}
        for value in values:
            runs = []
            for seed in seeds:
                demos = prefix_demonstrations(seed, sizes[0], sizes[0], 100)
                runs.append(train(DecAIRL, demos, dataclasses.replace(base, seed=seed, disc_updates=value)))
            per_value[str(value)] = summary(runs)
        result["disc_updates"] = per_value
        ref = per_value.get(str(AIRLConfig().disc_updates))
        if ref and ref["seconds_to_target"]:
            result["seconds_to_target_ratio_to_default"] = {
                v: (round(s["seconds_to_target"] / ref["seconds_to_target"], 3) if s["seconds_to_target"] else None)
                for v, s in per_value.items()}
    result["load_average"] = {"start": [round(x, 2) for x in load_start],
                              "end": [round(x, 2) for x in os.getloadavg()]}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
