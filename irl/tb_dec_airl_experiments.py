"""The thesis's Table 8.1 (type-based produce sorting, 8.2): the expert, TB-Dec-AIRL and
Dec-AIRL (no belief) on the typed sorting team (``sorting_typed``).

For each seed: the scripted expert team's dataset (``sorting_typed_data.
expert_typed_dataset``, ``episodes`` episodes), a belief module trained on it
(``belief``, its held-out error against the exact Eq. 8.1 update recorded), then
TB-Dec-AIRL and Dec-AIRL (``tb_dec_airl.TBDecAIRL`` / ``TypedDecAIRL``: the same
learner, networks, hyperparameters, environment and expert pairs, with and without the
belief input) for ``iterations`` iterations each.

Evaluation: each learned policy vector (robot and human both learned, as the thesis's
"learned policies comparison") is rolled out for ``eval_episodes`` (1000) episodes of 100
steps from the env's start draw, beliefs from the belief module, each agent taking its
actor's first most probable action (``greedy``: the policy table the thesis's robot
loaded; ``sampled``, drawn from the actors, is in the CSV too). Per episode: onions sorted
(placements that took effect) and the evaluation reward (+1 per correct placement, −1 per
wrong one). The expert row is the scripted team acting on the exact Eq. 8.1 beliefs. The
thesis: expert 64 ± 1 / 64 ± 1, TB-Dec-AIRL 56 ± 2 / 55.7 ± 0.78, Dec-AIRL 45 ± 2 / 43.2
± 0.65 (onions / reward, over 1000 episodes of a longer episode than this domain's 100
steps); what is to reproduce is the direction: TB-Dec-AIRL closer to the expert than
Dec-AIRL.

Outputs (``run_and_write``): ``tb_dec_airl.csv`` (one row per learner, seed and execution;
the expert's with an empty seed) and ``tb_dec_airl.png`` (onions sorted and episode reward
per learner, mean ± std over the pooled episodes, greedy execution).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.fileio import atomic_output_file, write_csv_rows
from hrcdata.parallel import run_in_order

CSV_NAME, PNG_NAME = "tb_dec_airl.csv", "tb_dec_airl.png"
LEARNERS = ("tb-dec-airl", "dec-airl")
EXECUTIONS = ("greedy", "sampled")
COLUMNS = ("learner", "seed", "execution", "episodes", "sorted_mean", "sorted_std", "reward_mean", "reward_std",
           "adverse_mean", "lba_robot", "lba_human", "belief_mae_robot", "belief_mae_human", "iterations",
           "train_episodes", "time_s")
THESIS = {"expert": (64, 1, 64, 1), "tb-dec-airl": (56, 2, 55.7, 0.78), "dec-airl": (45, 2, 43.2, 0.65)}
DEFAULT_ITERATIONS = 50
DEFAULT_EPISODES = 60
EVAL_SEED = 10_000


@dataclass(frozen=True)
class TypedExperiment:
    seeds: int = 3
    seed: int = 0
    iterations: int = DEFAULT_ITERATIONS
    episodes: int = DEFAULT_EPISODES
    eval_episodes: int = 1000
    # A sorting-typed dataset to train on instead of each seed's expert data (`hrcdata
    # extract --typed`'s, or `expert sorting-typed`'s): every seed trains on it.
    dataset: str | None = None

    def __post_init__(self):
        if min(self.seeds, self.iterations, self.episodes, self.eval_episodes) < 1:
            raise BadInputError("seeds, iterations, episodes and eval episodes must be at least 1")

    def tasks(self) -> list[dict]:
        return [dict(seed=self.seed + k, iterations=self.iterations, episodes=self.episodes,
                     eval_episodes=self.eval_episodes, dataset=self.dataset) for k in range(self.seeds)]


def _row(learner, seed, execution, result, **extra) -> dict:
    return {"learner": learner, "seed": seed, "execution": execution, "episodes": len(result["sorted"]),
            "sorted_mean": float(result["sorted"].mean()), "sorted_std": float(result["sorted"].std()),
            "reward_mean": float(result["reward"].mean()), "reward_std": float(result["reward"].std()),
            "adverse_mean": float(result["adverse"].mean()), **extra}


def run_task(task: dict) -> list[dict]:
    """One seed: data, belief, both learners, their evaluations (module docstring)."""
    import torch

    from hrcdata.irl.belief import BeliefConfig, BeliefModule
    from hrcdata.irl.dec_airl import AIRLConfig
    from hrcdata.irl.sorting_typed_data import TypedEpisodes, expert_typed_dataset
    from hrcdata.irl.tb_dec_airl import TBDecAIRL, TypedDecAIRL, TypedDemonstrations, execute

    torch.set_num_threads(1)
    seed = task["seed"]
    if task.get("dataset"):
        episodes = TypedEpisodes.read(task["dataset"])
    else:
        episodes = TypedEpisodes.from_dataset(expert_typed_dataset(task["episodes"], seed=seed))
    t0 = time.perf_counter()
    # Too few episodes to hold any out (a few extracted ones): the belief trains on all.
    belief = BeliefModule(BeliefConfig(seed=seed, holdout=0.2 if len(episodes) >= 10 else 0.0)).fit(episodes)
    belief_time = time.perf_counter() - t0
    held = belief.metrics_["heldout"] or {}
    mae = {f"belief_mae_{a}": held[a]["mean_abs_error"] for a in held}
    demos = TypedDemonstrations(episodes, belief)
    rows = []
    for name, cls in zip(LEARNERS, (TBDecAIRL, TypedDecAIRL)):
        t0 = time.perf_counter()
        model = cls(AIRLConfig(iterations=task["iterations"], seed=seed)).fit(demos, log_every=task["iterations"])
        fit_time = time.perf_counter() - t0 + belief_time * (name == "tb-dec-airl")
        for execution in EXECUTIONS:
            rng = None if execution == "greedy" else np.random.default_rng(seed)
            result = execute(lambda j, b: model.act(j, b, rng), belief, task["eval_episodes"], seed=EVAL_SEED)
            rows.append(_row(name, seed, execution, result, lba_robot=model.metrics_["robot"]["lba"],
                             lba_human=model.metrics_["human"]["lba"], iterations=model.n_iter_,
                             train_episodes=len(episodes), time_s=fit_time, **mae))
    return rows


def expert_row(eval_episodes: int) -> dict:
    from hrcdata.irl.tb_dec_airl import execute, expert_act

    return _row("expert", None, "greedy", execute(expert_act, None, eval_episodes, seed=EVAL_SEED))


def run(experiment: TypedExperiment, jobs: int, progress: bool = True) -> list[dict]:
    tasks = experiment.tasks()
    t0 = time.perf_counter()

    def report(done, result):
        for r in result:
            if r["execution"] == "greedy":
                print(f"[{done}/{len(tasks)}] {r['learner']} seed {r['seed']}: {r['sorted_mean']:.2f} onions, "
                      f"reward {r['reward_mean']:.2f}, LBA robot {r['lba_robot']:.3f} human {r['lba_human']:.3f}, "
                      f"{r['time_s']:.0f}s ({time.perf_counter() - t0:.0f}s elapsed)", file=sys.stderr, flush=True)

    rows = run_in_order(run_task, tasks, jobs, lambda i, t: f"seed {t['seed']}", report if progress else None)
    return [expert_row(experiment.eval_episodes)] + [r for task_rows in rows for r in task_rows]


def summarise(rows: list[dict], execution: str = "greedy") -> list[dict]:
    """Per learner: mean ± std over every evaluated episode of every seed (the pooled
    variance of equal-sized seeds), the seeds' spread of the means, LBA."""
    out = []
    for learner in ("expert", *LEARNERS):
        mine = [r for r in rows if r["learner"] == learner and r["execution"] == execution]
        if not mine:
            continue
        entry = {"learner": learner, "seeds": len(mine)}
        for k in ("sorted", "reward"):
            means = np.array([r[f"{k}_mean"] for r in mine])
            var = np.array([r[f"{k}_std"] ** 2 for r in mine])
            entry[f"{k}_mean"] = float(means.mean())
            entry[f"{k}_std"] = float(np.sqrt(var.mean() + means.var()))
            entry[f"{k}_seed_std"] = float(means.std())
        for k in ("lba_robot", "lba_human", "belief_mae_robot", "time_s"):
            vals = [r[k] for r in mine if r.get(k) is not None]
            entry[k] = float(np.mean(vals)) if vals else None
        out.append(entry)
    return out


def table(summary: list[dict]) -> list[str]:
    lines = [f"{'method':12s} {'seeds':>5s} {'onions sorted':>15s} {'episode reward':>15s} {'LBA robot':>9s} "
             f"{'human':>6s}   thesis (onions / reward)"]
    for e in summary:
        th = THESIS.get(e["learner"])
        thesis = f"{th[0]} ± {th[1]} / {th[2]} ± {th[3]}" if th else ""
        lba = (f"{e['lba_robot']:>9.3f} {e['lba_human']:>6.3f}" if e["lba_robot"] is not None else f"{'':>9s} {'':>6s}")
        lines.append(f"{e['learner']:12s} {e['seeds']:>5d} {e['sorted_mean']:>7.2f} ± {e['sorted_std']:<5.2f} "
                     f"{e['reward_mean']:>7.2f} ± {e['reward_std']:<5.2f} {lba}   {thesis}")
    return lines


def plot(summary: list[dict], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [e["learner"] for e in summary]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for k, (key, label) in enumerate((("sorted", "onions sorted per episode"), ("reward", "episode reward"))):
        ax.bar(x + (k - 0.5) * 0.38, [e[f"{key}_mean"] for e in summary], 0.36,
               yerr=[e[f"{key}_std"] for e in summary], capsize=3, label=label)
    ax.set_xticks(x, names)
    ax.set_ylabel("per episode (100 steps)")
    ax.set_title("Table 8.1 on sorting-typed: 1000 episodes per policy, greedy", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_output_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=120)
    plt.close(fig)
    return path


def run_and_write(experiment: TypedExperiment, out_dir: str | Path, jobs: int, progress: bool = True) -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = run(experiment, jobs, progress)
    summary = summarise(rows)
    write_csv_rows(out_dir / CSV_NAME, rows, COLUMNS)
    plot(summary, out_dir / PNG_NAME)
    return {"rows": rows, "summary": summary, "wall_s": time.perf_counter() - t0,
            "files": [str(out_dir / CSV_NAME), str(out_dir / PNG_NAME)]}
