"""`hrcdata demo`: the whole path on a small built-in default, in a minute or two.

1. record   a few episodes of the PyBullet sorting cell as rosbag2-compatible MCAP;
2. inspect  read them back with the recording reader (synced RGB-D frames, the
            ground-truth actions of both agents), as the extraction stage will;
3. dataset  a noisy, occluded trajectory dataset of the single-agent sorting MDP
            (thesis, chapter 5.4.2: 30% prediction noise, 20% occlusion);
4. train    MMAP-BIRL and MAP-BIRL on it, compared by ILE and LBA;
5. report   DEMO_DIR/report.json and a summary on stdout.

The perception stage that turns recordings into trajectories (detection, tracking,
calibration, depth ROI, labelling) is not built yet; until it is, step 3 samples its
trajectories from the sorting MDP's expert instead of extracting them from step 1.

Every argument is checked before step 1; the demo folder is built under a temporary
name and takes the place of OUT only when complete (an existing OUT needs --overwrite).
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass, fields
from pathlib import Path

import click

from hrcdata.cli.options import (build_config, jobs_option, knob_options, overwrite_option, quiet_option,
                                 resolve_jobs_for_cli)
from hrcdata.config import Range, check_knobs, knob


@dataclass(frozen=True)
class DemoConfig:
    """The demo's sizes (the thesis's 12 × 135 steps, 20 % occlusion by default)."""

    episodes: int = knob(2, "sorting episodes to record", Range(1, 100, integer=True))
    seconds: float = knob(6.0, "length of each episode", Range(0.1, 600.0), unit="s")
    width: int = knob(320, "camera image width", Range(8, 4096, integer=True), unit="px")
    height: int = knob(240, "camera image height", Range(8, 4096, integer=True), unit="px")
    trajectories: int = knob(12, "trajectories in the training dataset (the thesis's 12)", Range(1, 10_000, integer=True))
    length: int = knob(135, "steps per trajectory (the thesis's 135)", Range(1, 100_000, integer=True))
    occlusion: float = knob(0.2, "share of occluded steps", Range(0.0, 1.0, hi_open=True))
    seed: int = knob(0, "seed of everything random", Range(0, integer=True))

    def __post_init__(self):
        check_knobs(self)


@click.command("demo")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("hrcdata-demo"), show_default=True,
              help="Folder for recordings, dataset, models and report.")
@overwrite_option("an existing demo folder, all of it")
@knob_options(DemoConfig, [f.name for f in fields(DemoConfig)])
@jobs_option
@quiet_option
def demo(out, overwrite, jobs, quiet, **values):
    """Record a few episodes, read them back, build a dataset, train MMAP-BIRL, report."""
    from hrcdata.fileio import write_dir_atomically
    from hrcdata.outputs import check_output, output_lock
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    cfg = build_config(DemoConfig, values)
    cell_config = build_config(SortingCellConfig, {"width": cfg.width, "height": cfg.height})
    jobs = resolve_jobs_for_cli(jobs, cfg.episodes)
    out = check_output(out, kind="dir", overwrite=overwrite)
    failures: list = []
    with output_lock(out):
        write_dir_atomically(out, lambda tmp: failures.extend(_run(tmp, out, cfg, cell_config, jobs, quiet)))
    click.echo(f"next: `hrcdata record info {out / 'recordings'}/*.mcap`, `rerun {out / 'recordings'}/<file>.mcap`, "
               f"`hrcdata train mmap-birl {out / 'dataset'} --out MODEL`")
    return 1 if failures else 0


def _run(tmp: Path, out: Path, cfg: DemoConfig, cell_config, jobs: int, quiet: bool) -> list:
    """The five steps into `tmp`; paths in the report and on stdout are those under `out`."""
    from hrcdata.errors import HrcdataError
    from hrcdata.fileio import write_text_atomically
    from hrcdata.irl.demos import synthesize_dataset
    from hrcdata.irl.models import fit_and_write
    from hrcdata.recording import record_episodes
    from hrcdata.sim.cells import CellFactory

    def final(path: Path) -> Path:
        return out / Path(path).relative_to(tmp)

    report: dict = {"seed": cfg.seed}
    click.echo(f"[1/5] recording {cfg.episodes} sorting episode(s) of {cfg.seconds:g} s at {cfg.width}x{cfg.height} ...")
    t0 = time.perf_counter()
    batch = record_episodes(tmp / "recordings", episodes=cfg.episodes, seconds=cfg.seconds, seed=cfg.seed,
                            cell_factory=CellFactory("sorting", cell_config), jobs=jobs, progress=not quiet)
    report["record"] = {"files": [str(final(p)) for p in batch.written], "seconds": round(time.perf_counter() - t0, 2),
                        "failures": [f"{final(r.path)}: {r.error}" for r in batch.failures]}
    for failure in batch.failures:
        click.echo(f"      failed: {final(failure.path)}: {failure.error}", err=True)
    if not batch.written:
        raise HrcdataError("demo: no episode could be recorded (see the errors above)")
    for path in batch.written:
        click.echo(f"      wrote {final(path)}")

    click.echo("[2/5] reading the recordings back (synced RGB-D frames, ground-truth actions) ...")
    report["recordings"] = []
    for path in batch.written:
        rec = summarise_recording(path)
        rec["path"] = str(final(path))
        report["recordings"].append(rec)
        actions = ", ".join(f"{agent}: {' '.join(acts)}" for agent, acts in rec["actions"].items())
        click.echo(f"      {path.name}: {rec['synced_frames']} synced frames x {len(rec['cameras'])} cameras; "
                   f"actions {actions}")

    click.echo(f"[3/5] sorting dataset: {cfg.trajectories} trajectories x {cfg.length} steps, 30% noise, "
               f"{cfg.occlusion:.0%} occlusion (sampled from the sorting MDP; extraction from the "
               f"recordings arrives with the perception pipeline) ...")
    dataset = synthesize_dataset("sorting-single", cfg.trajectories, cfg.length, occlusion=cfg.occlusion, seed=cfg.seed)
    dataset_dir = dataset.write(tmp / "dataset")
    report["dataset"] = {"path": str(final(dataset_dir)), **dataset.counts()}
    click.echo(f"      wrote {final(dataset_dir)} ({dataset.counts()['occluded_steps']} occluded steps)")

    report["models"] = {}
    for learner in ("mmap-birl", "map-birl"):
        click.echo(f"[4/5] training {learner} ...")
        model_dir = tmp / "models" / learner
        doc = fit_and_write(learner, dataset, model_dir, dataset_path=final(dataset_dir),
                            hyperparameters={"seed": cfg.seed, "verbose": not quiet})
        report["models"][learner] = {k: doc[k] for k in ("feature_names", "weights", "iterations", "fit_time_s",
                                                          "metrics")}
        m = doc["metrics"]
        weights = ", ".join(f"{n} {w:+.2f}" for n, w in zip(doc["feature_names"], doc["weights"]))
        click.echo(f"      ILE {m['ile']:.3f}  LBA {m['lba']:.3f}  ILE of its Boltzmann policy "
                   f"{m['ile_boltzmann']:.1f}  weight error {weight_error(m):.3f}  "
                   f"({doc['iterations']} iterations, {doc['fit_time_s']:.1f} s) -> {final(model_dir)}")
        click.echo(f"      weights: {weights}")

    write_text_atomically(tmp / "report.json", json.dumps(report, indent=2) + "\n")
    click.echo(f"[5/5] report: {out / 'report.json'}")
    click.echo("      ILE = Σ_s |V*(s) − V^πL(s)|: value lost under the true reward by acting optimally for the "
               "learned one; LBA = share of states where that policy acts optimally; weight error = "
               "Σ|softmax(true) − softmax(learned)| (the thesis's comparison). ILE and weight error: lower is better.")
    return list(batch.failures)


def weight_error(metrics: dict) -> float:
    return float(sum(abs(d) for d in metrics["softmax_difference"]))


def summarise_recording(path: Path) -> dict:
    """Frames, cameras and the ground-truth action sequence of each agent in one file."""
    from hrcdata.recording import Recording

    actions: dict[str, list[str]] = {}  # each agent's actions, repeats collapsed
    with Recording(path) as rec:
        synced = sum(1 for _ in rec.frames())
        cameras = list(rec.camera_names)
        for message in rec.groundtruth(["agents"]):
            for agent, truth in message.data.items():
                seq = actions.setdefault(agent, [])
                if not seq or seq[-1] != truth["action"]:
                    seq.append(truth["action"])
    return {"path": str(path), "cameras": cameras, "synced_frames": synced,
            "actions": actions, "action_counts": {a: dict(Counter(s)) for a, s in actions.items()}}
