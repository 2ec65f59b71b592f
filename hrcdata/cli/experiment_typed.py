"""The typed sorting team's verbs (thesis ch. 8; `hrcdata.irl.sorting_typed`):

- `hrcdata train belief DATASET --out MODEL`: the belief module (one GRU per agent over the
  other's type, `hrcdata.irl.belief`) on a sorting-typed dataset with true types, its
  held-out error against the exact Eq. 8.1 update printed and kept in belief.json;
- `hrcdata train tb-dec-airl DATASET --belief MODEL --out MODEL_DIR`: Algorithm 4
  (`hrcdata.irl.tb_dec_airl`), with `train dec-airl`'s conventions (seeded, a side
  checkpoint every `--checkpoint-every` iterations, `--resume`, `--device`);
- `hrcdata experiment tb-dec-airl --out DIR`: Table 8.1 (`hrcdata.irl.tb_dec_airl_experiments`).

The train verbs are listed by `hrcdata train` (hrcdata/cli/train_team.py's group), the
experiment registered on the `experiment` group in hrcdata/cli/experiment.py.
"""

from __future__ import annotations

import functools
from pathlib import Path

import click

TYPED_COMMANDS = {
    "belief": "the belief module: a GRU per agent over the other's type, from its actions (thesis 8.1.2)",
    "tb-dec-airl": "type-based Dec-AIRL: beliefs as inputs of actors, critic and discriminator (thesis ch. 8)",
}


@click.command("belief")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Belief model folder to write.")
@click.option("--overwrite", is_flag=True, help="Replace an existing model folder.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of initialisation and the held-out split.")
@click.option("--epochs", type=int, default=None, help="Full-batch Adam epochs [default: the config's, 200].")
@click.option("--hidden", type=int, default=None, help="GRU units [default: 16].")
@click.option("--holdout", type=float, default=None,
              help="Share of the episodes held out to measure against the exact update [default: 0.2].")
def train_belief(dataset, out, overwrite, seed, epochs, hidden, holdout):
    """Train the belief module on a sorting-typed DATASET with true types (`hrcdata expert sorting-typed`)."""
    import torch

    from hrcdata.irl.belief import BeliefConfig, BeliefModule
    from hrcdata.irl.sorting_typed_data import TypedEpisodes
    from hrcdata.outputs import claim_output

    torch.set_num_threads(1)
    knobs = {k: v for k, v in (("epochs", epochs), ("hidden", hidden), ("holdout", holdout)) if v is not None}
    config = BeliefConfig(seed=seed, **knobs)
    with claim_output(out, kind="dir", inputs=[dataset], overwrite=overwrite):
        episodes = TypedEpisodes.read(dataset)
        model = BeliefModule(config).fit(episodes)
        model.save(out, dataset=dataset)
    click.echo(f"belief: {model.metrics_['train_episodes']} episodes trained on, {model.fit_time_:.1f}s -> {out}")
    held = model.metrics_["heldout"]
    if held is None:
        click.echo("no held-out episodes (--holdout 0): not measured against the exact update")
    for agent, m in (held or {}).items():
        click.echo(f"  {agent}'s belief on {m['steps']} held-out steps: |b_GRU - b_exact| mean "
                   f"{m['mean_abs_error']:.4f}, max {m['max_abs_error']:.4f}; most probable type right "
                   f"{m['accuracy_gru']:.3f} (GRU) / {m['accuracy_exact']:.3f} (exact Eq. 8.1)")
    return 0


@click.command("tb-dec-airl")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--belief", "belief_path", type=click.Path(path_type=Path), required=True,
              help="Belief model folder (`hrcdata train belief`) for this domain.")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Model folder to write.")
@click.option("--overwrite", is_flag=True, help="Replace an existing model folder.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of initialisation and rollouts.")
@click.option("--iterations", type=int, default=None, help="Training iterations [default: the learner's, 100].")
@click.option("--device", default="cpu", show_default=True, help="torch device (cpu, cuda, cuda:1).")
@click.option("--checkpoint-every", type=int, default=10, show_default=True, help="Iterations between checkpoints.")
@click.option("--resume", is_flag=True, help="Continue an interrupted run from its checkpoint, bit-identically.")
@click.option("--without-belief", is_flag=True,
              help="Train Table 8.1's baseline, Dec-AIRL with no belief input (the belief model still gives "
                   "the LBA's belief bins).")
@click.option("--quiet", is_flag=True, help="No progress on stderr.")
def train_tb_dec_airl(dataset, belief_path, out, overwrite, seed, iterations, device, checkpoint_every, resume,
                      without_belief, quiet):
    """Train TB-Dec-AIRL on a sorting-typed DATASET (format 3, types and gestures) with a belief model.

    LBA = per agent, the share of the (local state, belief bin) pairs of held-out expert
    episodes where the learned policy's action is the expert's. --without-belief: the
    same learner with no belief input (typed-dec-airl, Table 8.1's Dec-AIRL)."""
    from hrcdata.cli.train_team import _fit_and_write, side_checkpoint
    from hrcdata.errors import BadInputError
    from hrcdata.outputs import claim_output

    if checkpoint_every < 1:
        raise BadInputError(f"--checkpoint-every must be positive, got {checkpoint_every}")
    if iterations is not None and iterations < 1:
        raise BadInputError(f"--iterations must be positive, got {iterations}")
    checkpoint = side_checkpoint(out)
    with claim_output(out, kind="dir", inputs=[dataset, belief_path], overwrite=overwrite):
        if resume and not checkpoint.is_file():
            raise BadInputError(f"--resume: no checkpoint {checkpoint} (nothing was interrupted there); "
                                f"train without --resume")
        import torch

        from hrcdata.irl.belief import BeliefModule
        from hrcdata.irl.dec_airl import AIRLConfig
        from hrcdata.irl.sorting_typed_data import TypedEpisodes
        from hrcdata.irl.tb_dec_airl import TBDecAIRL, TypedDecAIRL, TypedDemonstrations, write_typed_model

        torch.set_num_threads(1)
        episodes = TypedEpisodes.read(dataset)
        belief = BeliefModule.load(belief_path)
        config = AIRLConfig(seed=seed) if iterations is None else AIRLConfig(seed=seed, iterations=iterations)
        model = (TypedDecAIRL if without_belief else TBDecAIRL)(config, device=device)
        write = functools.partial(write_typed_model, belief_path=belief_path)
        doc = _fit_and_write(model.name, model, TypedDemonstrations(episodes, belief), write, out, dataset,
                             checkpoint, checkpoint_every, resume, quiet)
    lba = doc["metrics"]["lba"]
    c = doc["demonstrations"]
    click.echo(f"{model.name}: {doc['iterations']} iterations, {doc['fit_time_s']:.1f}s, LBA robot "
               f"{lba['robot']['lba']:.3f} human {lba['human']['lba']:.3f} -> {out}")
    click.echo(f"trained on {c['pairs_with_successor']} joint pairs with a seen successor from {c['episodes']} "
               f"episodes; {c['occluded_pairs']} joint steps with an occluded agent left out")
    return 0


@click.command("tb-dec-airl")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("experiments"), show_default=True,
              help="Folder for tb_dec_airl.csv and tb_dec_airl.png (this run's files are refused unless --overwrite).")
@click.option("--seeds", type=int, default=3, show_default=True, help="Seeds (datasets, beliefs, initialisations).")
@click.option("--seed", type=int, default=0, show_default=True, help="First seed.")
@click.option("--iterations", type=int, default=None, help="Training iterations per fit [default: 50].")
@click.option("--episodes", type=int, default=None, help="Expert episodes per training dataset [default: 60].")
@click.option("--eval-episodes", type=int, default=1000, show_default=True, help="Episodes per evaluation.")
@click.option("--dataset", type=click.Path(path_type=Path), default=None,
              help="Train every seed on this sorting-typed dataset (e.g. `hrcdata extract --typed`'s) instead of "
                   "its own expert data; --episodes is then not used.")
@click.option("--jobs", type=int, default=None, help="Worker processes [default: the available cores].")
@click.option("--overwrite", is_flag=True, help="Replace this run's existing files in --out.")
@click.option("--quiet", is_flag=True, help="No progress on stderr.")
def experiment_tb_dec_airl(out, seeds, seed, iterations, episodes, eval_episodes, dataset, jobs, overwrite, quiet):
    """Table 8.1: onions sorted and episode reward of the expert, TB-Dec-AIRL and Dec-AIRL (no belief)."""
    from hrcdata.cli.experiment_open import run_table_experiment
    from hrcdata.irl import tb_dec_airl_experiments as X

    if dataset is not None:
        from hrcdata.irl.sorting_typed_data import TypedEpisodes

        TypedEpisodes.read(dataset)  # a dataset it cannot train on is one line before any work
    exp = X.TypedExperiment(seeds=seeds, seed=seed, eval_episodes=eval_episodes,
                            iterations=X.DEFAULT_ITERATIONS if iterations is None else iterations,
                            episodes=X.DEFAULT_EPISODES if episodes is None else episodes,
                            dataset=None if dataset is None else str(dataset))
    source = f"{exp.episodes} expert episodes each" if dataset is None else f"trained on {dataset}"
    return run_table_experiment(X, exp, out, jobs, overwrite, quiet, lambda e: (
        f"sorting-typed: {eval_episodes} episodes per policy (greedy, both agents learned), mean ± std over "
        f"the episodes of {seeds} seed(s); {e.iterations} iterations, {source}"))
