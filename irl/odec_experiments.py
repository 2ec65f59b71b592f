"""The thesis's Table 7.1 (urban firefighting, 7.3.1): oDec-AIRL against Dec-AIRL with
every agent always present, on the open firefighting team (``firefighting_open``).

For each team size (at most 2, at most 3 agents) and seed:

- **oDec-AIRL** (``odec_airl.ODecAIRL``) trained on the open expert's data
  (``firefighting_open_data.expert_open_team_dataset``: agent_0 starts alone and calls
  the others in when the call pays);
- **Dec-AIRL**, the closed baseline (``ClosedTeamDecAIRL``): the same learner, the
  same networks and hyperparameters, with the team fixed to everyone from the first
  step, in training (its rollouts run in ``FirefightingOpenBatchEnv(closed=True)``) and in its expert data
  (``closed_expert_rollouts``). Its team id input is then the same in every row, so the
  conditioning carries nothing: it is Dec-AIRL (``odec_airl``'s docstring: Dec-AIRL is
  the case with every agent present).

The closed expert (a choice the thesis leaves open; it says only that in Dec-AIRL "all
agents are present throughout the task duration"): the same scripted expert
(``firefighting_open.expert_action``, the same targets and walks), with every possible
agent present from t = 0 at the team's start cell (where a called agent would enter:
choice 3 of ``firefighting_open``), drawn as the open team's start is. With the team full
CallAgent changes nothing (choice 4), and the expert never picks it (it calls only while
the team is not full). Nothing else differs, so the two experts differ exactly in
openness. The open and closed datasets of a seed share their start cells (the same
seed stream), a paired design.

Evaluation: each learned policy acts by its most probable action (the first one on a
tie; ``TeamPolicy.action``'s rule), so an episode depends only on its start cell;
every policy is therefore rolled out once from each of the nine start cells, which is
the exact mean over the env's uniform start draw (a sampled-start estimate would only
add noise). Held-out data is not possible in this domain beyond that: the expert is
deterministic given its start cell, so 30 training episodes hold (nearly) all nine
starts (``train_start_cells`` in the CSV says how many); what is held out is the
learner's own trajectories, which leave the expert's support where it errs. Per
policy: the steps each agent is active (present) per episode, the episode reward
(the domain's: ``firefighting_open`` choice 8), the episode length and the share of
episodes that put every fire out within ``max_steps``; the two scripted experts are
measured the same way as the reference (one row each per team size: they are
deterministic, so they have no spread over seeds).

What to expect in this domain (measured, the default run of 2026-12-25 and the experts'
rows): the called agents are active for fewer steps than agent_0 under oDec-AIRL, as in
the thesis, but the closed team's episode reward is the HIGHER one, for the experts and
for both learners, which follow their experts (LBA 0.91-0.96). The reason is in the
rules, not the learners: the open expert calls agent_1 at t = 0 from every start cell
(it enters at t = 1) and agent_2 within the first three steps, so the open team is the
closed team a call step late. Extinguishing work is conserved (18 tenths, one per
agent-step of Extinguish), so an agent present from t = 0 costs only its walk, and the
closed team finishes sooner: 12.89 steps and 25.78 agent-steps against 13.89 and 26.78
(at most 2 agents), 9.33 and 28.0 against 11.44 and 29.22 (at most 3). Fewer steps and
fewer agent-steps: under any reward +removed − w_step·step − w_present·present with
positive weights (choice 8) the closed team wins. The thesis's direction needs agents
whose presence costs more than they save for part of the episode, which this domain's
rules (choices 3, 4, 8 of ``firefighting_open``) do not give.

Outputs (``run_and_write``): ``odec_airl_firefighting-open.csv`` (one row per team size,
learner, seed; the experts' rows have an empty seed) and ``odec_airl_firefighting-open.png``
(per team size, steps active per agent and episode reward, mean ± std over seeds).
"""

from __future__ import annotations

import csv
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.fileio import atomic_output_file
from hrcdata.irl import firefighting_open as F
from hrcdata.irl import firefighting_open_env as FE
from hrcdata.irl.odec_airl import ODecAIRL
from hrcdata.irl.open_teams import OpenTeamDemonstrations, open_team_lba
from hrcdata.parallel import run_in_order

DOMAIN = F.NAME
LEARNERS = ("odec-airl", "dec-airl")
EXPERTS = ("expert-open", "expert-closed")
STEM = f"odec_airl_{DOMAIN}"
CSV_NAME, PNG_NAME = f"{STEM}.csv", f"{STEM}.png"
METRICS = ("active_agent_0", "active_agent_1", "active_agent_2", "reward", "length", "finished")
COLUMNS = ("max_agents", "learner", "seed", *METRICS, "lba_min", "train_pairs", "train_start_cells",
           "iterations", "time_s")
DEFAULT_ITERATIONS = 50  # 12 fits: 600 s on 2 cores shared with other work (the CLI verb's docstring)
DEFAULT_EPISODES = 30  # expert episodes per dataset (tools/bench_odec_airl.py's)


# ----------------------------------------------------------------------- the closed team
def make_env(n_envs: int, max_agents: int, closed: bool, seed=0, max_steps: int = F.MAX_STEPS):
    return FE.FirefightingOpenBatchEnv(n_envs, max_agents, seed=seed, max_steps=max_steps, closed=closed)


def rollouts(act, max_agents: int, closed: bool, start_cells=None, episodes: int | None = None, seed=0,
             max_steps: int = F.MAX_STEPS) -> dict:
    """The first episode of each team under ``act(local [n, N], team [n]) -> actions [n, N]``:
    from the given ``start_cells`` (one team each), or from ``episodes`` start cells drawn
    from ``seed`` (as ``firefighting_open_data.expert_rollouts`` draws them). Returns arrays
    ``local`` / ``action`` [n, max_steps, N] (-1 absent or past the end), ``team`` [n,
    max_steps], ``reward`` [n, max_steps], ``length`` [n], ``done`` [n] (every fire out),
    ``start`` [n], ``active`` [n, N] (steps each agent was present) and ``return`` [n]."""
    if start_cells is not None:
        start_cells = np.asarray(start_cells, dtype=np.int64)
        env = make_env(len(start_cells), max_agents, closed, seed=seed, max_steps=max_steps)
        env.reset()
        env._start(np.arange(len(start_cells)), start_cells)
    else:
        env = make_env(int(episodes), max_agents, closed, seed=seed, max_steps=max_steps)
        env.reset()
    start = env.cells[:, 0].copy()   # before the episodes move the agents
    out = {**FE.first_episodes(env, act, max_steps), "start": start}
    out["active"] = (out["local"] >= 0).sum(axis=1)
    out["return"] = out["reward"].sum(axis=1)
    return out


def expert_act(max_agents: int):
    return lambda local, team: FE.expert_actions(local, team, max_agents)


def greedy_act(tables: np.ndarray):
    """The most probable action (first on a tie) of policy tables [N, 2^N, 7560, 6]."""
    best = np.argmax(np.nan_to_num(tables, nan=-1.0), axis=-1)  # [N, 2^N, S]
    N = tables.shape[0]

    def act(local, team):
        agent = np.broadcast_to(np.arange(N), local.shape)
        a = best[agent, np.broadcast_to(team[:, None], local.shape), np.maximum(local, 0)]
        return np.where(local >= 0, a, 0)
    return act


def closed_expert_rollouts(episodes: int, max_agents: int, seed: int = 0, max_steps: int = F.MAX_STEPS) -> dict:
    """The closed expert's episodes (module docstring), start cells drawn from ``seed`` as
    ``expert_open_team_dataset(episodes, max_agents, seed)`` draws its own."""
    trajectory_seed, _ = np.random.SeedSequence(seed).spawn(2)
    return rollouts(expert_act(max_agents), max_agents, closed=True, episodes=episodes, seed=trajectory_seed,
                    max_steps=max_steps)


def demonstrations_from_rollouts(roll: dict, max_agents: int) -> OpenTeamDemonstrations:
    """Joint expert pairs of fully seen rollouts, as ``OpenTeamDemonstrations.from_dataset``
    reads them from a dataset (the tests hold the two equal on the open expert): the
    successor is the next step, and an episode's last step is terminal when it put the
    last fire out (``done``)."""
    states, actions, team, nxt, nxt_team, terminal = [], [], [], [], [], []
    for k in range(len(roll["length"])):
        n = int(roll["length"][k])
        s, a, c = roll["local"][k, :n], roll["action"][k, :n], roll["team"][k, :n]
        states.append(s)
        actions.append(a)
        team.append(c)
        nxt.append(np.concatenate([s[1:], np.full((1, max_agents), -1)]))
        nxt_team.append(np.concatenate([c[1:], [-1]]))
        last = np.zeros(n, dtype=bool)
        last[-1] = bool(roll["done"][k])
        terminal.append(last)
    cat = lambda xs: np.concatenate(xs).astype(np.int64)  # noqa: E731
    return OpenTeamDemonstrations(cat(states), cat(actions), cat(team), cat(nxt), cat(nxt_team),
                                  np.concatenate(terminal), F.agents(max_agents),
                                  {"episodes": len(roll["length"]), "pairs": int(roll["length"].sum())})


def closed_expert_support(max_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """(team, agent, local state) triples the closed expert reaches from the nine start
    cells, and how often (``open_teams.expert_support`` for the closed team)."""
    roll = rollouts(expert_act(max_agents), max_agents, closed=True, start_cells=np.arange(F.N_CELLS))
    counts: dict[tuple[int, int, int], int] = {}
    for k in range(F.N_CELLS):
        for t in range(int(roll["length"][k])):
            for i in range(max_agents):
                key = (int(roll["team"][k, t]), i, int(roll["local"][k, t, i]))
                counts[key] = counts.get(key, 0) + 1
    keys = np.array(sorted(counts), dtype=np.int64)
    return keys, np.array([counts[tuple(k)] for k in keys], dtype=np.float64)


class ClosedTeamDecAIRL(ODecAIRL):
    """Dec-AIRL on the closed firefighting team: ``ODecAIRL`` whose rollouts run in
    ``FirefightingOpenBatchEnv(closed=True)`` (every agent present from the first step), trained on closed
    expert pairs; LBA on the closed expert's support (module docstring)."""

    name = "dec-airl"

    def _setup(self, demos: OpenTeamDemonstrations) -> None:
        if isinstance(demos, OpenTeamDemonstrations) and not demos.present.all():
            raise BadInputError("the closed-team Dec-AIRL baseline trains on closed-team pairs (every agent "
                                "present throughout: `hrcdata expert firefighting-open --closed`); these have "
                                "absent agents (train odec-airl on an open team's data)")
        super()._setup(demos)

    def _make_env(self, n_envs: int, max_agents: int, seed):
        return make_env(n_envs, max_agents, closed=True, seed=seed)

    def score(self, tables: np.ndarray) -> dict:
        triples, weights = closed_expert_support(self.max_agents_)
        return open_team_lba(tables, self.max_agents_, triples, weights)


# ----------------------------------------------------------------------- the experiment
@dataclass(frozen=True)
class OpenTeamExperiment:
    """What to run: team sizes × {oDec-AIRL, Dec-AIRL} × seeds."""

    max_agents: tuple[int, ...] = F.MAX_AGENTS_CHOICES
    seeds: int = 3
    seed: int = 0
    iterations: int = DEFAULT_ITERATIONS
    episodes: int = DEFAULT_EPISODES  # expert episodes per training dataset

    def __post_init__(self):
        if not self.max_agents:
            raise BadInputError("give at least one team size (--max-agents 2 and/or 3)")
        for n in self.max_agents:
            F.agents(n)
        if len(set(self.max_agents)) != len(self.max_agents):
            raise BadInputError(f"team sizes repeat: {list(self.max_agents)}")
        if self.seeds < 1:
            raise BadInputError(f"need at least one seed, got {self.seeds}")
        if self.iterations < 1:
            raise BadInputError(f"iterations must be positive, got {self.iterations}")
        if self.episodes < 1:
            raise BadInputError(f"need at least one expert episode, got {self.episodes}")

    def tasks(self) -> list[dict]:
        return [dict(max_agents=n, learner=learner, seed=self.seed + k, iterations=self.iterations,
                     episodes=self.episodes)
                for n in sorted(self.max_agents) for k in range(self.seeds) for learner in LEARNERS]


def _metrics_row(roll: dict, max_agents: int) -> dict:
    row = {f"active_agent_{i}": float(roll["active"][:, i].mean()) if i < max_agents else None
           for i in range(len(F.ALL_AGENTS))}
    row.update(reward=float(roll["return"].mean()), length=float(roll["length"].mean()),
               finished=float(roll["done"].mean()))
    return row


def evaluate(act, max_agents: int, closed: bool) -> dict:
    """Metrics of a policy rolled out once from each of the nine start cells."""
    return _metrics_row(rollouts(act, max_agents, closed, start_cells=np.arange(F.N_CELLS)), max_agents)


def expert_rows(max_agents: int) -> list[dict]:
    return [{"max_agents": max_agents, "learner": name, "seed": None, **evaluate(expert_act(max_agents), max_agents,
                                                                                 closed=name == "expert-closed")}
            for name in EXPERTS]


def training_demonstrations(learner: str, max_agents: int, seed: int, episodes: int) -> OpenTeamDemonstrations:
    from hrcdata.irl.firefighting_open_data import expert_open_team_dataset

    if learner == "odec-airl":
        return OpenTeamDemonstrations.from_dataset(expert_open_team_dataset(episodes, max_agents, seed=seed))
    return demonstrations_from_rollouts(closed_expert_rollouts(episodes, max_agents, seed=seed), max_agents)


def run_task(task: dict) -> dict:
    """Train one learner on one team size and seed, roll it out; returns a CSV row."""
    import torch

    from hrcdata.irl.dec_airl import AIRLConfig

    torch.set_num_threads(1)
    N, learner = task["max_agents"], task["learner"]
    demos = training_demonstrations(learner, N, task["seed"], task["episodes"])
    cls = ODecAIRL if learner == "odec-airl" else ClosedTeamDecAIRL
    model = cls(AIRLConfig(iterations=task["iterations"], seed=task["seed"]))
    t0 = time.perf_counter()
    model.fit(demos, log_every=task["iterations"])
    elapsed = time.perf_counter() - t0
    row = {"max_agents": N, "learner": learner, "seed": task["seed"],
           **evaluate(greedy_act(model.policies_), N, closed=learner == "dec-airl"),
           "lba_min": min(m["lba"] for m in model.metrics_.values()), "train_pairs": len(demos),
           "train_start_cells": _start_cells(demos), "iterations": int(model.n_iter_), "time_s": elapsed}
    return row


def _start_cells(demos: OpenTeamDemonstrations) -> int:
    """Distinct start cells in the demonstrations (agent_0's cell at each episode's first pair)."""
    first = np.ones(len(demos), dtype=bool)
    # A pair starts an episode where the previous pair's successor is not this pair.
    same = (demos.next_states[:-1] == demos.states[1:]).all(axis=1) & (demos.next_team[:-1] == demos.team[1:])
    first[1:] = ~same
    return int(len(np.unique(demos.states[first, 0] % F.N_CELLS)))


def run(experiment: OpenTeamExperiment, jobs: int, progress: bool = True) -> list[dict]:
    """Every task on ``jobs`` processes (one torch thread each), then the experts' rows;
    rows in task order."""
    tasks = experiment.tasks()
    t0 = time.perf_counter()

    def report(done, row):
        active = " / ".join(f"{row[f'active_agent_{i}']:.2f}" for i in range(row["max_agents"]))
        print(f"[{done}/{len(tasks)}] {row['learner']} ≤{row['max_agents']} agents seed {row['seed']}: active "
              f"{active}, reward {row['reward']:.2f}, finished {row['finished']:.2f}, LBA min "
              f"{row['lba_min']:.3f}, {row['time_s']:.0f}s ({time.perf_counter() - t0:.0f}s elapsed)",
              file=sys.stderr, flush=True)

    rows = run_in_order(run_task, tasks, jobs, lambda i, t: f"fit {i} ({t['learner']}, {t['max_agents']} agents)",
                        report if progress else None)
    experts = [r for n in sorted(experiment.max_agents) for r in expert_rows(n)]
    return rows + experts


def summarise(rows: list[dict], metrics: tuple[str, ...] = METRICS) -> list[dict]:
    """Mean and std (ddof 1; 0 with one row) over seeds per (team size, learner), of
    ``metrics`` (Table 7.1's by default; ``assembly_open_experiments`` gives Table 7.2's)."""
    order = LEARNERS + EXPERTS
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["max_agents"], r["learner"]), []).append(r)
    out = []
    for (n, learner), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], order.index(kv[0][1]))):
        entry = {"max_agents": n, "learner": learner, "seeds": len(rs)}
        for key in metrics:
            if rs[0][key] is None:
                entry[f"{key}_mean"] = entry[f"{key}_std"] = None
                continue
            v = np.array([r[key] for r in rs], dtype=float)
            entry[f"{key}_mean"] = float(v.mean())
            entry[f"{key}_std"] = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        out.append(entry)
    return out


def table(summary: list[dict]) -> list[str]:
    """The printed table: one line per (team size, learner), mean ± std over seeds."""
    lines = [f"{'max':>3s} {'learner':14s} {'seeds':>5s} {'active agent_0':>15s} {'active agent_1':>15s} "
             f"{'active agent_2':>15s} {'episode reward':>15s} {'length':>13s} {'finished':>8s}"]
    for e in summary:
        cell = lambda k: "-" if e[f"{k}_mean"] is None else f"{e[f'{k}_mean']:.2f} ± {e[f'{k}_std']:.2f}"  # noqa: E731
        lines.append(f"{e['max_agents']:>3d} {e['learner']:14s} {e['seeds']:>5d} {cell('active_agent_0'):>15s} "
                     f"{cell('active_agent_1'):>15s} {cell('active_agent_2'):>15s} {cell('reward'):>15s} "
                     f"{cell('length'):>13s} {e['finished_mean']:>8.2f}")
    return lines


def write_csv(path: Path, rows: list[dict], columns: tuple[str, ...] = COLUMNS) -> None:
    with atomic_output_file(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def plot(summary: list[dict], path: Path) -> Path:
    """Per team size (rows): steps active per agent, grouped by learner, and episode
    reward per learner; bars are means over seeds, whiskers ± one std; the experts
    hatched (references, no spread)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted({e["max_agents"] for e in summary})
    colors = {"odec-airl": "tab:blue", "dec-airl": "tab:orange", "expert-open": "lightsteelblue",
              "expert-closed": "navajowhite"}
    fig, axes = plt.subplots(len(sizes), 2, figsize=(11, 3.8 * len(sizes)), squeeze=False)
    for row, n in zip(axes, sizes):
        entries = [e for e in summary if e["max_agents"] == n]
        width = 0.8 / len(entries)
        for k, e in enumerate(entries):
            hatch = "//" if e["learner"] in EXPERTS else None
            x = np.arange(n) + (k - (len(entries) - 1) / 2) * width
            mean = [e[f"active_agent_{i}_mean"] for i in range(n)]
            std = [e[f"active_agent_{i}_std"] for i in range(n)]
            row[0].bar(x, mean, width, yerr=std, capsize=3, color=colors[e["learner"]], hatch=hatch,
                       edgecolor="grey", label=e["learner"])
            row[1].bar(k, e["reward_mean"], 0.7, yerr=e["reward_std"], capsize=3, color=colors[e["learner"]],
                       hatch=hatch, edgecolor="grey")
        row[0].set_xticks(np.arange(n), [f"agent_{i}" for i in range(n)])
        row[0].set(ylabel="steps active per episode", title=f"at most {n} agents: steps each agent is present")
        row[1].set_xticks(np.arange(len(entries)), [e["learner"] for e in entries])
        row[1].set(ylabel="episode reward", title=f"at most {n} agents: episode reward (domain's)")
        row[1].axhline(0, color="black", lw=0.6)
        for ax in row:
            ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False)
    fig.suptitle("Open firefighting (thesis Table 7.1): oDec-AIRL vs Dec-AIRL (every agent present)\n"
                 "greedy rollouts from the 9 start cells; whiskers ± std over seeds; experts hatched")
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    with atomic_output_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
    return path


def run_and_write(experiment, out_dir: str | Path, jobs: int, progress: bool = True, *, run_fn=None,
                  metrics: tuple[str, ...] = METRICS, columns: tuple[str, ...] = COLUMNS, plot_fn=None,
                  names: tuple[str, str] = (CSV_NAME, PNG_NAME)) -> dict:
    """Run, then write the CSV and the PNG into ``out_dir``: Table 7.1's by default;
    another open-team experiment (``assembly_open_experiments``, Table 7.2) passes its own
    ``run_fn``, metrics, columns, ``plot_fn`` and file names."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = (run if run_fn is None else run_fn)(experiment, jobs=jobs, progress=progress)
    summary = summarise(rows, metrics)
    csv_path, png_path = out_dir / names[0], out_dir / names[1]
    write_csv(csv_path, rows, columns)
    (plot if plot_fn is None else plot_fn)(summary, png_path)
    return {"rows": rows, "summary": summary, "files": [csv_path, png_path], "wall_s": time.perf_counter() - t0}
