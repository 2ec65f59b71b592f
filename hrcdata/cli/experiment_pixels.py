"""`hrcdata experiment occlusion-from-pixels --out DIR`: the thesis's Fig. 5.3 / 5.6
(ILE of MMAP-BIRL, HiddenDataEM and MAP-BIRL as occlusion grows) on datasets made from
the sorting cell's pixels instead of drawn from a sampler.

Design (paired, as `hrcdata experiment occlusion`): each seed is one batch of
`--episodes` episodes of `--seconds`; every occlusion level of a batch records the same
episodes (the cell's seed), differing only in how long the passer-by of each episode
stands in front of cam_robot, the camera facing the human (`--stops`: shares of the
episode). Each (level, batch) is recorded and extracted in the workers that simulate it
(`hrcdata.extraction.simulated`, nothing kept on disk), as the demo does: the shipped
detector and labeler, the step rule; the observation model of each agent is estimated
from the extracted steps' ground truth (`obs-model`); every learner is fitted on the
human's extracted trajectories with it, and scored against the human's true reward (ILE,
LBA). Each row also carries what the level did to the data: the human's steps, the share
flagged occluded, and the flag against the cell's visibility truth (precision, recall).

Outputs in DIR: occlusion_from_pixels.csv (one row per level, batch and learner),
occlusion_from_pixels_summary.csv (mean and standard deviation over batches) and
occlusion_from_pixels.png (ILE and LBA against the realised occluded share). The
direction is reported as measured: the thesis's ILE(MMAP-BIRL) <= ILE(HiddenDataEM) <
ILE(MAP-BIRL) is a claim to test here, not an assumption.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path

import click
import numpy as np

from hrcdata.cli.options import build_config, jobs_option, knob_options, overwrite_option, quiet_option, resolve_jobs_for_cli
from hrcdata.config import Range, check_knobs, knob
from hrcdata.errors import BadInputError

AGENT = "human"
STEM = "occlusion_from_pixels"
COLUMNS = ("stop_share", "stop_s", "batch", "seed", "method", "episodes", "human_steps", "occluded_share",
           "flag_precision", "flag_recall", "ile", "lba", "iterations", "fit_time_s")


@dataclass(frozen=True)
class PixelsExperimentConfig:
    """The experiment's sizes (their defaults are the only ones)."""

    stops: str = knob("0,0.3,0.6", "shares of each episode the passer-by stands in front of cam_robot (the occlusion "
                                   "levels; comma-separated, each in [0, 1])")
    batches: int = knob(2, "batches (seeds) per level", Range(1, 100, integer=True))
    episodes: int = knob(3, "episodes per batch", Range(1, 100, integer=True))
    seconds: float = knob(60.0, "length of each episode", Range(5.0, 600.0), unit="s")
    width: int = knob(320, "camera image width", Range(64, 4096, integer=True), unit="px")
    height: int = knob(240, "camera image height", Range(48, 4096, integer=True), unit="px")
    methods: str = knob("mmap-birl,hidden-data-em,map-birl", "comma-separated learners fitted on the human's steps")
    seed: int = knob(0, "seed of the first batch (batch b records seed + 1000 b)", Range(0, integer=True))

    def __post_init__(self):
        check_knobs(self)
        shares = self.stop_shares
        if not shares or any(not 0.0 <= s <= 1.0 for s in shares) or len(set(shares)) != len(shares):
            raise BadInputError(f"--stops must be distinct shares in [0, 1], got {self.stops!r}")

    @property
    def stop_shares(self) -> tuple[float, ...]:
        try:
            return tuple(float(s) for s in self.stops.split(",") if s.strip())
        except ValueError:
            raise BadInputError(f"--stops must be comma-separated numbers, got {self.stops!r}") from None

    @property
    def method_names(self) -> tuple[str, ...]:
        return tuple(m.strip() for m in self.methods.split(",") if m.strip())


@click.command("occlusion-from-pixels")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("experiments"), show_default=True,
              help="Folder for the CSVs and the PNG (it may hold other results; this run's files are refused unless "
                   "--overwrite).")
@overwrite_option("this run's result files in --out")
@knob_options(PixelsExperimentConfig, [f.name for f in fields(PixelsExperimentConfig)])
@jobs_option
@quiet_option
def occlusion_from_pixels(out, overwrite, jobs, quiet, **values):
    """MMAP-BIRL, HiddenDataEM and MAP-BIRL on the human's steps extracted from recordings
    at several occlusion levels (the thesis's Fig. 5.3/5.6 from pixels)."""
    from hrcdata.fileio import write_csv_rows
    from hrcdata.irl.learners import TABULAR_LEARNERS
    from hrcdata.outputs import check_output

    cfg = build_config(PixelsExperimentConfig, values)
    unknown = [m for m in cfg.method_names if m not in TABULAR_LEARNERS]
    if unknown or not cfg.method_names:
        raise BadInputError(f"--methods: {', '.join(unknown) or 'none given'}; choose from {', '.join(TABULAR_LEARNERS)}")
    names = [f"{STEM}.csv", f"{STEM}_summary.csv", f"{STEM}.png"]
    out = check_output(out, kind="files", names=names, overwrite=overwrite)
    cells = cell_configs(cfg)   # every level's cell checked before anything is recorded
    jobs = resolve_jobs_for_cli(jobs, cfg.episodes)
    started = time.perf_counter()
    rows = []
    for batch in range(cfg.batches):
        for share, cell in cells.items():
            rows += run_condition(cfg, share, cell, batch, jobs, quiet)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows)
    write_csv_rows(out / names[0], rows, COLUMNS)
    write_csv_rows(out / names[1], summary, list(summary[0]) if summary else ["stop_share"])
    plot(summary, out / names[2])
    click.echo(summary_table(summary))
    click.echo(f"{len(rows)} fits in {time.perf_counter() - started:.0f} s -> {', '.join(str(out / n) for n in names)}")
    return 0


def cell_configs(cfg: PixelsExperimentConfig) -> dict:
    """share -> the sorting cell of that occlusion level (the demo's cameras; the
    passer-by's stop that share of the episode); BadInputError names a level the cell
    refuses."""
    from hrcdata.cli.demo import DEMO_CAMERAS
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    out = {}
    for share in cfg.stop_shares:
        try:
            out[share] = SortingCellConfig(width=cfg.width, height=cfg.height, cameras=DEMO_CAMERAS,
                                           passerby_stop_s=round(share * cfg.seconds, 3))
        except ValueError as err:
            raise BadInputError(f"--stops {share:g} of {cfg.seconds:g} s episodes: {err}") from None
    return out


def run_condition(cfg: PixelsExperimentConfig, share: float, cell, batch: int, jobs: int, quiet: bool) -> list[dict]:
    """Record and extract one (level, batch) in `cell` (a SortingCellConfig), fit every
    learner on the human's steps."""
    import shutil
    import tempfile

    from hrcdata import __version__
    from hrcdata.cli.demo import occlusion_scorer
    from hrcdata.datasets.observation_models import estimate_dataset_models
    from hrcdata.errors import HrcdataError
    from hrcdata.extraction import ExtractConfig, Pipeline, PipelineOptions, to_dataset
    from hrcdata.extraction.occlusion_truth import pooled_counts
    from hrcdata.extraction.simulated import SimulatedBatch, simulate_and_extract
    from hrcdata.irl.learners import make_learner
    from hrcdata.irl.metrics import evaluate
    from hrcdata.sim.cells import CellFactory

    seed = cfg.seed + 1000 * batch
    stop_s = cell.passerby_stop_s
    pipeline = Pipeline(perception="detector", labeler="sanet", config=build_config(ExtractConfig, {"labeler": "sanet"}),
                        options=PipelineOptions(detector="classical"))
    if not quiet:
        click.echo(f"batch {batch} (seed {seed}), passer-by stop {stop_s:g} s of {cfg.seconds:g}: recording and "
                   f"extracting {cfg.episodes} episodes ...", err=True)
    scratch = Path(tempfile.mkdtemp(prefix="hrcdata-occlusion-"))
    try:
        episodes = simulate_and_extract(SimulatedBatch(CellFactory("sorting", cell), pipeline, cfg.episodes, cfg.seconds,
                                                       seed, keep_dir=scratch, scratch_dir=scratch, keep=(),
                                                       scorers=(occlusion_scorer,)), jobs=jobs)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    good = [ep for ep in episodes if ep.steps is not None]
    for ep in episodes:
        if ep.error:
            click.echo(f"      episode {ep.index} failed: {ep.error}", err=True)
    if not good:
        raise HrcdataError(f"batch {batch}, stop {stop_s:g} s: no episode could be recorded and extracted")
    dataset = to_dataset([ep.steps for ep in good], {"generator": "hrcdata experiment occlusion-from-pixels",
                                                     "package_version": __version__})
    dataset, _ = estimate_dataset_models(dataset, where=f"batch {batch}, stop {stop_s:g} s")
    human = dataset.steps[dataset.steps["agent"] == AGENT]
    flag = pooled_counts(ep.scores["occlusion_by_agent"][AGENT] for ep in good
                         if AGENT in ep.scores.get("occlusion_by_agent", {}))
    base = {"stop_share": share, "stop_s": stop_s, "batch": batch, "seed": seed, "episodes": len(good),
            "human_steps": int(len(human)), "occluded_share": float(human["occluded"].mean()) if len(human) else 0.0,
            "flag_precision": flag["precision"], "flag_recall": flag["recall"]}
    rows = []
    for method in cfg.method_names:
        learner = make_learner(method, seed=seed)
        learner.fit(dataset, None, agent=AGENT)
        m = evaluate(learner.mdp_, learner.weights_, policy=learner.policy_)
        rows.append({**base, "method": method, "ile": float(m["ile"]), "lba": float(m["lba"]),
                     "iterations": int(learner.n_iter_), "fit_time_s": round(float(learner.fit_time_), 3)})
        if not quiet:
            click.echo(f"      {method}: ILE {m['ile']:.3f} LBA {m['lba']:.3f} ({len(human)} human steps, "
                       f"{base['occluded_share']:.0%} occluded)", err=True)
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """Mean and standard deviation over batches per (level, learner)."""
    out = []
    keys = sorted({(r["stop_share"], r["method"]) for r in rows})
    for share, method in keys:
        mine = [r for r in rows if r["stop_share"] == share and r["method"] == method]
        entry = {"stop_share": share, "method": method, "batches": len(mine)}
        for col in ("human_steps", "occluded_share", "flag_precision", "flag_recall", "ile", "lba"):
            values = np.array([r[col] for r in mine if r[col] is not None], float)
            entry[f"{col}_mean"] = float(values.mean()) if len(values) else None
            entry[f"{col}_std"] = float(values.std()) if len(values) else None
        out.append(entry)
    return out


def summary_table(summary: list[dict]) -> str:
    def fmt(entry, col, digits=3):
        m, s = entry[f"{col}_mean"], entry[f"{col}_std"]
        return "-" if m is None else f"{m:.{digits}f} ± {s:.{digits}f}"

    lines = ["| stop share | learner | human steps | occluded | ILE | LBA |", "| --- | --- | --- | --- | --- | --- |"]
    for e in summary:
        lines.append(f"| {e['stop_share']:g} | {e['method']} | {fmt(e, 'human_steps', 1)} | {fmt(e, 'occluded_share')} | "
                     f"{fmt(e, 'ile')} | {fmt(e, 'lba')} |")
    return "\n".join(lines)


def plot(summary: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrcdata.fileio import atomic_output_file

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for method in sorted({e["method"] for e in summary}):
        mine = sorted((e for e in summary if e["method"] == method), key=lambda e: e["occluded_share_mean"])
        x = [e["occluded_share_mean"] for e in mine]
        for ax, col in zip(axes, ("ile", "lba")):
            ax.errorbar(x, [e[f"{col}_mean"] for e in mine], yerr=[e[f"{col}_std"] for e in mine], marker="o",
                        capsize=3, label=method)
    for ax, label in zip(axes, ("ILE (lower is better)", "LBA (higher is better)")):
        ax.set_xlabel("human's steps flagged occluded (share, mean over batches)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle("MMAP-BIRL, HiddenDataEM and MAP-BIRL on steps extracted from the sorting cell's pixels")
    fig.tight_layout()
    with atomic_output_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
