"""`hrcdata demo`: the whole path on a small built-in default, in a few minutes.

1. record+extract  episodes of the PyBullet sorting cell (its two agent-facing
             cameras, the ones extraction reads), each recorded and extracted in the
             same worker (`hrcdata.extraction.simulated`): perception with the shipped
             detector, the SA-Net-style labeler (shipped weights) and the step rule give
             each agent's noisy, occluded steps; the ground-truth trajectories of the
             same episode through the same step rule; the occlusion flag scored against
             the cell's visibility truth where the recording has it. Only the first
             episode's recording is kept (for inspection), the others are deleted once
             read;
2. perceive  tracks.parquet of the kept episode (the tracks its steps were labelled
             from, written by its worker: no second perception pass), and the detector
             against its ground truth;
3. obs-model estimate P(o | s, a) per agent from the extracted steps' ground truth;
4. train     MMAP-BIRL and MAP-BIRL on the human's extracted trajectories with that
             model, MMAP-BIRL on the ground-truth trajectories as the reference, the
             prior alone; Dec-AIRL on both agents' extracted steps (a short budget);
5. report    DEMO_DIR/report/: one sentence on what was learned (and what fell short
             of its target), the table (report.md, also on stdout), report.json, PNG
             plots (labelling accuracy, learned vs true reward, the observation model),
             episode.rrd for rerun, each stage's share of the wall time.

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

from hrcdata.cli.demo_report import (AGENT, PRIOR_REGIME_STEPS, labelling_figures, summary_table,  # noqa: F401
                                     write_plots)
from hrcdata.cli.options import (build_config, jobs_option, knob_options, overwrite_option, quiet_option,
                                 resolve_jobs_for_cli)
from hrcdata.config import Range, check_knobs, knob

LEARNERS = ("mmap-birl", "map-birl")
DETECTION_EVERY = 5  # frames between those the detector is scored on (the score needs no more)
# The cameras the demo's cell renders: the ones extraction reads (each agent's facing
# camera, which also gives the other's verdict); cam_overhead serves no stage here.
DEMO_CAMERAS = "cam_robot,cam_human"
# How long the passer-by of each episode stands in front of cam_robot (the cell's default,
# 15 s, blinds half of a 30 s episode to the human's hands): some whole decisions
# unseen, so the dataset has occluded steps and the observation model measures them.
DEMO_PASSERBY_STOP_S = 5.0


@dataclass(frozen=True)
class DemoConfig:
    """The demo's sizes (their defaults are the only ones)."""

    episodes: int = knob(10, "sorting episodes to record and extract (an episode's first half minute holds the "
                             "most decisions: both agents start at once with onions in reach)",
                         Range(1, 100, integer=True))
    seconds: float = knob(30.0, "length of each episode", Range(1.0, 600.0), unit="s")
    width: int = knob(320, "camera image width", Range(64, 4096, integer=True), unit="px")
    height: int = knob(240, "camera image height", Range(48, 4096, integer=True), unit="px")
    detector: str = knob("classical", "which detector perceives (classical: measured better at 320x240, see "
                         "BENCHMARKS.md; centernet: the shipped learned weights, trained at 640x480)",
                         choices=("classical", "centernet"))
    labeler: str = knob("sanet", "which labeler labels the frames", choices=("sanet", "rules"))
    team_iterations: int = knob(20, "Dec-AIRL's iterations on both agents' steps (0: no Dec-AIRL)",
                                Range(0, 1000, integer=True))
    seed: int = knob(0, "seed of everything random", Range(0, integer=True))

    def __post_init__(self):
        check_knobs(self)


@click.command("demo")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("hrcdata-demo"), show_default=True,
              help="Folder for the kept recording, tracks, datasets, models and the report.")
@overwrite_option("an existing demo folder, all of it")
@knob_options(DemoConfig, [f.name for f in fields(DemoConfig)])
@jobs_option
@quiet_option
def demo(out, overwrite, jobs, quiet, **values):
    """Record and extract a few episodes, estimate the observation model, train
    MMAP-BIRL and MAP-BIRL on the human's trajectories and Dec-AIRL on the team's, report."""
    from hrcdata.fileio import write_dir_atomically
    from hrcdata.outputs import check_output, output_lock
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    cfg = build_config(DemoConfig, values)
    cell_config = build_config(SortingCellConfig, {"width": cfg.width, "height": cfg.height, "cameras": DEMO_CAMERAS,
                                                      "passerby_stop_s": DEMO_PASSERBY_STOP_S})
    jobs = resolve_jobs_for_cli(jobs, cfg.episodes)
    _check_weights(cfg)
    out = check_output(out, kind="dir", overwrite=overwrite)
    failures: list = []
    started = time.perf_counter()
    with output_lock(out):
        write_dir_atomically(out, lambda tmp: failures.extend(_run(tmp, out, cfg, cell_config, jobs, quiet, started)))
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


def _run(tmp: Path, out: Path, cfg: DemoConfig, cell_config, jobs: int, quiet: bool, started: float) -> list:
    """The five steps into `tmp`; paths in the report and on stdout are those under `out`."""
    import tempfile

    from hrcdata import __version__
    from hrcdata.errors import HrcdataError
    from hrcdata.extraction import ExtractConfig, Pipeline, PipelineOptions, to_dataset
    from hrcdata.extraction.simulated import SimulatedBatch, simulate_and_extract
    from hrcdata.sim.cells import CellFactory

    def final(path: Path) -> Path:
        return out / Path(path).relative_to(tmp)

    report: dict = {"config": {f.name: getattr(cfg, f.name) for f in fields(cfg)}, "cameras": DEMO_CAMERAS,
                    "passerby_stop_s": DEMO_PASSERBY_STOP_S,
                    "seconds": {}, "worker_seconds": {}}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        report["seconds"][name] = round(now - clock, 2)
        clock = now

    click.echo(f"[1/5] recording and extracting {cfg.episodes} sorting episode(s) of {cfg.seconds:g} s at "
               f"{cfg.width}x{cfg.height} ({cfg.detector} detector, {cfg.labeler} labeler; the first one kept) ...")
    config = build_config(ExtractConfig, {"labeler": cfg.labeler})
    pipeline = Pipeline(perception="detector", labeler=cfg.labeler, config=config,
                        options=PipelineOptions(detector=cfg.detector))
    from hrcdata.recording.batch import estimate_batch

    factory = CellFactory("sorting", cell_config)
    in_flight = estimate_batch(factory, jobs, cfg.seconds, "none", jobs, image_transport="raw").bytes
    scratch = Path(tempfile.mkdtemp(prefix="hrcdata-demo-", dir=_scratch_root(in_flight)))
    try:
        batch = SimulatedBatch(factory, pipeline, cfg.episodes, cfg.seconds, cfg.seed,
                               keep_dir=tmp / "recordings", scratch_dir=scratch, scorers=_scorers(), keep_tracks=True)

        def done(ep) -> None:
            if not quiet:
                steps = {a: len(c["obs_state"]) for a, c in ep.steps.columns.items()} if ep.steps else {}
                click.echo(f"      episode {ep.index}: " + (ep.error or ", ".join(f"{a} {n} steps" for a, n in steps.items())),
                           err=True)

        episodes = simulate_and_extract(batch, jobs=jobs, on_done=done)
    finally:
        import shutil
        shutil.rmtree(scratch, ignore_errors=True)
    failures = [(f"episode {ep.index}", ep.error) for ep in episodes if ep.error]
    for name, error in failures:
        click.echo(f"      failed: {error}", err=True)
    good = [ep for ep in episodes if ep.steps is not None]
    if not good:
        raise HrcdataError("demo: no episode could be recorded and extracted (see the errors above)")
    kept = [ep.recording for ep in good if ep.recording is not None]
    if not kept:
        raise HrcdataError("demo: the episode kept for inspection failed (see the errors above)")
    for key in ("record", "extract", "score"):
        report["worker_seconds"][key] = round(sum(ep.seconds.get(key, 0.0) for ep in good), 2)
    report["recordings"] = [str(final(p)) for p in kept]
    report["episodes"] = [{"index": ep.index, "seed": ep.seed, "seconds": ep.seconds, "scores": ep.scores,
                           "error": ep.error} for ep in episodes]
    report["occlusion"] = _occlusion_totals([ep.scores for ep in good])
    dataset = to_dataset([ep.steps for ep in good], {"generator": "hrcdata demo", "package_version": __version__,
                                                     **pipeline.describe()})
    reference = to_dataset([ep.truth for ep in good], {"generator": "hrcdata demo (ground truth through the step rule)",
                                                       "package_version": __version__})
    report["decision_recall"] = {
        agent: sum(len(ep.steps.columns[agent]["obs_state"]) for ep in good)
        / max(1, sum(len(ep.truth.columns[agent]["gt_state"]) for ep in good)) for agent in dataset.meta.agents}
    click.echo(f"      kept {final(kept[0])}; the other recordings were read in their workers and deleted")
    lap("record+extract")

    click.echo("[2/5] the kept episode's tracks (its extraction's perception pass), and the detector against its "
               "ground truth ...")
    report["detection"] = _detection_figures(kept, cfg.detector)
    tracks = _tracks(next(ep.tracks for ep in good if ep.recording == kept[0]), tmp / "tracks" / "tracks.parquet")
    report["tracks"] = {"path": str(final(tracks["path"])), **{k: v for k, v in tracks.items() if k != "path"}}
    click.echo(f"      {_detection_line(report['detection'])}")
    click.echo(f"      {tracks['rows']} detections in {tracks['tracks']} tracks -> {final(tracks['path'])}")
    lap("perceive")

    click.echo("[3/5] estimating the observation model of each agent from the steps' ground truth ...")
    from hrcdata.datasets.observation_models import estimate_dataset_models
    dataset, estimates = estimate_dataset_models(dataset, where="the demo's dataset")
    dataset_dir = dataset.write(tmp / "dataset")
    reference_dir = reference.write(tmp / "dataset_groundtruth")
    report["dataset"] = {"path": str(final(dataset_dir)), "reference": str(final(reference_dir)),
                         **labelling_figures(dataset), "counts": dataset.counts()}
    for agent, entry in report["dataset"]["agents"].items():
        click.echo(f"      {agent}: {entry['steps']} steps, {entry['occluded_share']:.0%} occluded; seen right: "
                   + ", ".join(f"{k} {v:.0%}" for k, v in entry["accuracy"].items()))
    lap("obs-model")

    report["models"] = {}
    runs = [(learner, dataset, dataset_dir) for learner in LEARNERS] + [("mmap-birl", reference, reference_dir)]
    for learner, data, data_dir in runs:
        name = learner if data is dataset else f"{learner} (ground truth)"
        click.echo(f"[4/5] training {name} on the {AGENT}'s trajectories ...")
        folder = tmp / "models" / (learner if data is dataset else f"{learner}-groundtruth")
        report["models"][name] = _train(learner, data, folder, final, data_dir, cfg.seed, quiet)
    report["prior_only"] = _prior_only(dataset)
    click.echo(f"      the prior alone: ILE {report['prior_only']['ile']:.3f}  LBA {report['prior_only']['lba']:.3f}")
    report["team_models"] = {}
    if cfg.team_iterations:
        click.echo(f"[4/5] training dec-airl on both agents' steps ({cfg.team_iterations} iterations) ...")
        report["team_models"]["dec-airl"] = _train_team(dataset_dir, tmp / "models" / "dec-airl", final, cfg)
    lap("train")

    click.echo("[5/5] writing the report ...")
    report_dir = tmp / "report"
    report["files"] = [str(final(p)) for p in write_plots(report_dir, report, dataset, estimates)]
    report["files"].append(str(final(_inspection(kept[0], tracks["path"], dataset_dir, report_dir / "episode.rrd"))))
    lap("report")
    report["wall_s"] = round(time.perf_counter() - started, 2)
    report["size_mib"] = round(_folder_bytes(tmp) / 2**20, 1)  # the report's own few kB aside
    from hrcdata.fileio import write_text_atomically
    table = summary_table(report)
    write_text_atomically(report_dir / "report.md", table + "\n")
    write_text_atomically(report_dir / "report.json", json.dumps(report, indent=2, default=float) + "\n")
    click.echo(table)
    click.echo(f"report: {out / 'report'} (report.md, report.json, PNGs, episode.rrd)")
    return failures


def _scratch_root(need_bytes: int) -> str | None:
    """Where the recordings not kept live while their worker reads them: memory
    (/dev/shm) where the machine has it with twice `need_bytes` free (a container's
    default /dev/shm is 64 MB), else the system's temporary folder."""
    import os
    import shutil

    shm = "/dev/shm"
    if not (os.path.isdir(shm) and os.access(shm, os.W_OK)):
        return None
    return shm if shutil.disk_usage(shm).free >= 2 * need_bytes else None


def _scorers() -> tuple:
    """What each worker scores on its recording before it goes: the occlusion flag
    against the cell's visibility truth."""
    return (occlusion_scorer,)


def occlusion_scorer(path, steps) -> dict:
    """One episode's occlusion flag (a step whose state is -1) against the visibility
    truth of its recording (`hrcdata.extraction.occlusion_truth`), pooled over agents."""
    import numpy as np
    import pandas as pd

    from hrcdata.extraction.occlusion_truth import score_steps

    table = pd.concat([pd.DataFrame({"episode": 0, "agent": agent, "stamp_ns": np.asarray(c["stamp_ns"], np.int64),
                                     "occluded": np.asarray(c["obs_state"]) < 0})
                       for agent, c in steps.columns.items()], ignore_index=True)
    scores = score_steps(table, [str(path)])
    return {"occlusion": scores["all"], "occlusion_by_agent": scores["agents"]}


def _occlusion_totals(scores: list[dict]) -> dict:
    """The episodes' occlusion counts pooled: precision and recall of the flag."""
    from hrcdata.extraction.occlusion_truth import pooled_counts

    parts = [s["occlusion"] for s in scores if s.get("occlusion")]
    if not parts:
        return {}
    total = pooled_counts(parts)
    return {**total, "true_occluded": total["truly_occluded"]}


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())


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


def _tracks(written: Path, path: Path) -> dict:
    """The kept episode's tracks (written by its worker beside the recording, from the
    perception pass its steps were labelled from), moved to `path`, and their counts."""
    import pandas as pd

    path.parent.mkdir(parents=True, exist_ok=True)
    Path(written).replace(path)
    tracks = pd.read_parquet(path)
    return {"path": path, "rows": int(len(tracks)), "tracks": int(tracks.groupby(["camera", "track_id"]).ngroups),
            "labels": {k: int(v) for k, v in tracks["label"].value_counts().items()}}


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


def _prior_only(dataset) -> dict:
    """ILE and LBA of the prior alone: every weight at the prior's mean, what MMAP-BIRL
    returns when the data are too few to move it (the thesis's N(-1, 0.5))."""
    import numpy as np

    from hrcdata.irl.common import BoltzmannPriorConfig
    from hrcdata.irl.domains import get_domain
    from hrcdata.irl.metrics import evaluate

    mdp = get_domain(dataset.meta.domain).for_agent(AGENT).mdp
    weight = BoltzmannPriorConfig().prior_mean
    m = evaluate(mdp, np.full(mdp.n_features, weight))
    return {"weight": weight, "ile": float(m["ile"]), "lba": float(m["lba"])}


def _train_team(dataset_dir: Path, folder: Path, final, cfg: DemoConfig) -> dict:
    """Dec-AIRL on both agents' extracted steps, its LBA per agent against the expert."""
    from hrcdata.cli.train_team import train_team
    from hrcdata.errors import BadInputError

    try:
        train_team("dec-airl", dataset_dir, folder, seed=cfg.seed, iterations=cfg.team_iterations, quiet=True)
    except BadInputError as err:  # e.g. too few joint steps with both agents seen: said, the demo goes on
        click.echo(f"      dec-airl not trained: {err}", err=True)
        return {"error": str(err)}
    doc = json.loads((folder / "model.json").read_text())
    lba = {agent: float(v["lba"]) for agent, v in doc["metrics"]["lba"].items()}
    return {"path": str(final(folder)), "lba": lba, "iterations": doc["iterations"], "fit_time_s": doc["fit_time_s"]}


def _inspection(recording: Path, tracks: Path, dataset_dir: Path, rrd: Path) -> Path:
    from hrcdata.datasets.inspection import FrameOptions, Inspection, classify_inputs, log_inspection

    picked = classify_inputs([recording, dataset_dir], tracks=[tracks])
    with Inspection.open(picked, FrameOptions(every=2, cloud_points=2000)) as inspection:
        log_inspection(inspection, save=rrd)
    return rrd
