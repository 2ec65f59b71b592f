"""`hrcdata expert sorting-team --episodes N --seed S [--noise Q --occlusion P] --out DATASET`:
expert joint demonstrations of the sorting team in the trajectory-dataset format.

The scripted expert team (`hrcdata.tasks.sorting.expert_policy`) runs in the team
Dec-MDP (`hrcdata.irl.sorting_team_env`); `hrcdata.irl.team_data.expert_team_dataset`
documents the rows, the per-agent occlusion and noise, and the seeding.
"""

from __future__ import annotations

from pathlib import Path

import click


@click.group("expert")
def expert():
    """Write expert demonstrations of a task as a trajectory dataset."""


@expert.command("sorting-team")
@click.option("--episodes", type=int, required=True, help="Episodes (of --steps joint steps each).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--noise", type=float, default=0.0, show_default=True,
              help="Observer noise: a known onion prediction seen flipped with this probability.")
@click.option("--occlusion", type=float, default=0.0, show_default=True,
              help="Share of each agent's steps hidden from its camera, in [0, 1).")
@click.option("--occlusion-mode", type=click.Choice(["random", "block"]), default="random", show_default=True,
              help="Hidden steps at random, or one contiguous block per episode.")
@click.option("--start", type=click.Choice(["uniform", "home"]), default="uniform", show_default=True,
              help="Start states: uniform over the valid ones (the thesis's code) or both at home (the cell's).")
@click.option("--steps", type=int, default=100, show_default=True, help="Joint steps per episode.")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Dataset folder to write.")
@click.option("--overwrite", is_flag=True, help="Replace an existing dataset folder.")
def sorting_team(episodes, seed, noise, occlusion, occlusion_mode, start, steps, out, overwrite):
    """Expert joint trajectories of the human-robot sorting team (agents robot and human)."""
    from hrcdata.irl.team_data import expert_team_dataset
    from hrcdata.outputs import claim_output

    with claim_output(out, kind="dir", overwrite=overwrite):
        ds = expert_team_dataset(episodes, seed=seed, noise=noise, occlusion=occlusion, occlusion_mode=occlusion_mode,
                                 start=start, max_steps=steps)
        ds.write(out)
    counts = ds.counts()
    click.echo(f"sorting-team: {episodes} episodes, {counts['steps'] // 2} joint pairs, "
               f"{counts['occluded_steps']} occluded agent steps, noise {noise:g} -> {out}")
    return 0
