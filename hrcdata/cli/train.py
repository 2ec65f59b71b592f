"""`hrcdata train LEARNER DATASET --out MODEL_DIR`: fit a learner on a trajectory dataset.

One subcommand per registered learner (`hrcdata.irl.learners.LEARNERS`); its options
are its config dataclass's knobs, so `hrcdata train mmap-birl --help` shows every
hyperparameter with the thesis's default and its range. The model folder is
`hrcdata.irl.models` (model.json + policy.csv), written atomically.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from hrcdata.cli.options import build_config, knob_option, overwrite_option
from hrcdata.cli.train_team import TEAM_FLAGS, TEAM_LEARNERS, make_team_command
from hrcdata.config import cli_flag, is_knob
from hrcdata.errors import BadInputError
from hrcdata.irl.learners import LEARNERS, config_class

# Fields of a learner config that are not options (set from other flags).
_NOT_OPTIONS = ("verbose",)
# The learners that model observation noise through the agent's P(o | s, a) (MAP-BIRL
# takes the observations as true): they take `--observation-model PATH`.
OBSERVATION_MODEL_LEARNERS = ("mmap-birl", "hidden-data-em")


def _knob_fields(learner: str) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(config_class(learner)) if is_knob(f) and f.name not in _NOT_OPTIONS]


def summarise_weights(doc: dict) -> str:
    names = doc.get("feature_names") or [f"w{k}" for k in range(len(doc["weights"]))]
    return ", ".join(f"{n} {w:.4f}" for n, w in zip(names, doc["weights"]))


class LearnerCommand(click.Command):
    """A learner's train command; an option that only other learners take is refused in
    one line that says which learners take it."""

    def parse_args(self, ctx, args):
        try:
            return super().parse_args(ctx, args)
        except click.NoSuchOption as err:
            takers = [name for name in LEARNERS if name != self.name
                      and err.option_name in {cli_flag(f) for f in _knob_fields(name)}]
            if err.option_name in TEAM_FLAGS:
                takers += [name for name in TEAM_LEARNERS if name != self.name]
            if err.option_name == "--observation-model":
                takers += [name for name in OBSERVATION_MODEL_LEARNERS if name != self.name]
            if takers:
                raise BadInputError(f"{err.option_name} applies to {_and_list(takers)}, not {self.name} "
                                    f"(see `hrcdata train {self.name} --help`)") from None
            raise


def make_train_command(learner: str) -> click.Command:
    knobs = _knob_fields(learner)

    def run(dataset, out, overwrite, mdp_path, agent, quiet, observation_model=None, **values):
        from hrcdata.datasets.trajectories import TrajectoryDataset
        from hrcdata.irl.models import fit_and_write
        from hrcdata.outputs import claim_output

        config = build_config(config_class(learner), values)
        hyperparameters = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
        hyperparameters["verbose"] = not quiet
        inputs = [dataset] + [p for p in (mdp_path, observation_model) if p]
        with claim_output(out, kind="dir", inputs=inputs, overwrite=overwrite):
            ds = TrajectoryDataset.read(dataset)
            record = None
            if observation_model is not None:
                ds, record = with_observation_model(ds, observation_model, agent, where=str(dataset))
            doc = fit_and_write(learner, ds, out, hyperparameters=hyperparameters, dataset_path=dataset,
                                mdp_path=mdp_path, agent=agent, observation_model=record)
        click.echo(f"{learner} ({doc['agent']}): weights [{summarise_weights(doc)}], log posterior "
                   f"{doc['log_posterior']:.4f}, {doc['iterations']} iterations, {doc['fit_time_s']:.2f}s -> {out}")
        if record is not None:
            click.echo(f"observation model of {doc['agent']} from {observation_model} (in place of "
                       f"{record['replaces']})")
        if doc["metrics"] is not None:
            m = doc["metrics"]
            click.echo(f"ILE {m['ile']:.4f}  LBA {m['lba']:.4f}  (ILE of the learned Boltzmann policy "
                       f"{m['ile_boltzmann']:.4f}); ILE = Σ_s |V*(s) − V^πL(s)| under the true reward, LBA = share "
                       f"of states where πL acts optimally")
        return 0

    decorators = [
        click.argument("dataset", type=click.Path(path_type=Path)),
        click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Model folder to write."),
        overwrite_option("an existing model folder"),
        click.option("--agent", default=None,
                     help="Whose trajectories to learn from (datasets with several agents, e.g. human)."),
        click.option("--mdp", "mdp_path", type=click.Path(path_type=Path), default=None,
                     help="Custom MDP .npz (default: the dataset's registered domain)."),
        *(knob_option(config_class(learner), f.name) for f in knobs),
        *([click.option("--observation-model", "observation_model", type=click.Path(path_type=Path), default=None,
                        metavar="DATASET|FILE.npy",
                        help="The agent's observation model from elsewhere: a dataset folder's stored model "
                             "(same domain; e.g. the rig's simulated cell after `hrcdata obs-model`) or an "
                             "[S·A, S·A] .npy, in place of DATASET's own; recorded in model.json.")]
          if learner in OBSERVATION_MODEL_LEARNERS else []),
        click.option("--quiet", is_flag=True, help="No progress on stderr."),
    ]
    command = run
    for decorate in reversed(decorators):
        command = decorate(command)
    params = list(reversed(command.__click_params__))
    doc = (f"Train {learner} on a trajectory DATASET: {LEARNERS[learner].summary}.\n\n"
           "ILE = Σ_s |V*(s) − V^πL(s)|, the value the learned reward's optimal policy πL loses "
           "under the true reward; LBA = the share of states where πL's action is optimal for the "
           "true reward (both need a domain with true weights).")
    return LearnerCommand(learner, callback=run, params=params, help=doc)


def with_observation_model(ds, path: Path, agent: str | None, where: str):
    """`ds` with its learning agent's observation model taken from `path` (a dataset
    folder or a .npy), and the provenance record model.json keeps of it."""
    from hrcdata.datasets.observation_models import observation_model_from
    from hrcdata.datasets.trajectories import TrajectoryDataset
    from hrcdata.irl.common import learning_agent

    agent = learning_agent(ds, agent)
    model, record = observation_model_from(path, ds.meta, agent, where=where)
    record["replaces"] = ("the dataset's own model" if ds.observation_model_for(agent) is not None
                          else "none: the dataset's observations would have been taken as exact")
    return TrajectoryDataset(ds.meta, ds.steps, {**(ds.observation_models or {}), agent: model}), record


def _and_list(names) -> str:
    """'a', 'a and b', 'a, b and c'."""
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"


class TrainGroup(click.Group):
    """Subcommands made on demand from the learner registry (no learner is imported to
    list them)."""

    def list_commands(self, ctx):
        return [*LEARNERS, *TEAM_LEARNERS]

    def get_command(self, ctx, name):
        if name in TEAM_LEARNERS:
            return make_team_command(name)
        return make_train_command(name) if name in LEARNERS else None

    def format_commands(self, ctx, formatter):
        with formatter.section("Learners (tabular, one agent's trajectories)"):
            formatter.write_dl([(name, entry.summary) for name, entry in LEARNERS.items()])
        with formatter.section("Team learners (sorting-team joint trajectories)"):
            formatter.write_dl(list(TEAM_LEARNERS.items()))


@click.group("train", cls=TrainGroup)
def train():
    """Train an IRL learner on a trajectory dataset: hrcdata train LEARNER DATASET --out MODEL_DIR."""
