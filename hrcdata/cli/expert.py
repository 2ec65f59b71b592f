"""`hrcdata expert sorting-team --episodes N --seed S [--noise Q --occlusion P] --out DATASET`:
expert joint demonstrations of the sorting team in the trajectory-dataset format.

The scripted expert team (`hrcdata.tasks.sorting.expert_policy`) runs in the team
Dec-MDP (`hrcdata.irl.sorting_team_env`); `hrcdata.irl.team_data.expert_team_dataset`
documents the rows, the per-agent occlusion and noise, and the seeding.

`hrcdata expert firefighting-open --episodes N --max-agents {2,3} --seed S [--occlusion P]
--out DATASET`: the open firefighting team's scripted expert (thesis 7.3.1,
`hrcdata.irl.firefighting_open`), one episode per team until every fire is out, with
the team id and absent rows of format version 2
(`hrcdata.irl.firefighting_open_data.expert_open_team_dataset` documents the rows).

`hrcdata expert assembly-open --episodes N --seed S [--order task1|task2] [--closed]
[--occlusion P] --out DATASET`: the table-assembly team's scripted expert (thesis 7.3.2,
`hrcdata.tasks.assembly`), one episode per team with its own seeded valid order (or a
study order) until the table is assembled, the human absent until called in, with the
team id and absent rows of format version 2 (`hrcdata.irl.assembly_open_data` documents
the rows; `--closed`: the human present throughout, Dec-AIRL's data).

`hrcdata expert sorting-typed --episodes N --seed S [--occlusion P] --out DATASET`: the
typed sorting team's scripted expert (thesis ch. 8, `hrcdata.irl.sorting_typed`), format
version 3 with each agent's type and gesture (`hrcdata.irl.sorting_typed_data`).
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


@expert.command("firefighting-open")
@click.option("--episodes", type=int, required=True, help="Episodes (each until every fire is out).")
@click.option("--max-agents", "max_agents", type=int, default=3, show_default=True,
              help="Most agents the team may call in: 2 or 3 (the thesis's two tables).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--closed", is_flag=True,
              help="The closed team: every agent present from the start (the data of `train dec-airl`'s baseline).")
@click.option("--occlusion", type=float, default=0.0, show_default=True,
              help="Share of each present agent's steps hidden from the camera, in [0, 1).")
@click.option("--occlusion-mode", type=click.Choice(["random", "block"]), default="random", show_default=True,
              help="Hidden steps at random, or one contiguous block per episode.")
@click.option("--steps", type=int, default=100, show_default=True,
              help="Step limit per episode (the expert finishes in 10-30).")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Dataset folder to write.")
@click.option("--overwrite", is_flag=True, help="Replace an existing dataset folder.")
def firefighting_open(episodes, max_agents, seed, closed, occlusion, occlusion_mode, steps, out, overwrite):
    """Expert joint trajectories of the open urban-firefighting team (agents called in as it pays)."""
    from hrcdata.errors import BadInputError
    from hrcdata.irl.firefighting_open import MAX_AGENTS_CHOICES
    from hrcdata.irl.firefighting_open_data import expert_open_team_dataset
    from hrcdata.outputs import claim_output

    if max_agents not in MAX_AGENTS_CHOICES:
        raise BadInputError(f"--max-agents must be 2 or 3 (the thesis's teams), got {max_agents}")
    if episodes < 1 or steps < 1:
        raise BadInputError(f"--episodes and --steps must be at least 1, got {episodes} and {steps}")
    if not 0.0 <= occlusion < 1.0:
        raise BadInputError(f"--occlusion must be in [0, 1), got {occlusion}")
    with claim_output(out, kind="dir", overwrite=overwrite):
        ds = expert_open_team_dataset(episodes, max_agents=max_agents, seed=seed, occlusion=occlusion,
                                      occlusion_mode=occlusion_mode, max_steps=steps, closed=closed)
        ds.write(out)
    counts, prov = ds.counts(), ds.meta.provenance
    click.echo(f"firefighting-open{' (closed team)' if closed else ''}: {episodes} episodes, "
               f"{counts['steps'] // max_agents} joint steps (mean {prov['mean_length']:.1f} per episode, "
               f"return {prov['mean_return']:.2f}), "
               f"{counts['absent_steps']} absent and {counts['occluded_steps']} occluded agent steps -> {out}")
    return 0


@expert.command("assembly-open")
@click.option("--episodes", type=int, required=True, help="Episodes (each until the table is assembled).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the orders (and the occlusion).")
@click.option("--order", type=click.Choice(["random", "task1", "task2"]), default="random", show_default=True,
              help="Each episode's subtask order: drawn from the 70 valid ones, or the pilot study's task 1 / 2.")
@click.option("--closed", is_flag=True, help="The closed team: the human present from the start, never leaving.")
@click.option("--occlusion", type=float, default=0.0, show_default=True,
              help="Share of each present agent's steps hidden from the camera, in [0, 1).")
@click.option("--occlusion-mode", type=click.Choice(["random", "block"]), default="random", show_default=True,
              help="Hidden steps at random, or one contiguous block per episode.")
@click.option("--steps", type=int, default=60, show_default=True,
              help="Step limit per episode (the expert assembles the table in 21-29).")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Dataset folder to write.")
@click.option("--overwrite", is_flag=True, help="Replace an existing dataset folder.")
def assembly_open(episodes, seed, order, closed, occlusion, occlusion_mode, steps, out, overwrite):
    """Expert joint trajectories of the open table-assembly team (the human called in for the screwings)."""
    from hrcdata.errors import BadInputError
    from hrcdata.irl.assembly_open_data import expert_assembly_dataset
    from hrcdata.outputs import claim_output
    from hrcdata.tasks.assembly import STUDY_ORDERS

    if episodes < 1 or steps < 1:
        raise BadInputError(f"--episodes and --steps must be at least 1, got {episodes} and {steps}")
    if not 0.0 <= occlusion < 1.0:
        raise BadInputError(f"--occlusion must be in [0, 1), got {occlusion}")
    with claim_output(out, kind="dir", overwrite=overwrite):
        ds = expert_assembly_dataset(episodes, seed=seed, occlusion=occlusion, occlusion_mode=occlusion_mode,
                                     max_steps=steps, closed=closed, order=STUDY_ORDERS.get(order))
        ds.write(out)
    counts, prov = ds.counts(), ds.meta.provenance
    click.echo(f"assembly-open{' (closed team)' if closed else ''}: {episodes} episodes, {counts['steps'] // 2} joint "
               f"steps (mean {prov['mean_length']:.1f} per episode, human present {prov['mean_human_steps']:.1f}, "
               f"return {prov['mean_return']:.2f}), {prov['distinct_orders']} distinct orders, "
               f"{counts['absent_steps']} absent and {counts['occluded_steps']} occluded agent steps -> {out}")
    return 0


@expert.command("sorting-typed")
@click.option("--episodes", type=int, required=True, help="Episodes (of --steps joint steps each).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--occlusion", type=float, default=0.0, show_default=True,
              help="Share of each agent's steps hidden from its camera, in [0, 1).")
@click.option("--occlusion-mode", type=click.Choice(["random", "block"]), default="random", show_default=True,
              help="Hidden steps at random, or one contiguous block per episode.")
@click.option("--steps", type=int, default=100, show_default=True, help="Joint steps per episode.")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Dataset folder to write.")
@click.option("--overwrite", is_flag=True, help="Replace an existing dataset folder.")
def sorting_typed(episodes, seed, occlusion, occlusion_mode, steps, out, overwrite):
    """Expert joint trajectories of the typed sorting team (thesis ch. 8: the human tires and
    signals it, the robot speeds up meanwhile), format 3 with type and gesture columns."""
    from hrcdata.errors import BadInputError
    from hrcdata.irl.sorting_typed_data import expert_typed_dataset
    from hrcdata.outputs import claim_output

    if episodes < 1 or steps < 1:
        raise BadInputError(f"--episodes and --steps must be at least 1, got {episodes} and {steps}")
    if not 0.0 <= occlusion < 1.0:
        raise BadInputError(f"--occlusion must be in [0, 1), got {occlusion}")
    with claim_output(out, kind="dir", overwrite=overwrite):
        ds = expert_typed_dataset(episodes, seed=seed, occlusion=occlusion, occlusion_mode=occlusion_mode,
                                  max_steps=steps)
        ds.write(out)
    counts, prov = ds.counts(), ds.meta.provenance
    click.echo(f"sorting-typed: {episodes} episodes, {counts['steps'] // 2} joint steps, {prov['mean_placed']:.1f} "
               f"onions sorted and return {prov['mean_return']:.2f} per episode, human fatigued "
               f"{prov['human_fatigued_share']:.0%} of steps, {counts['occluded_steps']} occluded agent steps -> {out}")
    return 0
