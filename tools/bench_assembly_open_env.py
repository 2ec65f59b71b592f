"""Steps per second of the vectorised open assembly env against the PettingZoo loop.

Both run the same rules (``hrcdata.tasks.assembly``) with the scripted expert's actions
for 70 % of the agent-steps and uniformly random ones for the rest, drawn in advance (so
the policy costs nothing in either and episodes both finish and wander); a joint step is
one step of one team. The PettingZoo reference is a plain Python loop over one
``AssemblyOpenParallelEnv`` (reset at each episode's end, as a rollout loop does; the
expert's action is looked up in ``expert_table`` from the observation, as a tabular
policy would be); the batch form steps ``--envs`` teams at once (``AssemblyOpenBatchEnv``,
auto-reset). Each is timed ``--repeats`` times, interleaved, and the medians are compared
(the ratio is the figure: the machines are shared).

    nice python tools/bench_assembly_open_env.py [--envs 256] [--steps 5000] [--repeats 5]

Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from hrcdata.irl.assembly_open_env import AssemblyOpenBatchEnv, expert_actions
from hrcdata.irl.assembly_open_pettingzoo import AssemblyOpenParallelEnv
from hrcdata.tasks import assembly as A


def pettingzoo_steps_per_s(n_steps: int, seed: int) -> float:
    env = AssemblyOpenParallelEnv()
    rng = np.random.default_rng(seed)
    random_acts, use_expert = rng.integers(A.N_ACTIONS, size=(n_steps, 2)), rng.random((n_steps, 2)) < 0.7
    table = A.expert_table()
    obs, infos = env.reset(seed=seed)
    t0 = time.perf_counter()
    for k in range(n_steps):
        if not env.agents:
            obs, infos = env.reset()
        team = env.team
        acts = {a: int(table[team, i, obs[a]]) if use_expert[k, i] else int(random_acts[k, i])
                for i, a in enumerate(env.possible_agents) if a in env.agents}
        obs, *_ = env.step(acts)
    return n_steps / (time.perf_counter() - t0)


def batch_steps_per_s(n_envs: int, n_steps: int, seed: int) -> float:
    env = AssemblyOpenBatchEnv(n_envs, seed=seed)
    rounds = max(1, n_steps // n_envs * 10)  # ten times the joint steps: a steadier clock
    rng = np.random.default_rng(seed)
    random_acts, use_expert = rng.integers(A.N_ACTIONS, size=(rounds, n_envs, 2)), rng.random((rounds, n_envs, 2)) < 0.7
    local = env.reset()
    team = env.team
    t0 = time.perf_counter()
    for k in range(rounds):
        acts = np.where(use_expert[k], expert_actions(local, team), random_acts[k])
        out = env.step(acts)
        local, team = out["local"], out["team"]
    return rounds * n_envs / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=5000, help="PettingZoo joint steps per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    pz, batch = [], []
    for r in range(args.repeats):
        pz.append(pettingzoo_steps_per_s(args.steps, r))
        batch.append(batch_steps_per_s(args.envs, args.steps, r))
    pz_med, batch_med = float(np.median(pz)), float(np.median(batch))
    print(json.dumps({"bench": "assembly_open_env", "envs": args.envs, "pettingzoo_steps_per_s": round(pz_med),
                      "batch_steps_per_s": round(batch_med), "ratio": round(batch_med / pz_med, 1), "goal_ratio": 10,
                      "repeats": args.repeats, "load_average": [round(x, 2) for x in os.getloadavg()]}))


if __name__ == "__main__":
    main()
