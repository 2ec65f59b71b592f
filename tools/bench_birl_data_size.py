"""Benchmark: how many steps MMAP-BIRL needs on the sorting team, on the cell's ground
truth and on `hrcdata expert sorting-team` data of the same size, in one run.

    .venv/bin/python tools/bench_birl_data_size.py RECORDING.mcap ... [--agent human]

For k = 1..N (the first k recordings): the ground-truth steps of those episodes through
the extraction step rule (`extraction.groundtruth_episode`, what a perfect labeler
gives), and expert joint trajectories from the team Dec-MDP with the same number of
episodes and of the agent's steps in each, starting where the cell does (both at home).
MMAP-BIRL with its defaults on the agent's steps of each; ILE and LBA against the
domain's true reward. The cell's steps are also checked against the tabular MDP: the
share that are valid actions, that the scripted expert would take, and whose successor
the MDP can reach. Prints one JSON line.

If the cell's episodes and the tabular MDP disagreed (states, validity, step rule), the
two columns would part at equal sizes; if they agree, both follow the same curve and
the question is only how much data the prior needs to be outweighed.
"""

from __future__ import annotations

import argparse
import json

import pandas as pd

from hrcdata.extraction import groundtruth_episode, to_dataset
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.irl.metrics import evaluate
from hrcdata.irl.mmap_birl import MMAPBIRL
from hrcdata.irl.team_data import expert_team_dataset
from hrcdata.tasks import sorting as S


def agreement(dataset, agent: str) -> dict:
    """Shares of the agent's true steps that the tabular MDP accepts."""
    from hrcdata.irl.domains import get_domain

    T = get_domain("sorting-team").for_agent(agent).mdp.T
    policy = S.expert_policy_table(agent)
    valid = expert = reachable = cut = pairs = 0
    rows = dataset.steps[dataset.steps["agent"] == agent]
    for _, ep in rows.groupby("episode"):
        s, a = ep["gt_state"].to_numpy(int), ep["gt_action"].to_numpy(int)
        for i in range(len(s)):
            state = S.decode_state(int(s[i]))
            ok = S.is_valid_action(state, int(a[i]))
            valid += ok
            expert += policy[s[i]] == a[i]
            if i + 1 < len(s):
                pairs += 1
                reachable += T[s[i], a[i], s[i + 1]] > 0
                cut += ok and s[i + 1] == state.with_interaction(1).index and s[i + 1] != s[i]
    n = len(rows)
    return {"steps": n, "valid": valid / n, "expert": expert / n, "successor_reachable": reachable / max(pairs, 1),
            "cut_short": cut / max(pairs, 1)}


def expert_like(dataset, agent: str, seed: int) -> TrajectoryDataset:
    """Expert joint trajectories with the same episodes and agent step counts."""
    lengths = dataset.steps[dataset.steps["agent"] == agent].groupby("episode").size().to_numpy()
    parts, meta = [], None
    for k, n in enumerate(lengths):
        ds = expert_team_dataset(1, seed=seed + k, start="home", max_steps=int(n))
        meta = ds.meta
        parts.append(ds.steps.assign(episode=k))
    return TrajectoryDataset(meta, pd.concat(parts, ignore_index=True))


def fit(dataset, agent: str) -> dict:
    model = MMAPBIRL(seed=0).fit(dataset, agent=agent)
    m = evaluate(model.mdp_, model.weights_, policy=model.policy_)
    return {"ile": round(float(m["ile"]), 3), "lba": round(float(m["lba"]), 3),
            "weights": [round(float(w), 3) for w in model.weights_]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("recordings", nargs="+")
    parser.add_argument("--agent", default="human", choices=S.AGENTS)
    parser.add_argument("--seed", type=int, default=0, help="seed of the expert trajectories")
    args = parser.parse_args(argv)
    episodes = [groundtruth_episode(p) for p in args.recordings]
    rows = []
    for k in range(1, len(episodes) + 1):
        truth = to_dataset(episodes[:k], {"generator": "bench_birl_data_size"})
        expert = expert_like(truth, args.agent, args.seed)
        rows.append({"episodes": k, "cell": {**agreement(truth, args.agent), **fit(truth, args.agent)},
                     "expert": {"steps": int((expert.steps["agent"] == args.agent).sum()), **fit(expert, args.agent)}})
        print(f"{k} episodes, {rows[-1]['cell']['steps']} steps: cell ILE {rows[-1]['cell']['ile']} "
              f"LBA {rows[-1]['cell']['lba']}; expert ILE {rows[-1]['expert']['ile']} LBA {rows[-1]['expert']['lba']}",
              flush=True)
    print(json.dumps({"bench": "birl_data_size", "agent": args.agent, "rows": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
