"""The thesis's Table 6.2 trend and its robustness claim, on the sorting team (chapter 6.2.2).

For every seed an expert dataset of ``max(sizes) / steps`` episodes is drawn
(``team_data.expert_team_dataset``); each size takes its first episodes, so the
smaller datasets are prefixes of the larger ones (a paired design: every learner and
size of a seed sees the same expert episodes). Each learner (``dec-airl``,
``central-airl``, ``bc``) is trained with its defaults on each size, then scored:

- LBA per agent (``team_metrics.learned_behavior_accuracy``: every joint state the
  expert team can be in counts once; ``lba_occupancy`` weights them as the
  demonstrations do);
- executed beside the scripted human (``team_metrics.execute``, greedy robot, the same
  episodes for every learner): adverse interactions, correct placements and return per
  episode, with the human's state seen exactly, and seen through a noisy channel (the
  robot's interaction factor sensed, or inferred from the noisy view).

The channel is a flip rate (a known onion prediction seen flipped) or the observation
model of a dataset (e.g. one extracted from recordings). Outputs: one CSV row per
(seed, learner, size), a summary CSV (mean, std, min, max over seeds) and a PNG whose
error bars span the range over seeds (so they stay inside each metric's range).
"""

from __future__ import annotations

import csv
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.fileio import atomic_output_file, write_csv_rows
from hrcdata.parallel import run_in_order

LEARNERS = ("dec-airl", "central-airl", "bc")
SIZES = (1000, 5000, 10000, 25000)
METRICS = ("lba_robot", "lba_human", "lba_occupancy_robot", "lba_occupancy_human", "adverse", "correct", "return",
           "adverse_noisy", "correct_noisy", "adverse_noisy_inferred", "correct_noisy_inferred", "time_s")
COLUMNS = ("learner", "pairs", "seed", *METRICS, "iterations", "flip_rate", "channel")


@dataclass(frozen=True)
class TeamExperiment:
    """What to run: learners × data sizes (joint expert pairs) × seeds."""

    learners: tuple[str, ...] = LEARNERS
    sizes: tuple[int, ...] = SIZES
    seeds: int = 3
    seed: int = 0
    flip_rate: float = 0.3  # the noisy channel, unless observation_model is given
    observation_model: np.ndarray | None = None
    channel: str = "flip"  # a name for the channel in the outputs
    iterations: int | None = None  # default: each learner's own
    episodes: int = 200  # executed per evaluation
    steps: int = 100  # per expert episode

    def __post_init__(self):
        unknown = set(self.learners) - set(LEARNERS)
        if unknown:
            raise BadInputError(f"unknown learners {sorted(unknown)}; choose from {', '.join(LEARNERS)}")
        if not self.sizes or min(self.sizes) < self.steps:
            raise BadInputError(f"data sizes must be at least one episode ({self.steps} pairs)")
        if self.seeds < 1 or self.episodes < 1:
            raise BadInputError("need at least one seed and one evaluation episode")
        if not 0.0 <= self.flip_rate <= 1.0:
            raise BadInputError(f"flip rate must be in [0, 1], got {self.flip_rate}")

    def tasks(self) -> list[dict]:
        return [dict(learner=learner, pairs=int(size), seed=self.seed + k, flip_rate=self.flip_rate,
                     observation_model=self.observation_model, channel=self.channel, iterations=self.iterations,
                     episodes=self.episodes, steps=self.steps, max_pairs=int(max(self.sizes)))
                for k in range(self.seeds) for learner in self.learners for size in sorted(self.sizes)]


def prefix_demonstrations(seed: int, max_pairs: int, pairs: int, steps: int):
    """The first ``pairs // steps`` episodes of the seed's expert dataset, as joint pairs."""
    from hrcdata.datasets.trajectories import TrajectoryDataset
    from hrcdata.irl.team_data import TeamDemonstrations, expert_team_dataset

    ds = expert_team_dataset(-(-max_pairs // steps), seed=seed, max_steps=steps)
    keep = ds.steps["episode"] < pairs // steps
    return TeamDemonstrations.from_dataset(TrajectoryDataset(ds.meta, ds.steps[keep], ds.observation_model))


def run_task(task: dict) -> dict:
    """Train one learner on one data size and score it; returns a CSV row."""
    import torch

    from hrcdata.irl import team_metrics
    from hrcdata.irl.domains import sorting_team
    from hrcdata.irl.team_learners import make_team_learner

    torch.set_num_threads(1)
    demos = prefix_demonstrations(task["seed"], task["max_pairs"], task["pairs"], task["steps"])
    overrides = {"seed": task["seed"]}
    if task["iterations"] is not None:
        overrides["iterations"] = task["iterations"]
    model = make_team_learner(task["learner"], **overrides)
    t0 = time.perf_counter()
    model.fit(demos)
    elapsed = time.perf_counter() - t0
    O = task["observation_model"]
    if O is None:
        O = sorting_team.observation_model(task["flip_rate"])
    runs = {"": {}, "_noisy": {"observation_model": O},
            "_noisy_inferred": {"observation_model": O, "interaction": "inferred"}}
    row = {k: task[k] for k in ("learner", "pairs", "seed", "flip_rate", "channel")}
    for agent in ("robot", "human"):
        row[f"lba_{agent}"] = model.metrics_[agent]["lba"]
        row[f"lba_occupancy_{agent}"] = model.metrics_[agent]["lba_occupancy"]
    for suffix, kwargs in runs.items():
        ex = team_metrics.execute(model.policies_, episodes=task["episodes"], seed=task["seed"] + 1, **kwargs)
        row[f"adverse{suffix}"], row[f"correct{suffix}"] = ex["adverse_mean"], ex["correct_mean"]
        if not suffix:
            row["return"] = ex["return_mean"]
    row.update(time_s=elapsed, iterations=int(model.n_iter_))
    return row


def run(experiment: TeamExperiment, jobs: int, progress: bool = True) -> list[dict]:
    """All tasks in ``jobs`` processes (one torch thread each); rows in task order."""
    tasks = experiment.tasks()
    t0 = time.perf_counter()

    def report(done, row):
        print(f"[{done}/{len(tasks)}] {row['learner']} {row['pairs']} pairs seed {row['seed']}: LBA robot "
              f"{row['lba_robot']:.3f} human {row['lba_human']:.3f}, adverse (noisy view) "
              f"{row['adverse_noisy']:.2f}, {row['time_s']:.0f}s ({time.perf_counter() - t0:.0f}s elapsed)",
              file=sys.stderr, flush=True)

    # hrcdata.parallel: an interrupt stops every worker at once.
    return run_in_order(run_task, tasks, jobs, lambda i, t: f"fit {i} ({t['learner']})", report if progress else None)


def summarise(rows: list[dict]) -> list[dict]:
    """Mean, std (ddof 1), min and max over seeds per (learner, pairs)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["learner"], r["pairs"]), []).append(r)
    out = []
    for (learner, pairs), rs in sorted(groups.items(), key=lambda kv: (LEARNERS.index(kv[0][0]), kv[0][1])):
        entry = {"learner": learner, "pairs": pairs, "seeds": len(rs)}
        for key in METRICS:
            v = np.array([r[key] for r in rs], dtype=float)
            entry.update({f"{key}_mean": float(v.mean()), f"{key}_std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
                          f"{key}_min": float(v.min()), f"{key}_max": float(v.max())})
        out.append(entry)
    return out


def read_summary(path: str | Path) -> list[dict]:
    """A summary CSV back as rows (numbers as numbers), e.g. to redraw its PNG."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [{k: (v if k == "learner" else float(v)) for k, v in r.items()} for r in rows]


def plot(summary: list[dict], path: Path, channel: str) -> Path:
    """Four panels against the number of expert pairs: LBA robot, LBA human, adverse
    interactions per episode with a noisy view of the human (interaction factor sensed;
    inferred). Mean over seeds; bars span min..max over seeds; legend below the axes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"dec-airl": ("tab:blue", "o"), "central-airl": ("tab:orange", "s"), "bc": ("tab:green", "^")}
    panels = (("lba_robot", "LBA, robot"), ("lba_human", "LBA, human"),
              ("adverse_noisy", f"adverse interactions / episode\nnoisy view of the human ({channel}), sensed"),
              ("adverse_noisy_inferred", f"adverse interactions / episode\nnoisy view ({channel}), inferred"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.0))
    for ax, (key, label) in zip(axes, panels):
        for k, learner in enumerate(l for l in LEARNERS if any(e["learner"] == l for e in summary)):
            pts = sorted((e["pairs"], e[f"{key}_mean"], e[f"{key}_min"], e[f"{key}_max"])
                         for e in summary if e["learner"] == learner)
            x, mean, lo, hi = (np.array(c, dtype=float) for c in zip(*pts))
            color, marker = styles[learner]
            # Learners side by side at each size, so bars do not hide each other.
            shift = x * 1.06 ** (k - 1)
            ax.errorbar(shift, mean, yerr=[mean - lo, hi - mean], color=color, marker=marker, capsize=3,
                        label=learner)
        ax.set_xscale("log")
        ax.set(xlabel="expert joint pairs", ylabel=label)
        # Limits from the data (LBA in [0, 1], counts from 0 up), with a margin so
        # markers at the bounds stay whole; the bars themselves never leave the range.
        if key.startswith("lba"):
            bottom = max(0.0, min(0.9, min(e[f"{key}_min"] for e in summary) - 0.02))
            margin = 0.03 * (1.0 - bottom)
            ax.set_ylim(bottom - (margin if bottom == 0.0 else 0.0), 1.0 + margin)
        else:
            top = max(0.1, 1.15 * max(e[f"{key}_max"] for e in summary))
            ax.set_ylim(-0.03 * top, top)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False)
    fig.suptitle("Sorting team: Dec-AIRL vs centralised AIRL vs BC (thesis Table 6.2 trend); bars: range over seeds")
    fig.tight_layout(rect=(0, 0.07, 1, 0.95))
    with atomic_output_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=120)
    plt.close(fig)
    return path


def run_and_write(experiment: TeamExperiment, out_dir: str | Path, jobs: int, progress: bool = True) -> dict:
    """Run, then write ``dec_airl.csv``, ``dec_airl_summary.csv`` and ``dec_airl.png``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    rows = run(experiment, jobs=jobs, progress=progress)
    summary = summarise(rows)
    raw, summ, png = out_dir / "dec_airl.csv", out_dir / "dec_airl_summary.csv", out_dir / "dec_airl.png"
    write_csv_rows(raw, rows, COLUMNS, float_digits=6)
    write_csv_rows(summ, summary, list(summary[0].keys()), float_digits=6)
    plot(summary, png, experiment.channel)
    return {"rows": rows, "summary": summary, "files": [raw, summ, png], "wall_s": time.perf_counter() - t0,
            "load_average": {"start": load_before, "end": os.getloadavg()}}
