"""Steps per second of the vectorised sorting-team env against the PettingZoo loop.

Both run the same rules with uniformly random joint actions drawn in advance (so the
policy costs nothing in either); a joint step is one step of one team. The PettingZoo
reference is a plain Python loop over one `SortingTeamParallelEnv` (reset at the end
of each episode, as a rollout loop does); the batch form steps `--envs` teams at once
(`SortingTeamBatchEnv`, auto-reset). Each is timed `--repeats` times, interleaved, and
the medians are compared (the ratio is the figure: the machines are shared).

    nice python tools/bench_team_env.py [--envs 256] [--steps 20000] [--repeats 5]

Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from hrcdata.irl import sorting_team_env as E
from hrcdata.irl.sorting_team_pettingzoo import SortingTeamParallelEnv


def pettingzoo_steps_per_s(n_steps: int, seed: int) -> float:
    env = SortingTeamParallelEnv()
    actions = np.random.default_rng(seed).integers(E.N_ACTIONS, size=(n_steps, 2))
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for k in range(n_steps):
        if not env.agents:
            env.reset()
        env.step({"robot": int(actions[k, 0]), "human": int(actions[k, 1])})
    return n_steps / (time.perf_counter() - t0)


def batch_steps_per_s(n_envs: int, n_steps: int, seed: int) -> float:
    env = E.SortingTeamBatchEnv(n_envs, seed)
    rounds = max(1, n_steps // n_envs * 10)  # ten times the joint steps: a steadier clock
    actions = np.random.default_rng(seed).integers(E.N_ACTIONS, size=(rounds, n_envs, 2))
    env.reset()
    t0 = time.perf_counter()
    for k in range(rounds):
        env.step(actions[k])
    return rounds * n_envs / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=20_000, help="PettingZoo joint steps per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    pz, batch = [], []
    for r in range(args.repeats):
        pz.append(pettingzoo_steps_per_s(args.steps, r))
        batch.append(batch_steps_per_s(args.envs, args.steps, r))
    pz_med, batch_med = float(np.median(pz)), float(np.median(batch))
    print(json.dumps({"bench": "team_env", "envs": args.envs, "pettingzoo_steps_per_s": round(pz_med),
                      "batch_steps_per_s": round(batch_med), "ratio": round(batch_med / pz_med, 1),
                      "goal_ratio": 10, "repeats": args.repeats, "load_average": [round(x, 2) for x in os.getloadavg()]}))


if __name__ == "__main__":
    main()
