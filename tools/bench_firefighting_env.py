"""Steps per second of the vectorised open firefighting env against the PettingZoo loop.

Both run the same rules (``hrcdata.irl.firefighting_open``) with uniformly random
actions drawn in advance for every possible agent (so the policy costs nothing in
either; an absent agent's action is ignored, and the PettingZoo loop passes only the
present agents'); a joint step is one step of one team. The PettingZoo reference is a
plain Python loop over one ``FirefightingOpenParallelEnv`` (reset at the end of each
episode, as a rollout loop does); the batch form steps ``--envs`` teams at once
(``FirefightingOpenBatchEnv``, auto-reset). Each is timed ``--repeats`` times,
interleaved, and the medians are compared (the ratio is the figure: the machines are
shared).

    nice python tools/bench_firefighting_env.py [--envs 256] [--steps 20000] [--max-agents 3] [--repeats 5]

Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from hrcdata.irl import firefighting_open as F
from hrcdata.irl.firefighting_open_env import FirefightingOpenBatchEnv
from hrcdata.irl.firefighting_open_pettingzoo import FirefightingOpenParallelEnv


def pettingzoo_steps_per_s(n_steps: int, max_agents: int, seed: int) -> float:
    env = FirefightingOpenParallelEnv(max_agents)
    actions = np.random.default_rng(seed).integers(F.N_ACTIONS, size=(n_steps, max_agents))
    names = env.possible_agents
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for k in range(n_steps):
        if not env.agents:
            env.reset()
        row = actions[k]
        env.step({a: int(row[i]) for i, a in enumerate(names) if a in env.agents})
    return n_steps / (time.perf_counter() - t0)


def batch_steps_per_s(n_envs: int, n_steps: int, max_agents: int, seed: int) -> float:
    env = FirefightingOpenBatchEnv(n_envs, max_agents, seed=seed)
    rounds = max(1, n_steps // n_envs * 10)  # ten times the joint steps: a steadier clock
    actions = np.random.default_rng(seed).integers(F.N_ACTIONS, size=(rounds, n_envs, max_agents))
    env.reset()
    t0 = time.perf_counter()
    for k in range(rounds):
        env.step(actions[k])
    return rounds * n_envs / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=20_000, help="PettingZoo joint steps per repeat")
    parser.add_argument("--max-agents", type=int, default=3, choices=F.MAX_AGENTS_CHOICES)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    pz, batch = [], []
    for r in range(args.repeats):
        pz.append(pettingzoo_steps_per_s(args.steps, args.max_agents, r))
        batch.append(batch_steps_per_s(args.envs, args.steps, args.max_agents, r))
    pz_med, batch_med = float(np.median(pz)), float(np.median(batch))
    print(json.dumps({"bench": "firefighting_env", "envs": args.envs, "max_agents": args.max_agents,
                      "pettingzoo_steps_per_s": round(pz_med), "batch_steps_per_s": round(batch_med),
                      "ratio": round(batch_med / pz_med, 1), "goal_ratio": 10, "repeats": args.repeats,
                      "load_average": [round(x, 2) for x in os.getloadavg()]}))


if __name__ == "__main__":
    main()
