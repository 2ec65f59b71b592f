"""`hrcdata experiment dec-airl --out DIR`: the thesis's Table 6.2 trend on the sorting team
(Dec-AIRL, centralised AIRL and BC at 1k, 5k, 10k and 25k expert pairs over seeds) and
adverse interactions with a noisy view of the human (`hrcdata.irl.team_experiments`).
Registered on the `experiment` group in hrcdata/cli/experiment.py."""

from __future__ import annotations

from pathlib import Path

import click


def _ints(text: str, what: str) -> tuple[int, ...]:
    from hrcdata.errors import BadInputError
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise BadInputError(f"{what} must be comma-separated whole numbers, got {text!r}") from None
    if not values:
        raise BadInputError(f"{what}: give at least one")
    return values


@click.command("dec-airl")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("experiments"), show_default=True,
              help="Folder for dec_airl.csv, dec_airl_summary.csv and dec_airl.png.")
@click.option("--sizes", default="1000,5000,10000,25000", show_default=True, help="Expert joint pairs, comma-separated.")
@click.option("--seeds", type=int, default=3, show_default=True, help="Seeds (datasets and initialisations) per size.")
@click.option("--seed", type=int, default=0, show_default=True, help="First seed.")
@click.option("--learners", default="dec-airl,central-airl,bc", show_default=True, help="Comma-separated learners.")
@click.option("--flip-rate", type=float, default=0.3, show_default=True,
              help="Noisy view of the human: a known onion prediction seen flipped with this probability.")
@click.option("--observation-model", "observation_dataset", type=click.Path(path_type=Path), default=None,
              help="Use this sorting-team dataset's observation model as the noisy view instead of --flip-rate.")
@click.option("--iterations", type=int, default=None, help="Training iterations (default: each learner's).")
@click.option("--episodes", type=int, default=200, show_default=True, help="Executed episodes per evaluation.")
@click.option("--jobs", type=int, default=None, help="Worker processes [default: the available cores].")
@click.option("--overwrite", is_flag=True, help="Replace existing dec_airl.* files in --out.")
@click.option("--quiet", is_flag=True, help="No progress on stderr.")
def dec_airl(out, sizes, seeds, seed, learners, flip_rate, observation_dataset, iterations, episodes, jobs,
             overwrite, quiet):
    """Dec-AIRL vs centralised AIRL vs BC: LBA against data size, adverse interactions under noise."""
    from hrcdata.errors import BadInputError
    from hrcdata.irl.team_experiments import TeamExperiment, run_and_write

    from hrcdata.cli.options import resolve_jobs_for_cli
    jobs = resolve_jobs_for_cli(jobs)
    if iterations is not None and iterations < 1:
        raise BadInputError(f"--iterations must be positive, got {iterations}")
    from hrcdata.outputs import check_output, output_lock

    out = check_output(out, kind="files", names=("dec_airl.csv", "dec_airl_summary.csv", "dec_airl.png"),
                       inputs=[observation_dataset] if observation_dataset else (), overwrite=overwrite)
    O, channel = None, f"flip {flip_rate:g}"
    if observation_dataset is not None:
        from hrcdata.datasets.trajectories import TrajectoryDataset
        ds = TrajectoryDataset.read(observation_dataset)
        human_model = ds.observation_model_for("human") if "human" in ds.meta.agents else None
        if ds.meta.domain != "sorting-team" or human_model is None:
            raise BadInputError(f"{observation_dataset}: need a sorting-team dataset with an observation model of the "
                                f"human (domain {ds.meta.domain!r}, model {'present' if human_model is not None else 'absent'}"
                                f"); run `hrcdata obs-model` on it first")
        O, channel = human_model, f"model of {observation_dataset.name}"
    exp = TeamExperiment(learners=tuple(l.strip() for l in learners.split(",") if l.strip()),
                         sizes=_ints(sizes, "--sizes"), seeds=seeds, seed=seed, flip_rate=flip_rate,
                         observation_model=O, channel=channel, iterations=iterations, episodes=episodes)
    with output_lock(out):
        result = run_and_write(exp, out, jobs=jobs, progress=not quiet)
    for e in result["summary"]:
        click.echo(f"{e['learner']:12s} {e['pairs']:6d} pairs: LBA robot {e['lba_robot_mean']:.3f} "
                   f"[{e['lba_robot_min']:.3f}, {e['lba_robot_max']:.3f}] human {e['lba_human_mean']:.3f}; adverse "
                   f"per episode exact {e['adverse_mean']:.2f}, noisy view {e['adverse_noisy_mean']:.2f} "
                   f"(inferred {e['adverse_noisy_inferred_mean']:.2f}); {e['time_s_mean']:.0f}s")
    load = result["load_average"]
    click.echo(f"wall {result['wall_s']:.0f}s, load average {load['start'][0]:.2f} -> {load['end'][0]:.2f}")
    for f in result["files"]:
        click.echo(f"wrote {f}")
    return 0
