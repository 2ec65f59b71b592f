"""`hrcdata train {dec-airl,central-airl,bc,odec-airl} DATASET --out MODEL_DIR`: the team learners.

dec-airl, central-airl and bc train on a sorting-team dataset; odec-airl on an open
team's, firefighting-open or assembly-open (format version 2, `hrcdata expert
firefighting-open` / `hrcdata expert assembly-open`). dec-airl on an open team's dataset
with every agent present throughout (`hrcdata expert ... --closed`) trains the closed
team's Dec-AIRL, the baseline of the thesis's Tables 7.1 and 7.2 (its rollouts in the
closed team's env; `hrcdata.irl.team_learners.CLOSED_TEAM_BASELINES`). An open-team
learner's model
folder holds policy_agent_<i>.csv with the team id as a column, for the (team, state)
pairs the demonstrations visit (`hrcdata.irl.team_model.write_open_team_model`).

Each is a subcommand of `hrcdata train` (hrcdata/cli/train.py lists them beside the
tabular learners). Kept import-light: torch is imported when a team learner runs.

While training, a checkpoint is kept next to the output (`.<MODEL_DIR name>.checkpoint.pt`,
written atomically every `--checkpoint-every` iterations); `--resume` continues an
interrupted run from it bit-identically. On success the model folder (model.json,
policy_robot.csv, policy_human.csv, checkpoint.pt; `hrcdata.irl.team_model`) is written
atomically and the side checkpoint removed.
"""

from __future__ import annotations

from pathlib import Path

import click

# name -> summary (the learners themselves: hrcdata.irl.team_learners).
TEAM_LEARNERS = {
    "dec-airl": "decentralised adversarial IRL: AIRL discriminator, Dec-PPO generator (thesis ch. 6); on a "
                "closed firefighting-open / assembly-open team's data, the baseline of Tables 7.1 / 7.2",
    "central-airl": "AIRL on the joint state and action (the MA-AIRL / MMDP baseline)",
    "bc": "behaviour cloning, one classifier per agent on its local state (baseline)",
}
# Open-team learners (format version 2 datasets): `hrcdata train` lists them in a section
# of their own (``train`` below: train.py's group with them added).
OPEN_TEAM_LEARNERS = {
    "odec-airl": "Dec-AIRL for open teams: team id as an input, absent agents masked (thesis 7.2)",
}
ALL_TEAM_LEARNERS = {**TEAM_LEARNERS, **OPEN_TEAM_LEARNERS}
# The domain of each open-team learner's datasets.
TEAM_DOMAINS = {"odec-airl": "firefighting-open or assembly-open"}
# Flags only the team learners take (a tabular learner given one says so in one line).
TEAM_FLAGS = ("--device", "--iterations", "--checkpoint-every", "--resume")


def make_team_command(learner: str) -> click.Command:
    from hrcdata.cli.options import overwrite_option, quiet_option

    def run(dataset, out, overwrite, seed, iterations, device, checkpoint_every, resume, quiet):
        return train_team(learner, dataset, out, seed=seed, device=device, iterations=iterations,
                          checkpoint_every=checkpoint_every, resume=resume, overwrite=overwrite, quiet=quiet)

    decorators = [
        click.argument("dataset", type=click.Path(path_type=Path)),
        click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Model folder to write."),
        overwrite_option("an existing model folder"),
        click.option("--seed", type=int, default=0, show_default=True, help="Seed of initialisation and rollouts."),
        click.option("--iterations", type=int, default=None, help="Training iterations [default: the learner's]."),
        click.option("--device", default="cpu", show_default=True, help="torch device (cpu, cuda, cuda:1)."),
        click.option("--checkpoint-every", type=int, default=10, show_default=True,
                     help="Iterations between checkpoints."),
        click.option("--resume", is_flag=True, help="Continue an interrupted run from its checkpoint, bit-identically."),
        quiet_option,
    ]
    command = run
    for decorate in reversed(decorators):
        command = decorate(command)
    return click.Command(learner, callback=run, params=list(reversed(command.__click_params__)),
                         help=f"Train {learner} on a {TEAM_DOMAINS.get(learner, 'sorting-team')} DATASET: "
                              f"{ALL_TEAM_LEARNERS[learner]}.\n\n"
                              "LBA = the share of the states the expert team reaches (with the agent present) "
                              "where the learned policy's action is the expert's, per agent.")


def __getattr__(name: str):
    """``train``: the `hrcdata train` group (hrcdata/cli/__init__.py's VERBS point here)."""
    if name == "train":
        return _train_group()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _train_group() -> click.Group:
    """train.py's `hrcdata train` group with the open-team learners added as subcommands."""
    from hrcdata.cli.train import TrainGroup, train

    from hrcdata.cli import experiment_typed as typed

    class OpenTeamTrainGroup(TrainGroup):
        def list_commands(self, ctx):
            return [*super().list_commands(ctx), *OPEN_TEAM_LEARNERS, *typed.TYPED_COMMANDS]

        def get_command(self, ctx, name):
            if name in OPEN_TEAM_LEARNERS:
                return make_team_command(name)
            if name in typed.TYPED_COMMANDS:  # the typed team's (sorting-typed): hrcdata/cli/experiment_typed.py
                return {"belief": typed.train_belief, "tb-dec-airl": typed.train_tb_dec_airl}[name]
            return super().get_command(ctx, name)

        def format_commands(self, ctx, formatter):
            super().format_commands(ctx, formatter)
            with formatter.section("Open-team learners (firefighting-open, assembly-open joint trajectories, format 2)"):
                formatter.write_dl(list(OPEN_TEAM_LEARNERS.items()))
            with formatter.section("Typed team (sorting-typed joint trajectories with types, format 3)"):
                formatter.write_dl(list(typed.TYPED_COMMANDS.items()))

    return OpenTeamTrainGroup(name=train.name, callback=train.callback, params=train.params, help=train.help,
                              short_help=train.short_help, context_settings=train.context_settings)


def side_checkpoint(out: Path) -> Path:
    return out.with_name(f".{out.name}.checkpoint.pt")


def progress_line(learner: str, total: int, m: dict) -> str:
    parts = [f"{learner} {m['iteration']}/{total}"]
    if "disc_loss" in m:
        parts.append(f"D loss {m['disc_loss']:.3f} acc expert {m['disc_expert_accuracy']:.2f} "
                     f"policy {m['disc_policy_accuracy']:.2f}")
        entropies = "/".join(f"{v:.2f}" for k, v in m.items() if k.startswith("entropy_"))
        parts.append(f"reward {m['airl_reward']:+.3f} entropy {entropies} kl {m['approx_kl']:.4f}")
        if "episode_adverse" in m:
            parts.append(f"episode return {m['episode_return']:.1f} adverse {m['episode_adverse']:.2f}")
        else:
            parts.append(f"episode return {m['episode_return']:.1f} length {m['episode_length']:.1f} "
                         f"agents {m['episode_agents']:.2f}")
    if "bc_loss" in m:
        parts.append(f"loss {m['bc_loss']:.4f}")
    parts.append("LBA " + " ".join(f"{k[4:]} {v:.3f}" for k, v in m.items() if k.startswith("lba_")))
    parts.append(f"{m['elapsed_s']:.0f}s")
    return " | ".join(parts)


def train_team(learner: str, dataset: Path, out: Path, seed: int = 0, device: str = "cpu", iterations=None,
               checkpoint_every: int = 10, resume: bool = False, overwrite: bool = False, quiet: bool = False) -> int:
    from hrcdata.errors import BadInputError

    from hrcdata.outputs import claim_output

    if checkpoint_every < 1:
        raise BadInputError(f"--checkpoint-every must be positive, got {checkpoint_every}")
    if iterations is not None and iterations < 1:
        raise BadInputError(f"--iterations must be positive, got {iterations}")
    with claim_output(out, kind="dir", inputs=[dataset], overwrite=overwrite):
        return _train_team(learner, dataset, out, seed, device, iterations, checkpoint_every, resume, quiet)


def _train_team(learner, dataset, out, seed, device, iterations, checkpoint_every, resume, quiet) -> int:
    from hrcdata.errors import BadInputError

    checkpoint = side_checkpoint(out)
    if resume and not checkpoint.is_file():
        raise BadInputError(f"--resume: no checkpoint {checkpoint} (nothing was interrupted there); "
                            f"train without --resume")

    import torch

    from hrcdata.datasets.trajectories import TrajectoryDataset
    from hrcdata.irl.team_data import TeamDemonstrations
    from hrcdata.irl.team_learners import CLOSED_TEAM_BASELINES, make_team_learner
    from hrcdata.irl.team_model import write_team_model

    # Small networks: one thread is fastest, and it keeps a resumed run bit-identical.
    torch.set_num_threads(1)
    overrides = {"seed": seed} if iterations is None else {"seed": seed, "iterations": iterations}
    ds = TrajectoryDataset.read(dataset)
    model = make_team_learner(learner, device=device, domain=ds.meta.domain, **overrides)
    if learner in TEAM_DOMAINS or (learner == "dec-airl" and ds.meta.domain in CLOSED_TEAM_BASELINES):
        return _train_open_team(learner, model, dataset, out, checkpoint, checkpoint_every, resume, quiet)
    demos = TeamDemonstrations.from_dataset(ds, where=str(dataset))
    doc = _fit_and_write(learner, model, demos, write_team_model, out, dataset, checkpoint, checkpoint_every, resume,
                         quiet)
    lba = doc["metrics"]["lba"]
    ex = doc["metrics"]["execution"]
    click.echo(f"{learner}: {doc['iterations']} iterations, {doc['fit_time_s']:.1f}s, LBA robot "
               f"{lba['robot']['lba']:.3f} human {lba['human']['lba']:.3f}; executed beside the scripted human: "
               f"{ex['correct_mean']:.1f} onions sorted, {ex['adverse_mean']:.2f} adverse interactions per episode "
               f"-> {out}")
    c = demos.counts
    click.echo(f"trained on {c['pairs']} joint pairs ({c['pairs_with_successor']} with a seen successor) from "
               f"{c['episodes']} episodes; {c['occluded_pairs']} joint steps with an occluded agent left out"
               f"{' (agents joined by stamp_ns)' if c.get('joined_by_stamp') else ''}")
    return 0


def _fit_and_write(learner, model, demos, write, out, dataset, checkpoint, checkpoint_every, resume, quiet) -> dict:
    """Fit with progress lines and checkpoints, write the model folder with `write`, drop
    the checkpoint beside it; the folder's model.json as a dict."""
    total = model.config.iterations
    report = None if quiet else (lambda m: click.echo(progress_line(learner, total, m), err=True))
    model.fit(demos, checkpoint=checkpoint, resume=resume, checkpoint_every=checkpoint_every, progress=report)
    doc = write(out, model, dataset=dataset)
    checkpoint.unlink(missing_ok=True)
    return doc


def _train_open_team(learner, model, dataset, out, checkpoint, checkpoint_every, resume, quiet) -> int:
    """An open-team learner (odec-airl): its own demonstrations and model folder."""
    from hrcdata.irl.team_model import write_open_team_model

    demos = model.read_demonstrations(dataset)
    doc = _fit_and_write(learner, model, demos, write_open_team_model, out, dataset, checkpoint, checkpoint_every,
                         resume, quiet)
    lba = doc["metrics"]["lba"]
    click.echo(f"{learner}: {doc['iterations']} iterations, {doc['fit_time_s']:.1f}s, LBA "
               + " ".join(f"{agent} {m['lba']:.3f}" for agent, m in lba.items())
               + f" (states the expert team reaches, agent present) -> {out}")
    c = demos.counts
    click.echo(f"trained on {c['pairs']} joint pairs ({c['pairs_with_successor']} with a successor, "
               f"{c['terminal_pairs']} terminal) from {c['episodes']} episodes, {c['absent_agent_steps']} absent "
               f"agent-steps masked; {c['occluded_pairs']} joint steps with an occluded agent left out")
    return 0
