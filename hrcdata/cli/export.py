"""`hrcdata export DATASET --format minari|imitation|hf --out PATH [--agent NAME]`.

The verb brings what the export package may not import itself: the domain's true
rewards (``hrcdata.irl.domains``) and, for the joint team of a dataset whose agents
count their own steps, the join in time (``hrcdata.irl.team_data``)."""

from __future__ import annotations

from pathlib import Path

import click

from hrcdata.cli.options import overwrite_option
from hrcdata.errors import BadInputError

FORMAT_HELP = "minari (offline RL), imitation (BC, GAIL, AIRL; its own environment) or hf (Hugging Face datasets)."
LOADING = {
    "minari": "MINARI_DATASETS_PATH={out} python -c \"import minari; d = minari.load_dataset('{id}')\"",
    "imitation": ".venv/imitation/bin/python -c \"from imitation.data import serialize; "
                 "t = serialize.load('{out}/{id}')\"",
    "hf": "python -c \"import datasets; d = datasets.load_from_disk('{out}')\"",
}


def true_rewards(ds):
    """The domain's true reward R[S, A] per agent, or zeros with the reason."""
    from hrcdata.datasets.exports import Rewards
    from hrcdata.irl.domains import get_domain

    name = ds.meta.domain
    try:
        domain = get_domain(name, ds.meta.mdp_path)
        tables, weights = {}, {}
        for agent in ds.meta.agents:
            mdp = domain.for_agent(agent).mdp
            if mdp.true_weights is None:
                return Rewards(None, f"none: domain {name!r} has no true reward weights; every reward is 0")
            tables[agent], weights[agent] = mdp.reward(mdp.true_weights), mdp.true_weights.tolist()
    except BadInputError as err:
        return Rewards(None, f"none: {err}; every reward is 0")
    features = getattr(domain.mdp, "feature_names", None)
    said = "; ".join(f"{agent} {w}" for agent, w in weights.items())
    return Rewards(tables, f"the true weights of domain {name!r} on its features"
                           f"{' (' + ', '.join(features) + ')' if features else ''}: {said}")


@click.command("export")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--format", "fmt", required=True, metavar="minari|imitation|hf", help=FORMAT_HELP)
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help="The folder to write (a Minari datasets root, imitation's folders, or a save_to_disk folder).")
@overwrite_option("an existing --out")
@click.option("--agent", default=None, metavar="NAME|team",
              help="Export this agent only, or `team`: the joint team in one Minari dataset [default: each agent].")
@click.option("--state", "state", type=click.Choice(["factors", "index"]), default="factors", show_default=True,
              help="Observations as the state factors (MultiDiscrete) or the flat state index (Discrete); "
                   "minari and imitation (hf has both).")
def export(dataset, fmt, out, overwrite, agent, state):
    """Write DATASET where other learners read it: Minari, imitation or Hugging Face datasets.

    Observations are the perceived states and actions; a value not seen (occluded,
    absent) is the value one past the domain's last, flagged per step. Rewards come
    from the domain's true weights (zeros, said in the metadata, where it has none).
    """
    from hrcdata.datasets.exports import TEAM, check_format, export_dataset
    from hrcdata.datasets.exports.episodes import agents_to_export
    from hrcdata.datasets.trajectories import TrajectoryDataset
    from hrcdata.outputs import claim_output

    check_format(fmt)
    if agent == TEAM and fmt == "imitation":
        raise BadInputError("--format imitation takes one agent's trajectories (its learners are single-agent); "
                            "export the joint team with --format minari --agent team")
    with claim_output(out, kind="dir", inputs=[dataset], overwrite=overwrite) as path:
        ds = TrajectoryDataset.read(dataset)
        agents_to_export(ds, agent)
        rewards = true_rewards(ds)
        join = None
        if agent == TEAM and fmt == "minari":
            from hrcdata.irl.team_data import joint_steps_by_stamp as join
        done = export_dataset(ds, fmt, path, agent=agent, rewards=rewards, state=state, source=str(dataset),
                              join_by_stamp=join)
    for item in done.datasets:
        click.echo(f"wrote {item['id']}: {item['episodes']} episodes, {item['steps']} steps, "
                   f"{item['occluded_steps']} occluded, {item['absent_steps']} absent")
    if not rewards.known:
        click.echo(f"rewards: {rewards.source}")
    click.echo(f"into {out}; load with: {LOADING[fmt].format(out=out, id=done.datasets[0]['id'])}")
    return 0
