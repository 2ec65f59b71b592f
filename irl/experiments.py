"""The thesis's occlusion and noise experiments (chapter 5.4, Fig. 5.3 and 5.6).

For each condition (occlusion fraction, noise level) and batch, a synthetic dataset is
drawn (``demos.synthesize_dataset``) and every learner is fitted on it; ILE, LBA, wall
time, the realised occluded share and the L1 norm of the thesis's softmax weight
comparison are recorded. The design is paired: every condition of a batch uses the
batch's seed (``seed + 10000·batch``), so within a batch all occlusion and noise levels
share the same expert trajectories, the same occlusion draws (random and cover masks
are nested across levels) and the same noise draws, and each learner starts from the
same initial weights; conditions differ only in what they hide and corrupt.
``occlusion_mode`` is ``random``, ``block`` or ``cover`` (``demos``: state-dependent,
the domain's cover states). ``true_weights`` replaces the demonstrator's reward
(``Domain.with_true_weights``; every learner is scored against it). Panels:

- ``occlusion``: ILE vs occlusion 10–40 % at 0 % and 30 % noise (Fig. 5.3a; for
  sorting Fig. 5.6a uses the 30 % row), and run time vs occlusion (Fig. 5.3c / 5.6b);
- ``noise``: ILE vs noise 20–45 % without occlusion (Fig. 5.3b; forest only by default).

Forest uses 10 trajectories of 15 steps, sorting 12 of 135 (the thesis's sizes); the
seed averages 10 batches. Results: one CSV row per (condition, batch, learner), a
summary CSV with mean and standard deviation, and PNG plots.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hrcdata.errors import BadInputError, Interrupted
from hrcdata.interrupts import EXIT_SIGTERM
from hrcdata.fileio import atomic_output_file, write_csv_rows
from hrcdata.irl.learners import TABULAR_LEARNERS
from hrcdata.parallel import run_in_order

METHODS = TABULAR_LEARNERS
# The thesis's sizes (trajectories, steps) per domain; the names (and their aliases)
# are the domains an experiment can run on.
SIZES = {"forest": (10, 15), "sorting-single": (12, 135)}


def experiment_domains() -> tuple[str, ...]:
    from hrcdata.irl.domains import ALIASES
    return (*SIZES, *(alias for alias, name in ALIASES.items() if name in SIZES))
OCCLUSIONS = (0.1, 0.2, 0.3, 0.4)
NOISES = (0.2, 0.25, 0.3, 0.35, 0.4, 0.45)
COLUMNS = ("domain", "panel", "method", "occlusion_mode", "occlusion", "noise", "batch", "seed", "occluded_share",
           "ile", "lba", "ile_boltzmann", "softmax_l1", "time_s", "iterations", "converged", "weights",
           "true_weights")


@dataclass(frozen=True)
class Condition:
    panel: str
    occlusion: float
    noise: float


@dataclass(frozen=True)
class OcclusionExperiment:
    """Which conditions to run. ``quick`` keeps two occlusion and two noise levels."""

    domain: str
    batches: int = 10
    seed: int = 0
    methods: tuple[str, ...] = METHODS
    quick: bool = False
    noise_panel: bool | None = None  # default: forest only (the thesis's Fig. 5.6 has no noise panel)
    occlusion_noises: tuple[float, ...] | None = None  # default: (0, 0.3) forest, (0.3,) sorting
    trajectories: tuple[int, int] | None = None  # (n, length); default: the thesis's sizes
    occlusion_mode: str = "random"
    true_weights: tuple[float, ...] | None = None  # default: the domain's (demonstrator's) weights
    conditions: list[Condition] = field(init=False, default_factory=list)

    def __post_init__(self):
        if self.domain not in experiment_domains():
            raise BadInputError(f"experiment domain must be one of {', '.join(experiment_domains())}, "
                                f"got {self.domain!r}")
        unknown = set(self.methods) - set(METHODS)
        if unknown:
            raise BadInputError(f"unknown methods {sorted(unknown)}; choose from {', '.join(METHODS)}")
        if self.true_weights is not None:
            from hrcdata.irl.domains import get_domain
            # Checked (and normalised to floats) before any worker starts.
            checked = get_domain(self.domain).with_true_weights(self.true_weights)
            object.__setattr__(self, "true_weights", tuple(float(w) for w in checked.mdp.true_weights))
        if self.batches < 1:
            raise BadInputError("need at least one batch")
        from hrcdata.datasets.degrade import OCCLUSION_MODES
        if self.occlusion_mode not in OCCLUSION_MODES:
            raise BadInputError(f"occlusion mode must be one of {', '.join(OCCLUSION_MODES)}, "
                                f"got {self.occlusion_mode!r}")
        occlusions = (0.1, 0.4) if self.quick else OCCLUSIONS
        noises = (0.2, 0.45) if self.quick else NOISES
        occ_noises = self.occlusion_noises or ((0.0, 0.3) if self.domain == "forest" else (0.3,))
        conds = [Condition("occlusion", o, n) for n in occ_noises for o in occlusions]
        if self.noise_panel if self.noise_panel is not None else self.domain == "forest":
            conds += [Condition("noise", 0.0, n) for n in noises]
        object.__setattr__(self, "conditions", conds)

    @property
    def stem(self) -> str:
        """Output file stem: ``forest``, ``forest_block``, ``sorting_cover``, ..., with
        ``_w<weights>`` when the demonstrator's weights are replaced (``forest_w-0.5_-1_0.1``)."""
        stem = self.domain if self.occlusion_mode == "random" else f"{self.domain}_{self.occlusion_mode}"
        if self.true_weights is not None:
            stem += "_w" + "_".join(f"{w:g}" for w in self.true_weights)
        return stem

    @property
    def sizes(self) -> tuple[int, int]:
        from hrcdata.irl.domains import canonical_name
        return self.trajectories or SIZES[canonical_name(self.domain)]

    def tasks(self) -> list[dict]:
        n, length = self.sizes
        out = []
        for cond in self.conditions:
            for b in range(self.batches):
                # Paired: one seed per batch for every condition (module docstring); every
                # learner sees the same dataset.
                seed = self.seed + 10_000 * b
                for method in self.methods:
                    out.append(dict(domain=self.domain, panel=cond.panel, method=method,
                                    occlusion_mode=self.occlusion_mode, occlusion=cond.occlusion,
                                    noise=cond.noise, batch=b, seed=seed, n=n, length=length,
                                    true_weights=self.true_weights))
        return out


def run_task(task: dict) -> dict:
    """Fit one learner on one synthetic dataset; returns a CSV row."""
    from hrcdata.irl.demos import synthesize_dataset
    from hrcdata.irl.domains import get_domain
    from hrcdata.irl.learners import make_learner
    from hrcdata.irl.metrics import evaluate

    domain = get_domain(task["domain"])
    if task.get("true_weights") is not None:
        domain = domain.with_true_weights(task["true_weights"])
    ds = synthesize_dataset(domain, task["n"], task["length"], occlusion=task["occlusion"],
                            noise=task["noise"], seed=task["seed"], occlusion_mode=task["occlusion_mode"])
    learner = make_learner(task["method"], seed=task["seed"])
    t0 = time.perf_counter()
    learner.fit(ds, domain.mdp)
    elapsed = time.perf_counter() - t0
    m = evaluate(domain.mdp, learner.weights_, policy=learner.policy_)
    row = {k: task[k] for k in ("domain", "panel", "method", "occlusion_mode", "occlusion", "noise", "batch", "seed")}
    row.update(occluded_share=float(ds.steps["occluded"].mean()), ile=m["ile"], lba=m["lba"],
               ile_boltzmann=m["ile_boltzmann"], softmax_l1=float(np.abs(m["softmax_difference"]).sum()),
               time_s=elapsed,
               iterations=int(learner.n_iter_), converged=bool(learner.converged_),
               weights=" ".join(f"{w:.6g}" for w in learner.weights_),
               true_weights=" ".join(f"{w:.6g}" for w in domain.mdp.true_weights))
    return row


def run(experiment: OcclusionExperiment, jobs: int = 2, progress: bool = True,
        rows: list | None = None, executor=None) -> list[dict]:
    """All tasks, in ``jobs`` processes; rows in task order. ``rows`` (a list of
    ``len(tasks)`` Nones) receives each row as its fit finishes, so an interrupted run
    keeps the finished ones (``hrcdata.parallel.run_pool`` stops the workers)."""
    tasks = experiment.tasks()
    t0 = time.perf_counter()

    def report(done, row):
        print(f"[{done}/{len(tasks)}] {row['domain']} {row['method']} {row['occlusion_mode']} occlusion "
              f"{row['occlusion']:.2f} noise {row['noise']:.2f} batch {row['batch']}: ILE {row['ile']:.3f}, "
              f"{row['time_s']:.2f}s ({time.perf_counter() - t0:.0f}s elapsed)", file=sys.stderr, flush=True)

    # Each worker is single-threaded numpy work (run_in_order keeps BLAS to one thread).
    return run_in_order(run_task, tasks, jobs, lambda i, t: f"fit {i} ({t['method']})", report if progress else None,
                        rows=rows, executor=executor)


def summarise(rows: list[dict]) -> list[dict]:
    """Mean and standard deviation over batches per (panel, method, occlusion, noise)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        key = (r["domain"], r["panel"], r["method"], r["occlusion_mode"], r["occlusion"], r["noise"])
        groups.setdefault(key, []).append(r)
    out = []
    for (domain, panel, method, mode, occ, noise), rs in groups.items():
        entry = dict(domain=domain, panel=panel, method=method, occlusion_mode=mode, occlusion=occ, noise=noise,
                     batches=len(rs))
        for key in ("occluded_share", "ile", "lba", "ile_boltzmann", "softmax_l1", "time_s"):
            v = np.array([r[key] for r in rs], dtype=float)
            entry[f"{key}_mean"] = float(v.mean())
            entry[f"{key}_std"] = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        entry["converged_share"] = float(np.mean([r["converged"] for r in rs]))
        entry["true_weights"] = rs[0]["true_weights"]
        out.append(entry)
    return out


def plot(summary: list[dict], stem: str, out_dir: Path) -> list[Path]:
    """PNG plots of the summary: ILE vs occlusion, ILE vs noise, time vs occlusion;
    ``stem`` (``OcclusionExperiment.stem``) names the files and titles.

    Each point is the mean over batches with an error bar of ± one standard deviation,
    cut at zero (every metric here is non-negative); learners are offset a little
    along x and drawn with their own markers, so coinciding lines stay visible; the
    legend sits outside the axes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"mmap-birl": ("tab:blue", "o", "-"), "hidden-data-em": ("tab:orange", "s", "--"),
              "map-birl": ("tab:green", "^", ":")}
    written = []
    batches = max((e["batches"] for e in summary), default=0)

    def draw(ax, panel, key, fixed, x_key):
        """One error-bar line per learner: mean ± std of ``key`` against ``x_key`` (in %)."""
        present = [m for m in METHODS if any(e["panel"] == panel and e["method"] == m and fixed(e) for e in summary)]
        for k, method in enumerate(present):
            pts = sorted((e[x_key], e[f"{key}_mean"], e[f"{key}_std"]) for e in summary
                         if e["panel"] == panel and e["method"] == method and fixed(e))
            pts = np.array(pts)
            offset = 0.6 * (k - (len(present) - 1) / 2)  # percentage points
            mean, std = pts[:, 1], pts[:, 2]
            lower = np.minimum(std, np.maximum(mean, 0.0))  # a non-negative metric's bar stops at 0
            c, m, ls = styles.get(method, ("tab:gray", "x", "-"))
            ax.errorbar(100 * pts[:, 0] + offset, mean, yerr=[lower, std], color=c, marker=m, linestyle=ls,
                        capsize=3, markersize=5, label=method)

    def save(fig, axes, name):
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="center left", bbox_to_anchor=(1.0, 0.5), frameon=False)
        fig.tight_layout()
        path = out_dir / name
        with atomic_output_file(path, "wb") as f:
            fig.savefig(f, format="png", dpi=120, bbox_inches="tight")
        plt.close(fig)
        written.append(path)

    bars = f"mean ± std over {batches} batch{'es' * (batches != 1)}"
    occ_noises = sorted({e["noise"] for e in summary if e["panel"] == "occlusion"})
    for key, label in (("ile", "ILE (optimal policy of the learned reward)"),
                       ("ile_boltzmann", "ILE (learner's Boltzmann policy)")):
        if occ_noises:
            fig, axes = plt.subplots(1, len(occ_noises), figsize=(5 * len(occ_noises), 4), squeeze=False)
            for ax, noise in zip(axes[0], occ_noises):
                draw(ax, "occlusion", key, lambda e, n=noise: e["noise"] == n, "occlusion")
                ax.set(xlabel="occlusion (%)", ylabel=f"{label}\n{bars}", title=f"{stem}: {100 * noise:.0f}% noise")
                ax.set_ylim(bottom=0)
            save(fig, axes[0], f"{stem}_{key}_vs_occlusion.png")
        if any(e["panel"] == "noise" for e in summary):
            fig, ax = plt.subplots(figsize=(5, 4))
            draw(ax, "noise", key, lambda e: True, "noise")
            ax.set(xlabel="observation noise (%)", ylabel=f"{label}\n{bars}", title=f"{stem}: no occlusion")
            ax.set_ylim(bottom=0)
            save(fig, [ax], f"{stem}_{key}_vs_noise.png")
    if occ_noises:
        noise = 0.3 if 0.3 in occ_noises else occ_noises[-1]
        fig, ax = plt.subplots(figsize=(5, 4))
        draw(ax, "occlusion", "time_s", lambda e: e["noise"] == noise, "occlusion")
        ax.set(xlabel="occlusion (%)", ylabel=f"wall time per fit (s)\n{bars}", title=f"{stem}: {100 * noise:.0f}% noise",
               yscale="log")
        save(fig, [ax], f"{stem}_time_vs_occlusion.png")
    return written


def output_names(experiment: OcclusionExperiment) -> list[str]:
    """The files a run writes into its folder (CSVs; PNGs named ``<stem>_*.png``)."""
    stem = experiment.stem
    names = [f"occlusion_{stem}.csv", f"occlusion_{stem}_summary.csv", f"occlusion_{stem}_incomplete.csv"]
    keys = ("ile", "ile_boltzmann")
    names += [f"{stem}_{k}_vs_occlusion.png" for k in keys] + [f"{stem}_{k}_vs_noise.png" for k in keys]
    return names + [f"{stem}_time_vs_occlusion.png"]


def run_and_write(experiment: OcclusionExperiment, out_dir: str | Path, jobs: int = 2, progress: bool = True,
                  executor=None) -> dict:
    """Run, then write ``occlusion_<stem>.csv``, ``occlusion_<stem>_summary.csv`` and the
    PNGs ``<stem>_*.png``; the stem is the domain, with ``_<mode>`` for block or cover occlusion.

    Interrupted (Ctrl-C, SIGTERM), the rows of the fits that finished are written to
    ``occlusion_<stem>_incomplete.csv`` and ``Interrupted`` says how many of how many."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = experiment.stem
    rows: list = [None] * len(experiment.tasks())
    try:
        run(experiment, jobs=jobs, progress=progress, rows=rows, executor=executor)
    except (KeyboardInterrupt, SystemExit) as stop:
        if isinstance(stop, SystemExit) and stop.code != EXIT_SIGTERM:
            raise
        finished = [r for r in rows if r is not None]
        partial = out_dir / f"occlusion_{stem}_incomplete.csv"
        if finished:
            write_csv_rows(partial, finished, COLUMNS)
        kept = f"; the {len(finished)} finished rows are in {partial}" if finished else ""
        raise Interrupted(EXIT_SIGTERM if isinstance(stop, SystemExit) else 130,
                          f"interrupted after {len(finished)}/{len(rows)} fits{kept}") from None
    (out_dir / f"occlusion_{stem}_incomplete.csv").unlink(missing_ok=True)  # from an earlier, interrupted run
    summary = summarise(rows)
    raw = out_dir / f"occlusion_{stem}.csv"
    summ = out_dir / f"occlusion_{stem}_summary.csv"
    write_csv_rows(raw, rows, COLUMNS)
    write_csv_rows(summ, summary, list(summary[0].keys()))
    pngs = plot(summary, stem, out_dir)
    return {"rows": rows, "summary": summary, "files": [raw, summ, *pngs]}
