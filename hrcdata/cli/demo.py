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
"""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path

import click


@click.command("demo")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("hrcdata-demo"), show_default=True,
              help="Folder for recordings, dataset, models and report.")
@click.option("--episodes", type=int, default=2, show_default=True, help="Sorting episodes to record.")
@click.option("--seconds", type=float, default=6.0, show_default=True, help="Length of each episode.")
@click.option("--width", type=int, default=320, show_default=True, help="Camera image width.")
@click.option("--height", type=int, default=240, show_default=True, help="Camera image height.")
@click.option("--trajectories", type=int, default=12, show_default=True,
              help="Trajectories in the training dataset (the thesis's 12).")
@click.option("--length", type=int, default=135, show_default=True,
              help="Steps per trajectory (the thesis's 135).")
@click.option("--occlusion", type=float, default=0.2, show_default=True, help="Fraction of occluded steps.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of everything random.")
@click.option("--jobs", type=int, default=None, help="Recording processes (default: one per core).")
@click.option("--no-progress", is_flag=True, help="No progress bars on stderr.")
def demo(out, episodes, seconds, width, height, trajectories, length, occlusion, seed, jobs, no_progress):
    """Record a few episodes, read them back, build a dataset, train MMAP-BIRL, report."""
    from hrcdata.errors import HrcdataError
    from hrcdata.recording import record_episodes
    from hrcdata.sim.cells import CellFactory
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    try:
        config = SortingCellConfig(width=width, height=height)
    except ValueError as err:
        raise HrcdataError(f"demo: {err}") from None
    out.mkdir(parents=True, exist_ok=True)
    report: dict = {"seed": seed}

    # 1. record
    click.echo(f"[1/5] recording {episodes} sorting episode(s) of {seconds:g} s at {width}x{height} ...")
    t0 = time.perf_counter()
    batch = record_episodes(out / "recordings", episodes=episodes, seconds=seconds, seed=seed,
                            cell_factory=CellFactory("sorting", config), jobs=jobs, progress=not no_progress)
    report["record"] = {"files": [str(p) for p in batch.written], "seconds": round(time.perf_counter() - t0, 2),
                        "failures": [f"{r.path}: {r.error}" for r in batch.failures]}
    for failure in batch.failures:
        click.echo(f"      failed: {failure.path}: {failure.error}", err=True)
    if not batch.written:
        raise HrcdataError("demo: no episode could be recorded (see the errors above)")
    for path in batch.written:
        click.echo(f"      wrote {path}")

    # 2. inspect
    click.echo("[2/5] reading the recordings back (synced RGB-D frames, ground-truth actions) ...")
    report["recordings"] = [summarise_recording(path) for path in batch.written]
    for rec in report["recordings"]:
        actions = ", ".join(f"{agent}: {' '.join(acts)}" for agent, acts in rec["actions"].items())
        click.echo(f"      {Path(rec['path']).name}: {rec['synced_frames']} synced frames x "
                   f"{len(rec['cameras'])} cameras; actions {actions}")

    # 3. dataset
    click.echo(f"[3/5] sorting dataset: {trajectories} trajectories x {length} steps, 30% noise, "
               f"{occlusion:.0%} occlusion (sampled from the sorting MDP; extraction from the "
               f"recordings arrives with the perception pipeline) ...")
    from hrcdata.irl.demos import synthesize_dataset

    dataset = synthesize_dataset("sorting", trajectories, length, occlusion=occlusion, seed=seed)
    dataset_dir = dataset.write(out / "dataset")
    report["dataset"] = {"path": str(dataset_dir), **dataset.counts()}
    click.echo(f"      wrote {dataset_dir} ({dataset.counts()['occluded_steps']} occluded steps)")

    # 4. train
    from hrcdata.irl.models import fit_and_write

    report["models"] = {}
    for learner in ("mmap-birl", "map-birl"):
        click.echo(f"[4/5] training {learner} ...")
        doc = fit_and_write(learner, dataset, out / "models" / learner, dataset_path=dataset_dir,
                            hyperparameters={"seed": seed, "verbose": not no_progress})
        report["models"][learner] = {k: doc[k] for k in ("weights", "iterations", "fit_time_s", "metrics")}
        m = doc["metrics"]
        click.echo(f"      ILE {m['ile']:.3f}  LBA {m['lba']:.3f}  ILE of its Boltzmann policy "
                   f"{m['ile_boltzmann']:.1f}  weight error {weight_error(m):.3f}  "
                   f"({doc['iterations']} iterations, {doc['fit_time_s']:.1f} s) -> {out / 'models' / learner}")

    # 5. report
    from hrcdata.fileio import write_text_atomically

    report_path = write_text_atomically(out / "report.json", json.dumps(report, indent=2) + "\n")
    click.echo(f"[5/5] report: {report_path}")
    click.echo("      ILE: value lost by acting optimally for the learned reward; weight error: "
               "Σ|softmax(true) − softmax(learned)| (the thesis's comparison). Lower is better.")
    return 1 if batch.failures else 0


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
