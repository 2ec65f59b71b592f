"""Benchmark: Table 8.1 from a model trained on labels extracted from typed recordings
(issue 32 s. 4, the extracted part): `extract --typed`'s dataset -> the belief module and
TB-Dec-AIRL / Dec-AIRL (no belief) -> the rollout in the sorting-typed env.

    nice .venv/bin/hrcdata extract /tmp/typed/bench3 --typed --out /tmp/typed/ds3 --jobs 2
    nice .venv/bin/python tools/bench_typed_from_pixels.py /tmp/typed/ds3 --iterations 50

The extracted rows are per agent (each agent's t counts its own decisions); the typed
learners read joint steps, so `TypedEpisodes.read` joins each episode's rows as the
untyped team learners join them (`irl.team_data.joint_steps_by_stamp`: every step stamp of
either agent starts a joint step, each agent in its latest step) and pads the shorter
episodes with unseen steps (what `hrcdata train belief` / `train tb-dec-airl` read). The types the belief trains on are
the extracted `type` column (the robot's mode from its joints, the human's fatigue from its
gestures), not the truth. Then as one seed of `hrcdata experiment tb-dec-airl`
(`irl.tb_dec_airl_experiments.run_task`, from the extracted episodes instead of the expert
env's): the belief module, both learners, each executed greedily for `--eval-episodes`
episodes of the env beside the exact-belief expert's row. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path



def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path, help="an `extract --typed` dataset")
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--eval-episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    import torch

    from hrcdata.irl.sorting_typed_data import TypedEpisodes
    from hrcdata.irl.belief import BeliefConfig, BeliefModule
    from hrcdata.irl.dec_airl import AIRLConfig
    from hrcdata.irl.tb_dec_airl import TBDecAIRL, TypedDecAIRL, TypedDemonstrations, execute
    from hrcdata.irl.tb_dec_airl_experiments import EVAL_SEED, LEARNERS, _row, expert_row

    torch.set_num_threads(1)
    episodes = TypedEpisodes.read(args.dataset)
    # Few episodes: train the belief on all of them (its held-out comparison needs more).
    belief = BeliefModule(BeliefConfig(seed=args.seed, holdout=0.0)).fit(episodes)
    demos = TypedDemonstrations(episodes, belief)
    rows = [expert_row(args.eval_episodes)]
    for name, cls in zip(LEARNERS, (TBDecAIRL, TypedDecAIRL)):
        t0 = time.perf_counter()
        model = cls(AIRLConfig(iterations=args.iterations, seed=args.seed)).fit(demos, log_every=args.iterations)
        result = execute(lambda j, b: model.act(j, b, None), belief, args.eval_episodes, seed=EVAL_SEED)
        rows.append(_row(name, args.seed, "greedy", result, lba_robot=model.metrics_["robot"]["lba"],
                         lba_human=model.metrics_["human"]["lba"], time_s=time.perf_counter() - t0))
    print(json.dumps({"bench": "typed_from_pixels", "dataset": str(args.dataset), "joint_episodes": len(episodes),
                      "joint_steps": int(episodes.states.shape[1]), "seen_joint_steps": int(episodes.seen.sum()),
                      "iterations": args.iterations,
                      "rows": [{k: round(v, 4) if isinstance(v, float) else v for k, v in r.items()} for r in rows]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
