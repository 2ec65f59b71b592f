"""The belief module against the exact Eq. 8.1 update on fresh held-out expert episodes:
mean and largest |b_GRU − b_exact| of each agent's b(the other's type 1), and how often each
one's most probable type is the true one, against a belief that ignores the actions (the
share of steps the other is in type 1, the reference in the same run); one JSON line.

    nice .venv/bin/python tools/bench_belief.py --episodes 60 --heldout 200 --occlusion 0.1
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main() -> None:
    import numpy as np
    import torch

    from hrcdata.irl import sorting_typed as T
    from hrcdata.irl.belief import BeliefConfig, BeliefModule, compare_with_exact
    from hrcdata.irl.sorting_typed_data import TypedEpisodes, expert_typed_dataset

    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--heldout", type=int, default=200)
    p.add_argument("--occlusion", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(1)
    train = TypedEpisodes.from_dataset(expert_typed_dataset(args.episodes, seed=args.seed, occlusion=args.occlusion))
    held = TypedEpisodes.from_dataset(expert_typed_dataset(args.heldout, seed=args.seed + 1000,
                                                           occlusion=args.occlusion))
    t0 = time.perf_counter()
    model = BeliefModule(BeliefConfig(seed=args.seed, holdout=0.0)).fit(train)
    fit_s = time.perf_counter() - t0
    out = {"bench": "belief", "train_episodes": args.episodes, "heldout_episodes": args.heldout,
           "occlusion": args.occlusion, "fit_s": round(fit_s, 1)}
    for agent, m in compare_with_exact(model, held).items():
        i = T.AGENTS.index(agent)
        exact = T.exact_beliefs(held.actions[:, :, 1 - i], i)[..., 1]
        truth = held.types[:, :, 1 - i]
        constant = float(np.abs(exact - (truth == 1).mean())[truth >= 0].mean())
        out[agent] = {k: round(v, 4) if isinstance(v, float) else v for k, v in m.items()}
        out[agent]["constant_belief_error"] = round(constant, 4)
    out["load_average"] = os.getloadavg()[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
