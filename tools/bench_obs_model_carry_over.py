"""Benchmark: how much MMAP-BIRL loses with an observation model carried over from other
episodes against one estimated on the same episodes (issue 29, s. 2).

    nice .venv/bin/python tools/bench_obs_model_carry_over.py [--seeds 10] [--episodes 3,6]

On the sorting-team domain, the human's expert trajectories (`synthesize_dataset`, 30
steps an episode, about the human's decisions in two minutes of the cell) are degraded
with the project's degradation (`degrade_dataset`) through a factored model whose error
rate per factor is that of an extracted dataset (`LEVELS`: the human's held-out figures
of BENCHMARKS.md, "Recordings to datasets", and the robot's for a harder view), at that
share of occluded steps. For each seed k, the learning data come from seed k and the
"other episodes" (what a rig's simulated cell or a few hand-labelled episodes give)
from seed 1000 + k, at the same level and the same size (`--other-episodes` for more). MMAP-BIRL with its defaults learns from the
learning data's observations with the model:
- `same`: estimated on the same episodes' ground truth (`hrcdata obs-model DATASET`);
- `carried`: estimated on the other episodes' ground truth and carried over
  (`hrcdata obs-model DATASET --from OTHER`, `carry_over_models`);
- `true`: the degradation's own model (a reference no real rig has);
- `none`: no model, the observations taken as exact (a seed whose noisy steps are then
  impossible moves in the MDP is refused by MMAP-BIRL and counted, not scored).
ILE and LBA against the domain's true reward, mean ± std over the seeds; and how far each
estimate is from the degradation's model (total variation per (s, a) row, averaged over
the rows the learning data visit); per seed, whether the carried model's ILE is worse,
better or equal to the same episodes' (a paired comparison). Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from hrcdata.datasets.degrade import degrade_dataset
from hrcdata.datasets.observation_models import carry_over_models, estimate_dataset_models, factored_model
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl.demos import synthesize_dataset
from hrcdata.irl.metrics import evaluate
from hrcdata.irl.mmap_birl import MMAPBIRL

AGENT = "human"
# Error rates per factor (onion, eef, prediction, interaction, action) and occluded share
# of the extracted held-out pool (seeds 570 + 580, SA-Net): 1 − the accuracies there.
LEVELS = {
    "extracted-human": {"errors": (0.0, 0.0, 0.017, 0.039, 0.0), "occlusion": 0.0},
    "extracted-robot": {"errors": (0.017, 0.017, 0.058, 0.041, 0.031), "occlusion": 0.0},
}
VARIANTS = ("same", "carried", "true", "none")


def noise_model(meta, errors) -> np.ndarray:
    """Each factor seen wrong with its error rate, uniformly as one of its other values."""
    parts = []
    for n, e in zip([*meta.factor_sizes, meta.n_actions], errors):
        C = np.full((n, n), e / (n - 1))
        np.fill_diagonal(C, 1.0 - e)
        parts.append(C)
    return factored_model(meta.factor_sizes, meta.n_actions, parts)


def degraded(episodes: int, length: int, level: dict, seed: int) -> TrajectoryDataset:
    clean = synthesize_dataset("sorting-team", episodes, length, noise=0.0, seed=seed, agent=AGENT)
    O = noise_model(clean.meta, level["errors"])
    return degrade_dataset(clean, occlusion=level["occlusion"], noise_model=O, seed=seed)


def without_model(ds: TrajectoryDataset, model) -> TrajectoryDataset:
    return TrajectoryDataset(ds.meta, ds.steps, model)


def row_distance(estimate: np.ndarray, truth: np.ndarray, ds: TrajectoryDataset) -> float:
    """Mean total variation of the estimate's rows from the truth's, over the (s, a) the data visit."""
    rows = ds.steps["gt_state"].to_numpy(np.int64) * ds.meta.n_actions + ds.steps["gt_action"].to_numpy(np.int64)
    rows = np.unique(rows)
    return float(0.5 * np.abs(estimate[rows] - truth[rows]).sum(axis=1).mean())


def fit(ds: TrajectoryDataset) -> dict | None:
    """ILE and LBA of MMAP-BIRL on the dataset; None where the data have probability 0
    under the MDP and the model (noisy steps taken as exact can be impossible moves)."""
    try:
        model = MMAPBIRL().fit(ds, agent=AGENT)
    except BadInputError:
        return None
    m = evaluate(model.mdp_, model.weights_, policy=model.policy_)
    return {"ile": float(m["ile"]), "lba": float(m["lba"]), "iterations": int(model.n_iter_)}


def summary(values) -> dict | None:
    if not len(values):
        return None
    v = np.asarray(values, dtype=np.float64)
    return {"mean": round(float(v.mean()), 4), "std": round(float(v.std()), 4), "min": round(float(v.min()), 4),
            "max": round(float(v.max()), 4)}


def paired(ile, reference) -> dict:
    """Seeds on which `ile` is above (worse), below (better) or equal to the reference's."""
    pairs = [(a, b) for a, b in zip(ile, reference) if a is not None and b is not None]
    return {"worse": sum(a > b + 1e-6 for a, b in pairs), "better": sum(a < b - 1e-6 for a, b in pairs),
            "equal": sum(abs(a - b) <= 1e-6 for a, b in pairs)}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--episodes", default="3,6", help="Episodes of the learning data (and of the other's).")
    parser.add_argument("--other-episodes", type=int, default=0,
                        help="Episodes of the other data the model is carried over from [default: as many].")
    parser.add_argument("--length", type=int, default=30)
    parser.add_argument("--levels", default=",".join(LEVELS))
    args = parser.parse_args()
    t0 = time.perf_counter()
    result = {"domain": "sorting-team", "agent": AGENT, "seeds": args.seeds, "length": args.length, "runs": {}}
    for level_name in args.levels.split(","):
        level = LEVELS[level_name]
        for episodes in (int(e) for e in args.episodes.split(",")):
            per = {v: {"ile": [], "lba": []} for v in VARIANTS}
            distance = {"same": [], "carried": []}
            refused = dict.fromkeys(VARIANTS, 0)
            seed_ile = {v: [] for v in VARIANTS}
            for k in range(args.seeds):
                data = degraded(episodes, args.length, level, k)
                other = degraded(args.other_episodes or episodes, args.length, level, 1000 + k)
                truth = data.observation_model_for(AGENT)
                same, _ = estimate_dataset_models(data)
                with tempfile.TemporaryDirectory() as tmp:  # carried over from a folder, as `--from` does
                    other_path = other.write(Path(tmp) / f"other-{1000 + k}")
                    carried, _ = carry_over_models(without_model(data, None), TrajectoryDataset.read(other_path),
                                                   other_path)
                runs = {"same": same, "carried": carried, "true": data, "none": without_model(data, None)}
                for variant in VARIANTS:
                    m = fit(runs[variant])
                    seed_ile[variant].append(None if m is None else round(m["ile"], 3))
                    if m is None:
                        refused[variant] += 1
                        continue
                    per[variant]["ile"].append(m["ile"])
                    per[variant]["lba"].append(m["lba"])
                for variant in distance:
                    distance[variant].append(row_distance(runs[variant].observation_model_for(AGENT), truth, data))
            result["runs"][f"{level_name}/{episodes}x{args.length}"] = {
                "level": level,
                "steps": episodes * args.length, "other_steps": (args.other_episodes or episodes) * args.length,
                **{v: {"ile": summary(per[v]["ile"]), "lba": summary(per[v]["lba"]), "refused": refused[v],
                       "ile_per_seed": seed_ile[v]} for v in VARIANTS},
                "carried_against_same": paired(seed_ile["carried"], seed_ile["same"]),
                "model_tv_to_truth": {v: summary(d) for v, d in distance.items()},
            }
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
