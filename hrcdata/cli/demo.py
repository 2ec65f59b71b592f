"""`hrcdata demo`: the whole path on a small built-in default, in a few minutes.

1. record    a few episodes of the PyBullet sorting cell as rosbag2-compatible MCAP;
2. perceive  detect, track and localise onions and gloves with the shipped detector
             (tracks.parquet of the first episode, for inspection), and measure the
             detector against the recordings' ground truth;
3. extract   perception + the SA-Net-style labeler (shipped weights) + the step rule:
             a `sorting-team` dataset of both agents' noisy, occluded steps, and the
             ground-truth trajectories of the same episodes through the same step rule;
4. obs-model estimate P(o | s, a) per agent from the extracted steps' ground truth;
5. train     MMAP-BIRL and MAP-BIRL on the human's extracted trajectories with that
             model, and MMAP-BIRL on the ground-truth trajectories as the reference;
6. report    DEMO_DIR/report/: a summary table (report.md, also on stdout),
             report.json, PNG plots (labelling accuracy, learned vs true reward,
             the observation model) and episode.rrd for rerun.

Nothing is sampled from an MDP: every step of the dataset comes from the pixels of
step 1. Every argument is checked before step 1; the demo folder is built under a
temporary name and takes the place of OUT only when complete (an existing OUT needs
--overwrite).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, fields
from pathlib import Path

import click

from hrcdata.cli.options import (build_config, jobs_option, knob_options, overwrite_option, quiet_option,
                                 resolve_jobs_for_cli)
from hrcdata.config import Range, check_knobs, knob

LEARNERS = ("mmap-birl", "map-birl")
AGENT = "human"   # whose trajectories the thesis learns from (chapter 5.4.2)
DETECTION_EVERY = 5  # frames between those the detector is scored on (the score needs no more)
# Below about this many of the human's steps MMAP-BIRL's prior outweighs the data, on the
# cell's truth as on expert data (BENCHMARKS.md, "How many steps MMAP-BIRL needs").
PRIOR_REGIME_STEPS = 90


@dataclass(frozen=True)
class DemoConfig:
    """The demo's sizes (their defaults are the only ones)."""

    episodes: int = knob(3, "sorting episodes to record", Range(1, 100, integer=True))
    seconds: float = knob(30.0, "length of each episode", Range(1.0, 600.0), unit="s")
    width: int = knob(320, "camera image width", Range(64, 4096, integer=True), unit="px")
    height: int = knob(240, "camera image height", Range(48, 4096, integer=True), unit="px")
    detector: str = knob("classical", "which detector perceives (classical: measured better at 320x240, see "
                         "BENCHMARKS.md; centernet: the shipped learned weights, trained at 640x480)",
                         choices=("classical", "centernet"))
    labeler: str = knob("sanet", "which labeler labels the frames", choices=("sanet", "rules"))
    seed: int = knob(0, "seed of everything random", Range(0, integer=True))

    def __post_init__(self):
        check_knobs(self)


@click.command("demo")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("hrcdata-demo"), show_default=True,
              help="Folder for recordings, tracks, datasets, models and the report.")
@overwrite_option("an existing demo folder, all of it")
@knob_options(DemoConfig, [f.name for f in fields(DemoConfig)])
@jobs_option
@quiet_option
def demo(out, overwrite, jobs, quiet, **values):
    """Record a few episodes, perceive, extract, estimate the observation model,
    train MMAP-BIRL and MAP-BIRL on the human's trajectories, report."""
    from hrcdata.fileio import write_dir_atomically
    from hrcdata.outputs import check_output, output_lock
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    cfg = build_config(DemoConfig, values)
    cell_config = build_config(SortingCellConfig, {"width": cfg.width, "height": cfg.height})
    jobs = resolve_jobs_for_cli(jobs, cfg.episodes)
    _check_weights(cfg)
    out = check_output(out, kind="dir", overwrite=overwrite)
    failures: list = []
    with output_lock(out):
        write_dir_atomically(out, lambda tmp: failures.extend(_run(tmp, out, cfg, cell_config, jobs, quiet)))
    click.echo(f"next: `rerun {out / 'report' / 'episode.rrd'}`, `hrcdata info {out / 'dataset'}`, "
               f"`hrcdata train dec-airl {out / 'dataset'} --out MODEL`")
    return 1 if failures else 0


def _check_weights(cfg: DemoConfig) -> None:
    """The shipped weights must be there before anything is recorded."""
    from hrcdata.detectors import load_detector
    load_detector(cfg.detector)
    if cfg.labeler == "sanet":
        from hrcdata.labelers.sorting.sanet_labeler import SANetLabeler
        SANetLabeler()


def _run(tmp: Path, out: Path, cfg: DemoConfig, cell_config, jobs: int, quiet: bool) -> list:
    """The six steps into `tmp`; paths in the report and on stdout are those under `out`."""
    from hrcdata.extraction import ExtractConfig, Pipeline, PipelineOptions, extract_batch, groundtruth_episode, to_dataset
    from hrcdata.errors import HrcdataError
    from hrcdata.recording import record_episodes
    from hrcdata.sim.cells import CellFactory

    def final(path: Path) -> Path:
        return out / Path(path).relative_to(tmp)

    report: dict = {"config": {f.name: getattr(cfg, f.name) for f in fields(cfg)}, "seconds": {}}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        report["seconds"][name] = round(now - clock, 2)
        clock = now

    click.echo(f"[1/6] recording {cfg.episodes} sorting episode(s) of {cfg.seconds:g} s at {cfg.width}x{cfg.height} ...")
    batch = record_episodes(tmp / "recordings", episodes=cfg.episodes, seconds=cfg.seconds, seed=cfg.seed,
                            cell_factory=CellFactory("sorting", cell_config), jobs=jobs, progress=not quiet)
    for failure in batch.failures:
        click.echo(f"      failed: {final(failure.path)}: {failure.error}", err=True)
    if not batch.written:
        raise HrcdataError("demo: no episode could be recorded (see the errors above)")
    recordings = list(batch.written)
    report["recordings"] = [str(final(p)) for p in recordings]
    click.echo(f"      wrote {len(recordings)} recording(s) to {final(tmp / 'recordings')}")
    lap("record")

    click.echo("[2/6] perceiving: detection against the recordings' ground truth, tracks of the first episode ...")
    report["detection"] = _detection_figures(recordings, cfg.detector)
    tracks = _perceive(recordings[0], cfg.detector, tmp / "tracks" / "tracks.parquet")
    report["tracks"] = {"path": str(final(tracks["path"])), **{k: v for k, v in tracks.items() if k != "path"}}
    click.echo(f"      {_detection_line(report['detection'])}")
    click.echo(f"      {tracks['rows']} detections in {tracks['tracks']} tracks -> {final(tracks['path'])}")
    lap("perceive")

    click.echo(f"[3/6] extracting ({cfg.detector} detector, {cfg.labeler} labeler) ...")
    config = build_config(ExtractConfig, {"labeler": cfg.labeler})
    pipeline = Pipeline(perception="detector", labeler=cfg.labeler, config=config,
                        options=PipelineOptions(detector=cfg.detector))
    extracted = extract_batch(recordings, pipeline, jobs=jobs)
    for path, error in extracted.failures:
        click.echo(f"      failed: {error}", err=True)
    if not extracted.episodes:
        raise HrcdataError("demo: no recording could be extracted (see the errors above)")
    from hrcdata import __version__
    dataset = to_dataset(extracted.episodes, {"generator": "hrcdata demo", "package_version": __version__,
                                              **pipeline.describe()})
    reference = to_dataset([groundtruth_episode(ep.path, config) for ep in extracted.episodes],
                           {"generator": "hrcdata demo (ground truth through the step rule)",
                            "package_version": __version__})
    lap("extract")

    click.echo("[4/6] estimating the observation model of each agent from the steps' ground truth ...")
    from hrcdata.datasets.observation_models import estimate_dataset_models
    dataset, estimates = estimate_dataset_models(dataset, where="the demo's dataset")
    dataset_dir = dataset.write(tmp / "dataset")
    reference_dir = reference.write(tmp / "dataset_groundtruth")
    report["dataset"] = {"path": str(final(dataset_dir)), "reference": str(final(reference_dir)),
                         **_labelling_figures(dataset), "counts": dataset.counts()}
    for agent, entry in report["dataset"]["agents"].items():
        click.echo(f"      {agent}: {entry['steps']} steps, {entry['occluded_share']:.0%} occluded; seen right: "
                   + ", ".join(f"{k} {v:.0%}" for k, v in entry["accuracy"].items()))
    lap("obs-model")

    report["models"] = {}
    runs = [(learner, dataset, dataset_dir) for learner in LEARNERS] + [("mmap-birl", reference, reference_dir)]
    for learner, data, data_dir in runs:
        name = learner if data is dataset else f"{learner} (ground truth)"
        click.echo(f"[5/6] training {name} on the {AGENT}'s trajectories ...")
        folder = tmp / "models" / (learner if data is dataset else f"{learner}-groundtruth")
        report["models"][name] = _train(learner, data, folder, final, data_dir, cfg.seed, quiet)
    lap("train")

    click.echo("[6/6] writing the report ...")
    report_dir = tmp / "report"
    report["files"] = [str(final(p)) for p in _write_report(report_dir, report, dataset, estimates)]
    report["files"].append(str(final(_inspection(recordings[0], tracks["path"], dataset_dir, report_dir / "episode.rrd"))))
    lap("report")
    from hrcdata.fileio import write_text_atomically
    table = summary_table(report)
    write_text_atomically(report_dir / "report.md", table + "\n")
    write_text_atomically(report_dir / "report.json", json.dumps(report, indent=2, default=float) + "\n")
    click.echo(table)
    click.echo(f"report: {out / 'report'} (report.md, report.json, PNGs, episode.rrd)")
    return [*batch.failures, *extracted.failures]


# ----------------------------------------------------------------------------- stages
def _detection_figures(recordings, detector: str, every: int = DETECTION_EVERY) -> dict:
    """The shipped detector against the recordings' true boxes, on every `every`-th
    frame of the cameras that face the agents (the ones extraction reads)."""
    import itertools

    from hrcdata.detectors import load_detector
    from hrcdata.detectors.evaluation import evaluate_detector
    from hrcdata.detectors.labels import labelled_frames
    from hrcdata.rigs import default_rig

    cameras = tuple(sorted(set(default_rig().facing().values())))
    frames = itertools.chain.from_iterable(labelled_frames(p, cameras=cameras, every=every) for p in recordings)
    det = load_detector(detector)
    return {"detector": det.name, **evaluate_detector(det, frames)}


def _detection_line(doc: dict) -> str:
    aps = ", ".join(f"{k} {v:.2f}" for k, v in doc["ap50"].items())
    return f"{doc['detector']} detector AP@0.5: {aps} (mAP {doc['map50']:.2f}); blemish accuracy {doc['blemish_accuracy']:.0%}"


def _perceive(recording: Path, detector: str, path: Path) -> dict:
    from hrcdata.detectors import load_detector
    from hrcdata.fileio import atomic_output_file
    from hrcdata.perception import perceive_recording
    from hrcdata.recording import Recording

    from hrcdata.perception import PerceptionConfig
    from hrcdata.rigs import resolve_rig

    with Recording(recording) as rec:
        rig = resolve_rig(rec).spec  # perceive's defaults: the rig's workspace and base frame
        tracks = perceive_recording(rec, load_detector(detector), config=PerceptionConfig(workspace=rig.workspace),
                                    base_frame=rig.base_frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output_file(path, "wb") as f:
        tracks.to_parquet(f, index=False)
    return {"path": path, "rows": int(len(tracks)), "tracks": int(tracks.groupby(["camera", "track_id"]).ngroups),
            "labels": {k: int(v) for k, v in tracks["label"].value_counts().items()}}


def _labelling_figures(dataset) -> dict:
    """Per agent: steps, occluded share, and the share of visible steps seen right per
    state factor, for the whole state and for the action."""
    from hrcdata.datasets.info import describe_dataset

    doc = describe_dataset(dataset)
    agents = {}
    for agent, a in doc["agents"].items():
        accuracy = {k: 1.0 - v for k, v in (a["noise"] or {}).items()}
        agents[agent] = {"steps": a["steps"], "occluded_share": a["occluded_share"], "accuracy": accuracy,
                         "observation_model_error_rates":
                             doc["provenance"].get("observation_model", {}).get(agent, {}).get("error_rates")}
    return {"agents": agents}


def _train(learner: str, dataset, model_dir: Path, final, dataset_dir: Path, seed: int, quiet: bool) -> dict:
    from hrcdata.irl.domains import get_domain
    from hrcdata.irl.models import fit_and_write

    true_weights = get_domain(dataset.meta.domain).for_agent(AGENT).mdp.true_weights
    doc = fit_and_write(learner, dataset, model_dir, dataset_path=final(dataset_dir), agent=AGENT,
                        hyperparameters={"seed": seed, "verbose": not quiet})
    m = doc["metrics"]
    click.echo(f"      ILE {m['ile']:.3f}  LBA {m['lba']:.3f}  ({doc['iterations']} iterations, "
               f"{doc['fit_time_s']:.1f} s) -> {final(model_dir)}")
    return {"path": str(final(model_dir)), "feature_names": doc["feature_names"], "weights": doc["weights"],
            "true_weights": None if true_weights is None else [float(w) for w in true_weights], "ile": m["ile"], "lba": m["lba"],
            "iterations": doc["iterations"], "fit_time_s": doc["fit_time_s"]}


def _inspection(recording: Path, tracks: Path, dataset_dir: Path, rrd: Path) -> Path:
    from hrcdata.datasets.inspection import FrameOptions, Inspection, classify_inputs, log_inspection

    picked = classify_inputs([recording, dataset_dir], tracks=[tracks])
    with Inspection.open(picked, FrameOptions(every=2, cloud_points=2000)) as inspection:
        log_inspection(inspection, save=rrd)
    return rrd


def _write_report(folder: Path, report: dict, dataset, estimates) -> list[Path]:
    """The PNG plots of the report."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from hrcdata.datasets.observation_models import plot_confusions
    from hrcdata.fileio import atomic_output_file

    folder.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name: str) -> None:
        path = folder / name
        fig.tight_layout()
        with atomic_output_file(path, "wb") as f:
            fig.savefig(f, format="png", dpi=110)
        plt.close(fig)
        written.append(path)

    agents = report["dataset"]["agents"]
    keys = [k for k in next(iter(agents.values()))["accuracy"]]
    fig, ax = plt.subplots(figsize=(7, 3.4))
    width = 0.8 / max(len(agents), 1)
    for i, (agent, entry) in enumerate(agents.items()):
        ax.bar(np.arange(len(keys)) + i * width, [entry["accuracy"].get(k, np.nan) for k in keys], width,
               label=f"{agent} ({entry['occluded_share']:.0%} occluded)")
    ax.set_xticks(np.arange(len(keys)) + width * (len(agents) - 1) / 2, keys)
    ax.set(ylim=(0, 1.05), ylabel="share of visible steps seen right", title="labelling accuracy (extracted vs truth)")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=len(agents))  # below: not over bars near 1
    save(fig, "labelling_accuracy.png")

    models = report["models"]
    first = next(iter(models.values()))
    names, true = first["feature_names"], first["true_weights"]
    fig, ax = plt.subplots(figsize=(8, 3.6))
    series = ([("true", true)] if true is not None else []) + [(k, v["weights"]) for k, v in models.items()]
    width = 0.8 / len(series)
    for i, (label, w) in enumerate(series):
        w = np.asarray(w, float)
        ax.bar(np.arange(len(names)) + i * width, w / max(np.abs(w).max(), 1e-12), width, label=label)
    ax.set_xticks(np.arange(len(names)) + width * (len(series) - 1) / 2, names, rotation=25, ha="right", fontsize=8)
    ax.axhline(0, color="black", lw=0.5)
    ax.set(ylabel="weight / max |weight|", title=f"reward weights of the {AGENT}: true vs learned")
    ax.legend(fontsize=8)
    save(fig, "reward_weights.png")

    value_names = {f.name: f.values for f in dataset.meta.state_factors} | {"action": dataset.meta.action_names}
    for agent, est in estimates.items():
        path = folder / f"observation_model_{agent}.png"
        plot_confusions(est, value_names, path, title=f"{agent}: P(seen | true) from {est.steps} extracted steps")
        written.append(path)
    return written


def summary_table(report: dict) -> str:
    """The report as a Markdown table block (what the demo prints)."""
    lines = ["", "| stage | figure | value |", "| --- | --- | --- |"]
    det = report["detection"]
    for label, ap in det["ap50"].items():
        lines.append(f"| detection ({det['detector']}) | AP@0.5 {label} | {ap:.3f} |")
    lines.append(f"| detection | blemish accuracy | {det['blemish_accuracy']:.3f} |")
    for agent, entry in report["dataset"]["agents"].items():
        lines.append(f"| labelling | {agent}: occluded steps | {entry['occluded_share']:.1%} |")
        for k, v in entry["accuracy"].items():
            lines.append(f"| labelling | {agent}: {k} seen right | {v:.1%} |")
    for name, m in report["models"].items():
        lines.append(f"| IRL ({AGENT}) | {name}: ILE / LBA | {m['ile']:.3f} / {m['lba']:.3f} |")
        pairs = ", ".join(f"{n} {w:+.2f}" for n, w in zip(m["feature_names"], m["weights"]))
        lines.append(f"| IRL ({AGENT}) | {name}: learned weights | {pairs} |")
    first = next(iter(report["models"].values()))
    if first.get("true_weights") is not None:
        pairs = ", ".join(f"{n} {w:+.2f}" for n, w in zip(first["feature_names"], first["true_weights"]))
        lines.append(f"| IRL ({AGENT}) | true weights | {pairs} |")
    lines.append("")
    lines.append("ILE = Σ_s |V*(s) − V^πL(s)|, the value lost under the true reward by acting optimally for the "
                 "learned one (lower is better); LBA = share of states where that policy acts optimally.")
    steps = report["dataset"]["agents"].get(AGENT, {}).get("steps", 0)
    if steps < PRIOR_REGIME_STEPS:
        lines.append(f"The {AGENT}'s extracted trajectories hold {steps} steps; below about {PRIOR_REGIME_STEPS} "
                     "true steps MMAP-BIRL's prior outweighs the data even on the ground truth (BENCHMARKS.md, "
                     "\"How many steps MMAP-BIRL needs\"): record longer or more episodes (--seconds, --episodes) "
                     "for a learned reward.")
    return "\n".join(lines)
