"""Benchmark: MMAP-BIRL on `sorting` and the exact marginal against brute force.

Prints one JSON line with, measured in the same run:
- a full MMAP-BIRL fit on sorting (12 × 135 steps, 30 % noise, 20 % occlusion): wall
  time, iterations; HiddenDataEM and MAP-BIRL on the same dataset, and the time ratio
  HiddenDataEM / MMAP-BIRL (of the best times, and per repeat);
- the log marginal of a noise-free sorting trajectory with one hidden block of d = 1…6
  steps, by forward–backward and by enumerating every completion of the block
  (``inference.brute_force_block_marginal``): both times, their ratio, and the
  largest disagreement of the two log marginals;
- MMAP-BIRL with q="optimal" with and without the reward-optimality-region cache, and
  what one gradient evaluation of the fit spends where: planning (hard Q* by policy
  iteration), the Jacobian dQ/dθ, and the forward–backward pass over the dataset.

    .venv/bin/python tools/bench_irl_mmap.py [--repeats 3] [--max-block 6]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hrcdata.irl import planning
from hrcdata.irl.demos import expert_policy, sample_trajectories, synthesize_dataset
from hrcdata.irl.domains import get_domain
from hrcdata.irl.common import observed_trajectories
from hrcdata.irl.hidden_data_em import HiddenDataEM
from hrcdata.irl.inference import brute_force_block_marginal, encode_observations, forward_backward
from hrcdata.irl.map_birl import MAPBIRL
from hrcdata.irl.mmap_birl import MMAPBIRL


def best_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--max-block", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    ds = synthesize_dataset("sorting", 12, 135, occlusion=0.2, noise=0.3, seed=args.seed)
    # The three fits are interleaved within each repeat, so every repeat gives one paired
    # HiddenDataEM / MMAP-BIRL ratio measured under the same machine load.
    learners = (("mmap_birl", MMAPBIRL), ("hidden_data_em", HiddenDataEM), ("map_birl", MAPBIRL))
    times = {name: [] for name, _ in learners}
    models = {}
    for _ in range(args.repeats):
        for name, make in learners:
            t, models[name] = best_time(lambda: make(seed=args.seed).fit(ds), 1)
            times[name].append(t)
    fits = {name: {"time_s": round(min(times[name]), 4), "times_s": [round(t, 4) for t in times[name]],
                   "iterations": int(m.n_iter_), "converged": bool(m.converged_),
                   "weights": [round(float(w), 4) for w in m.weights_]} for name, m in models.items()}
    ratios = [h / m for h, m in zip(times["hidden_data_em"], times["mmap_birl"])]

    mdp = get_domain("sorting").mdp
    pm = planning.policy_model(mdp, mdp.true_weights, 0.3, "soft", with_gradient=False)
    s, a = sample_trajectories(mdp, expert_policy(mdp, mdp.true_weights), 1, 135, np.random.default_rng(args.seed))
    blocks = []
    for d in range(1, args.max_block + 1):
        hs, ha = s[0].copy(), a[0].copy()
        hs[60:60 + d], ha[60:60 + d] = -1, -1
        observed = encode_observations([hs], [ha], mdp.n_states, mdp.n_actions)
        t_fb, post = best_time(lambda: forward_backward(mdp, pm.policy, observed, with_posterior=False),
                               args.repeats)
        t_bf, ref = best_time(lambda: brute_force_block_marginal(mdp, pm.policy, hs, ha), 1 if d > 4 else args.repeats)
        blocks.append({"d": d, "forward_backward_s": round(t_fb, 6), "brute_force_s": round(t_bf, 6),
                       "ratio": round(t_bf / t_fb, 2), "abs_diff": float(abs(post.log_likelihood[0] - ref))})

    observed_ds = observed_trajectories(ds, mdp)
    theta = mdp.true_weights
    t_plan, Q = best_time(lambda: [planning.optimal_q(mdp, theta) for _ in range(20)][-1], args.repeats)
    pi = planning.boltzmann(Q, 0.3)
    t_jac, _ = best_time(lambda: [planning.q_jacobian(mdp, planning.greedy(Q)) for _ in range(20)], args.repeats)
    t_fb, _ = best_time(lambda: [forward_backward(mdp, pi, observed_ds) for _ in range(20)], args.repeats)
    t_plain, plain = best_time(lambda: MMAPBIRL(q="optimal", seed=args.seed).fit(ds), args.repeats)
    t_cache, cached = best_time(lambda: MMAPBIRL(q="optimal", cache_regions=True, seed=args.seed).fit(ds),
                                args.repeats)
    print(json.dumps({
        "bench": "irl_mmap",
        "dataset": "sorting 12x135, noise 0.3, occlusion 0.2, seed %d" % args.seed,
        "fits": fits,
        "hidden_data_em_over_mmap_birl": round(fits["hidden_data_em"]["time_s"] / fits["mmap_birl"]["time_s"], 2),
        "hidden_data_em_over_mmap_birl_per_repeat": [round(r, 2) for r in ratios],
        "block_marginal": blocks,
        "region_cache": {"q_optimal_s": round(t_plain, 4), "q_optimal_cached_s": round(t_cache, 4),
                         "speedup": round(t_plain / t_cache, 3), "hits": cached.cache_.hits,
                         "misses": cached.cache_.misses,
                         "same_weights": bool(np.allclose(plain.weights_, cached.weights_, atol=1e-9)),
                         "per_evaluation_ms": {"optimal_q": round(t_plan / 20 * 1e3, 3),
                                               "q_jacobian": round(t_jac / 20 * 1e3, 3),
                                               "forward_backward": round(t_fb / 20 * 1e3, 3)}},
    }))


if __name__ == "__main__":
    main()
