"""Dataset verbs: `hrcdata info DATASET`, `hrcdata obs-model DATASET`,
`hrcdata degrade DATASET --out DATASET2`."""

from __future__ import annotations

import json
from pathlib import Path

import click

from hrcdata.cli.options import overwrite_option
from hrcdata.errors import BadInputError


def _read(path: Path):
    from hrcdata.datasets.trajectories import TrajectoryDataset
    return TrajectoryDataset.read(path)


@click.command("info")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="One JSON document on stdout, for scripts.")
def info(dataset, as_json):
    """Counts, occlusion and noise per agent, the observation model and provenance of a DATASET."""
    from hrcdata.datasets.info import describe_dataset, format_description

    doc = describe_dataset(_read(dataset))
    click.echo(json.dumps(doc, indent=2) if as_json else format_description(doc, str(dataset)))
    return 0


@click.command("obs-model")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--agent", "agents", multiple=True, help="Estimate for this agent only (repeatable) [default: each].")
@click.option("--alpha", type=float, default=None,
              help="Weight of the factored prior per row [default: chosen from the data].")
@click.option("--from", "source", type=click.Path(path_type=Path), default=None, metavar="OTHER_DATASET",
              help="Carry the model over from OTHER_DATASET (same domain and agents): estimated from its ground "
                   "truth, or its stored model where it has none; DATASET then needs no ground truth.")
def obs_model(dataset, agents, alpha, source):
    """Estimate P(o | s, a) from the DATASET's steps with ground truth and store it there.

    Counts per (s, a) smoothed towards a factored model (each state factor and the
    action seen independently, Laplace-smoothed) where data is thin. Writes the
    model(s) into the dataset (atomically) and a confusion heatmap per agent,
    DATASET/observation_model[_<agent>].png, and prints the noise per factor.

    A real rig's dataset has no ground truth: `--from OTHER_DATASET` takes each agent's
    model from another dataset of the same rig and task (its simulated cell, or a few
    hand-labelled episodes), and the provenance records where it came from.
    """
    from hrcdata.datasets.observation_models import (carry_over_models, confusion_plot_path,
                                                     estimate_dataset_models, plot_confusions)
    from hrcdata.outputs import output_lock

    ds = _read(dataset)
    if source is None:
        updated, estimates = estimate_dataset_models(ds, agents, alpha=alpha, where=str(dataset))
        origin = {agent: f"from {est.steps} steps" for agent, est in estimates.items()}
    else:
        updated, carried = carry_over_models(ds, _read(source), source, agents, alpha=alpha, where=str(dataset))
        estimates = {agent: c.estimate for agent, c in carried.items()}
        origin = {agent: f"carried over from {source}, " + (f"estimated there from {est.steps} steps" if est else
                                                           "its stored model") for agent, est in estimates.items()}
    value_names = {f.name: f.values for f in ds.meta.state_factors} | {"action": ds.meta.action_names}
    plots = {}
    with output_lock(dataset):
        updated.write(dataset)
        for agent, est in estimates.items():
            png = confusion_plot_path(dataset, agent, single=len(ds.meta.agents) == 1)
            if est is None:  # a stored model has no confusions of its own to draw; an older plot would mislead
                png.unlink(missing_ok=True)
                continue
            plot_confusions(est, value_names, png, title=f"{dataset.name} {agent}: P(seen | true) {origin[agent]}")
            plots[agent] = png
    for agent, est in estimates.items():
        if est is None:
            click.echo(f"{agent}: {origin[agent]}")
            continue
        noise = ", ".join(f"{k} {v:.1%}" for k, v in est.error_rates.items())
        click.echo(f"{agent}: {origin[agent]} with ground truth; seen wrong: {noise}; {est.rows_from_data} of "
                   f"{len(est.alpha)} (s, a) rows follow their own counts -> {plots[agent]}")
    return 0


@click.command("degrade")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="The degraded dataset to write.")
@overwrite_option("an existing --out dataset")
@click.option("--occlusion", type=float, default=0.0, show_default=True, help="Share of steps to hide, in [0, 1).")
@click.option("--occlusion-mode", type=click.Choice(["random", "block"]), default="random", show_default=True,
              help="Random steps, or one contiguous block per episode.")
@click.option("--noise", type=float, default=None,
              help="Observation noise through the domain's noise model at this level (e.g. 0.3).")
@click.option("--model", "model", default=None, metavar="estimated|FILE.npy",
              help="Noise through the dataset's stored (estimated) model, or an [S·A, S·A] .npy.")
@click.option("--from", "source", type=click.Choice(["auto", "gt", "obs"]), default="auto", show_default=True,
              help="Degrade the ground truth or the observations (auto: the ground truth where every step has it).")
@click.option("--seed", type=int, default=0, show_default=True)
def degrade(dataset, out, overwrite, occlusion, occlusion_mode, noise, model, source, seed):
    """Write a copy of DATASET with more occlusion and noise, for controlled experiments."""
    from hrcdata.datasets.degrade import degrade_dataset
    from hrcdata.outputs import claim_output

    if not 0.0 <= occlusion < 1.0:
        raise BadInputError(f"--occlusion must be in [0, 1), got {occlusion}")
    if noise is not None and model is not None:
        raise BadInputError("--noise and --model both set the noise: pass one of them")
    if noise is not None and not 0.0 <= noise <= 1.0:
        raise BadInputError(f"--noise must be in [0, 1], got {noise}")
    with claim_output(out, kind="dir", inputs=[dataset], overwrite=overwrite):
        ds = _read(dataset)
        noise_model = None
        if noise is not None and noise > 0:
            from hrcdata.irl.domains import get_domain
            noise_model = get_domain(ds.meta.domain, ds.meta.mdp_path).observation_model(noise)
        elif model == "estimated":
            if ds.observation_models is None:
                raise BadInputError(f"{dataset} has no observation model; run `hrcdata obs-model {dataset}` first")
            noise_model = dict(ds.observation_models)
        elif model is not None:
            from hrcdata.datasets.observation_models import read_model_file
            noise_model = read_model_file(model, ds.meta.n_states, ds.meta.n_actions)
        record = {"from_dataset": str(dataset), "noise_level": noise, "noise_model": model}
        new = degrade_dataset(ds, occlusion=occlusion, occlusion_mode=occlusion_mode, noise_model=noise_model,
                              source=source, seed=seed, provenance=record)
        new.write(out)
    counts = new.counts()
    click.echo(f"wrote {out}: {counts['steps']} steps, {counts['occluded_steps']} occluded "
               f"({counts['occluded_steps'] / counts['steps']:.1%}); next: `hrcdata info {out}`")
    return 0
