"""oDec-AIRL on the open firefighting team: LBA per agent against the scripted expert on
held-out episodes, and the wall time to LBA >= 0.9, over seeds. Prints one JSON line.

    nice -n 5 .venv/bin/python tools/bench_odec_airl.py [--seeds 0 1 2] [--iterations 100]
        [--episodes 30] [--max-agents 3]

Training data: ``--episodes`` expert episodes (dataset seed 0); held-out: as many
episodes of dataset seed 1000 (other start cells drawn). LBA on held-out episodes = per
agent, the share of the distinct (team id, local state) pairs of the held-out episodes
with the agent present where the learned policy's first most probable action is the
expert's (``open_teams.open_team_lba`` on ``open_teams.dataset_triples``); ``lba_support``
is the same on every state the expert team reaches from the nine start cells. Time to
target: the elapsed fit time at the first iteration where every agent's held-out LBA is
>= 0.9 (null: not reached). One thread (as ``hrcdata train`` runs), one process.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--max-agents", type=int, default=3)
    ap.add_argument("--target", type=float, default=0.9)
    args = ap.parse_args()

    import numpy as np
    import torch

    from hrcdata.irl.dec_airl import AIRLConfig
    from hrcdata.irl.firefighting_open_data import expert_open_team_dataset
    from hrcdata.irl.odec_airl import ODecAIRL
    from hrcdata.irl.open_teams import OpenTeamDemonstrations, dataset_triples, open_team_lba

    torch.set_num_threads(1)
    train = expert_open_team_dataset(args.episodes, args.max_agents, seed=0)
    held = expert_open_team_dataset(args.episodes, args.max_agents, seed=1000)
    demos = OpenTeamDemonstrations.from_dataset(train)
    held_triples = dataset_triples(held)
    train_set = {tuple(r) for r in dataset_triples(train)}
    unseen = sum(tuple(r) not in train_set for r in held_triples)
    runs = []
    for seed in args.seeds:
        learner = ODecAIRL(AIRLConfig(iterations=args.iterations, seed=seed))
        curve = []

        def progress(m, curve=curve):
            lba = open_team_lba(learner.policy_tables(), args.max_agents, held_triples)
            curve.append((m["iteration"], m["elapsed_s"], {a: v["lba"] for a, v in lba.items()}))

        started = time.perf_counter()
        learner.fit(demos, progress=progress, log_every=1)
        wall = time.perf_counter() - started
        hit = next(((it, t) for it, t, lba in curve if min(lba.values()) >= args.target), None)
        final = open_team_lba(learner.policies_, args.max_agents, held_triples)
        runs.append({"seed": seed, "lba_heldout": {a: round(v["lba"], 4) for a, v in final.items()},
                     "lba_support": {a: round(v["lba"], 4) for a, v in learner.metrics_.items()},
                     "iterations_to_target": None if hit is None else hit[0],
                     "time_to_target_s": None if hit is None else round(hit[1], 1),
                     "fit_time_s": round(learner.fit_time_, 1), "wall_s": round(wall, 1)})
    times = [r["time_to_target_s"] for r in runs]
    print(json.dumps({
        "bench": "odec_airl", "domain": "firefighting-open", "max_agents": args.max_agents,
        "train_episodes": args.episodes, "train_pairs": len(demos), "heldout_episodes": args.episodes,
        "heldout_states": int(len(held_triples)), "heldout_states_unseen_in_training": int(unseen),
        "iterations": args.iterations, "target": args.target, "runs": runs,
        "reached": sum(t is not None for t in times), "median_time_to_target_s":
            None if any(t is None for t in times) else float(np.median(times)),
        "threads": 1, "cpus": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__}))


if __name__ == "__main__":
    main()
