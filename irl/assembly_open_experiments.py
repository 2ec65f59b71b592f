"""The thesis's Table 7.2 (collaborative furniture assembly, 7.3.2): oDec-AIRL against
Dec-AIRL with the human always present, on the open assembly team
(``hrcdata.tasks.assembly``).

For each seed:

- **oDec-AIRL** (``odec_airl.ODecAIRL``) trained on the open expert's data
  (``assembly_open_data.expert_assembly_dataset``: the robot starts alone and calls the
  human in for the screwings; the human leaves when it finds nothing to place);
- **Dec-AIRL**, the closed baseline (``ClosedAssemblyDecAIRL``): the same learner, networks
  and hyperparameters, with the human present from the first step and never leaving, in
  training (its rollouts run in the closed ``AssemblyOpenBatchEnv``) and in its expert data
  (the same scripted expert in the closed team, ``closed=True``). Its team id is then 3 in
  every row, so the conditioning carries nothing: it is Dec-AIRL. The closed expert is a
  choice the thesis leaves open (it says only that with Dec-AIRL "the human is active for
  the entire task duration"): the same rules and expert, nothing but openness differs.
  The open and closed datasets of a seed share their orders (the same seed stream).

Evaluation: each learned policy acts by its most probable action (first on a tie), so an
episode depends only on its order; every policy is rolled out once from each of the 70
valid orders, the exact mean over the env's uniform order draw. Per policy: robot steps
(the episode's length: the robot is always in the team), human steps (steps the human is
present), the episode reward (the task's: +1 per subtask, −0.1 per step, −0.3 per step
with the human present), and the share of episodes that assemble the table within
``max_steps``. The two scripted experts are measured the same way (one row each, no
spread: they are deterministic). The thesis reports oDec-AIRL 19.61 ± 0.94 robot / 13.20
± 0.98 human steps, reward 4.06 ± 0.58, against Dec-AIRL 16.34 ± 0.97 / 16.34 ± 0.97,
1.74 ± 0.60; the absolute numbers depend on the reward and the step granularity, which
the thesis does not give (``hrcdata.tasks.assembly.mdp`` choices 1, 5 and 10), so what is
to reproduce is the direction: the open team's robot works longer, its human fewer
steps, and its episode reward is higher.

Outputs (``run_and_write``): ``odec_airl_assembly-open.csv`` (one row per learner and
seed; the experts' rows have an empty seed) and ``odec_airl_assembly-open.png`` (robot and
human steps and episode reward per learner, mean ± std over seeds).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.fileio import atomic_output_file
from hrcdata.irl import assembly_open_env as AE
from hrcdata.irl.assembly_open import expert_support
from hrcdata.irl.assembly_open_data import expert_assembly_dataset
from hrcdata.irl.firefighting_open_env import first_episodes
from hrcdata.irl.odec_airl import ODecAIRL
from hrcdata.irl.open_teams import OpenTeamDemonstrations, open_team_lba
from hrcdata.irl.odec_experiments import EXPERTS, LEARNERS, greedy_act
from hrcdata.irl.odec_experiments import run_and_write as odec_run_and_write
from hrcdata.parallel import run_in_order
from hrcdata.tasks import assembly as A

DOMAIN = AE.NAME
STEM = f"odec_airl_{DOMAIN}"
CSV_NAME, PNG_NAME = f"{STEM}.csv", f"{STEM}.png"
METRICS = ("robot_steps", "human_steps", "reward", "finished")
COLUMNS = ("learner", "seed", *METRICS, "lba_min", "train_pairs", "train_orders", "iterations", "time_s")
DEFAULT_ITERATIONS = 40  # LBA 1 by 30 in tools/bench_assembly_open.py's runs
DEFAULT_EPISODES = 30
THESIS = {"odec-airl": (19.61, 13.20, 4.06), "dec-airl": (16.34, 16.34, 1.74)}


class ClosedAssemblyDecAIRL(ODecAIRL):
    """Dec-AIRL on the closed assembly team: ``ODecAIRL`` whose rollouts run with the human
    present throughout, trained on the closed expert's pairs; LBA on the closed expert's
    support (module docstring)."""

    name = "dec-airl"

    def _setup(self, demos: OpenTeamDemonstrations) -> None:
        if isinstance(demos, OpenTeamDemonstrations) and not demos.present.all():
            raise BadInputError("the closed-team Dec-AIRL baseline trains on closed-team pairs (the human present "
                                "throughout: `hrcdata expert assembly-open --closed`); these have absent agents "
                                "(train odec-airl on an open team's data)")
        super()._setup(demos)

    def _make_env(self, n_envs: int, max_agents: int, seed):
        return AE.AssemblyOpenBatchEnv(n_envs, seed=seed, closed=True)

    def score(self, tables: np.ndarray) -> dict:
        triples, weights = expert_support(2, closed=True)
        return open_team_lba(tables, 2, triples, weights, domain=DOMAIN)


def rollouts(act, closed: bool, max_steps: int = A.MAX_STEPS) -> dict:
    """One greedy episode from each of the 70 valid orders under ``act(local [n, 2], team
    [n])``; ``first_episodes``' arrays plus ``human`` [70] (steps the human is present)
    and ``return`` [70]."""
    env = AE.AssemblyOpenBatchEnv(len(AE.ORDERS), closed=closed, max_steps=max_steps)
    env.reset(orders=AE.ORDERS)
    out = first_episodes(env, act, max_steps)
    out["human"] = (out["local"][:, :, 1] >= 0).sum(axis=1)
    out["return"] = out["reward"].sum(axis=1)
    return out


def evaluate(act, closed: bool) -> dict:
    roll = rollouts(act, closed)
    return {"robot_steps": float(roll["length"].mean()), "human_steps": float(roll["human"].mean()),
            "reward": float(roll["return"].mean()), "finished": float(roll["done"].mean())}


def expert_rows() -> list[dict]:
    return [{"max_agents": 2, "learner": name, "seed": None,
             **evaluate(AE.expert_actions, closed=name == "expert-closed")} for name in EXPERTS]


@dataclass(frozen=True)
class AssemblyExperiment:
    """What to run: {oDec-AIRL, Dec-AIRL} × seeds."""

    seeds: int = 3
    seed: int = 0
    iterations: int = DEFAULT_ITERATIONS
    episodes: int = DEFAULT_EPISODES

    def __post_init__(self):
        if self.seeds < 1:
            raise BadInputError(f"need at least one seed, got {self.seeds}")
        if self.iterations < 1:
            raise BadInputError(f"iterations must be positive, got {self.iterations}")
        if self.episodes < 1:
            raise BadInputError(f"need at least one expert episode, got {self.episodes}")

    def tasks(self) -> list[dict]:
        return [dict(learner=learner, seed=self.seed + k, iterations=self.iterations, episodes=self.episodes)
                for k in range(self.seeds) for learner in LEARNERS]


def run_task(task: dict) -> dict:
    """Train one learner on one seed's data, roll it out; returns a CSV row."""
    import torch

    from hrcdata.irl.dec_airl import AIRLConfig

    torch.set_num_threads(1)
    closed = task["learner"] == "dec-airl"
    ds = expert_assembly_dataset(task["episodes"], seed=task["seed"], closed=closed)
    demos = OpenTeamDemonstrations.from_dataset(ds)
    cls = ClosedAssemblyDecAIRL if closed else ODecAIRL
    model = cls(AIRLConfig(iterations=task["iterations"], seed=task["seed"]))
    t0 = time.perf_counter()
    model.fit(demos, log_every=task["iterations"])
    return {"max_agents": 2, "learner": task["learner"], "seed": task["seed"],
            **evaluate(greedy_act(model.policies_), closed),
            "lba_min": min(m["lba"] for m in model.metrics_.values()), "train_pairs": len(demos),
            "train_orders": ds.meta.provenance["distinct_orders"], "iterations": int(model.n_iter_),
            "time_s": time.perf_counter() - t0}


def run(experiment: AssemblyExperiment, jobs: int, progress: bool = True) -> list[dict]:
    """Every fit on ``jobs`` processes (one torch thread each), then the experts' rows."""
    tasks = experiment.tasks()
    t0 = time.perf_counter()

    def report(done, row):
        print(f"[{done}/{len(tasks)}] {row['learner']} seed {row['seed']}: robot {row['robot_steps']:.2f} "
              f"human {row['human_steps']:.2f} steps, reward {row['reward']:.2f}, finished "
              f"{row['finished']:.2f}, LBA min {row['lba_min']:.3f}, {row['time_s']:.0f}s "
              f"({time.perf_counter() - t0:.0f}s elapsed)", file=sys.stderr, flush=True)

    rows = run_in_order(run_task, tasks, jobs, lambda i, t: f"fit {i} ({t['learner']}, seed {t['seed']})",
                        report if progress else None)
    return rows + expert_rows()


def table(summary: list[dict]) -> list[str]:
    lines = [f"{'learner':14s} {'seeds':>5s} {'robot steps':>14s} {'human steps':>14s} {'episode reward':>15s} "
             f"{'finished':>8s}   thesis (robot / human / reward)"]
    for e in summary:
        cell = lambda k: f"{e[f'{k}_mean']:.2f} ± {e[f'{k}_std']:.2f}"  # noqa: E731
        thesis = " / ".join(f"{v:.2f}" for v in THESIS[e["learner"]]) if e["learner"] in THESIS else ""
        lines.append(f"{e['learner']:14s} {e['seeds']:>5d} {cell('robot_steps'):>14s} {cell('human_steps'):>14s} "
                     f"{cell('reward'):>15s} {e['finished_mean']:>8.2f}   {thesis}")
    return lines


def plot(summary: list[dict], path: Path) -> Path:
    """Robot and human steps per episode, grouped by learner, and the episode reward;
    bars are means over seeds, whiskers ± one std, the experts hatched."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"odec-airl": "tab:blue", "dec-airl": "tab:orange", "expert-open": "lightsteelblue",
              "expert-closed": "navajowhite"}
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.8 / len(summary)
    for k, e in enumerate(summary):
        hatch = "//" if e["learner"] in EXPERTS else None
        x = np.arange(2) + (k - (len(summary) - 1) / 2) * width
        ax0.bar(x, [e["robot_steps_mean"], e["human_steps_mean"]], width,
                yerr=[e["robot_steps_std"], e["human_steps_std"]], capsize=3, color=colors[e["learner"]],
                hatch=hatch, edgecolor="grey", label=e["learner"])
        ax1.bar(k, e["reward_mean"], 0.7, yerr=e["reward_std"], capsize=3, color=colors[e["learner"]], hatch=hatch,
                edgecolor="grey")
    ax0.set_xticks(np.arange(2), ["robot", "human"])
    ax0.set(ylabel="steps present per episode", title="steps each agent is present")
    ax1.set_xticks(np.arange(len(summary)), [e["learner"] for e in summary])
    ax1.set(ylabel="episode reward", title="episode reward (the task's)")
    ax1.axhline(0, color="black", lw=0.6)
    for ax in (ax0, ax1):
        ax.grid(axis="y", alpha=0.3)
    fig.legend(*ax0.get_legend_handles_labels(), loc="lower center", ncol=len(summary), frameon=False)
    fig.suptitle("Open table assembly (thesis Table 7.2): oDec-AIRL vs Dec-AIRL (human always present)\n"
                 "greedy rollouts from the 70 valid orders; whiskers ± std over seeds; experts hatched")
    fig.tight_layout(rect=(0, 0.07, 1, 0.9))
    with atomic_output_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
    return path


def run_and_write(experiment: AssemblyExperiment, out_dir: str | Path, jobs: int, progress: bool = True) -> dict:
    """Run, then write the CSV and the PNG into ``out_dir`` (``odec_experiments.run_and_write``)."""
    return odec_run_and_write(experiment, out_dir, jobs, progress, run_fn=run, metrics=METRICS, columns=COLUMNS,
                              plot_fn=plot, names=(CSV_NAME, PNG_NAME))
