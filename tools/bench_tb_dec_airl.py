"""Table 8.1 for one seed (``hrcdata.irl.tb_dec_airl_experiments.run_task``): onions sorted
and episode reward of the expert, TB-Dec-AIRL and Dec-AIRL (no belief) over 1000 greedy
episodes, LBA per agent, the belief's held-out error against the exact Eq. 8.1 update, and
wall time; one JSON line. The reference measured in the same run is the expert: the
learners' onions sorted are reported as a share of the expert's.

    nice .venv/bin/python tools/bench_tb_dec_airl.py --seed 0 --iterations 50 --episodes 60
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main() -> None:
    from hrcdata.irl import tb_dec_airl_experiments as X

    p = argparse.ArgumentParser()
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=X.DEFAULT_ITERATIONS)
    p.add_argument("--episodes", type=int, default=X.DEFAULT_EPISODES)
    p.add_argument("--eval-episodes", type=int, default=1000)
    args = p.parse_args()
    t0 = time.perf_counter()
    rows = X.run_task(dict(seed=args.seed, iterations=args.iterations, episodes=args.episodes,
                           eval_episodes=args.eval_episodes))
    expert = X.expert_row(args.eval_episodes)
    out = {"bench": "tb_dec_airl", "seed": args.seed, "iterations": args.iterations, "episodes": args.episodes,
           "expert_sorted": round(expert["sorted_mean"], 3), "expert_reward": round(expert["reward_mean"], 3)}
    for r in rows:
        key = f"{r['learner']}_{r['execution']}"
        out[f"{key}_sorted"] = round(r["sorted_mean"], 3)
        out[f"{key}_sorted_std"] = round(r["sorted_std"], 3)
        out[f"{key}_reward"] = round(r["reward_mean"], 3)
        out[f"{key}_share_of_expert"] = round(r["sorted_mean"] / expert["sorted_mean"], 4)
        if r["execution"] == "greedy":
            out[f"{r['learner']}_lba"] = {"robot": round(r["lba_robot"], 3), "human": round(r["lba_human"], 3)}
            out[f"{r['learner']}_fit_s"] = round(r["time_s"], 1)
    out["belief_mae"] = {"robot": round(rows[0]["belief_mae_robot"], 4), "human": round(rows[0]["belief_mae_human"], 4)}
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    out["load_average"] = os.getloadavg()[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
