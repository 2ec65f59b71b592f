"""`hrcdata labeler train RECORDINGS... --out WEIGHTS` and `hrcdata labeler eval`:
the SA-Net-style state-action labeler (hrcdata.labelers.sorting.sanet)."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import click

from hrcdata.cli.options import (agent_cameras, build_config, knob_options, overwrite_option, quiet_option,
                                 weights_training_options)
from hrcdata.errors import BadInputError
from hrcdata.labelers.sorting.sanet import SANetConfig
from hrcdata.tasks.sorting.mdp import AGENTS


def _cameras(pairs: tuple[str, ...]) -> dict[str, str]:
    from hrcdata.rigs import default_rig

    return {**default_rig().facing(), **agent_cameras(pairs, "--camera")}


@click.group("labeler")
def labeler():
    """Train and evaluate the SA-Net-style state-action labeler."""


@labeler.command("train")
@weights_training_options("Recordings to measure on (repeatable) [default: the last of RECORDINGS].")
@click.option("--camera", "camera_pairs", multiple=True, metavar="AGENT=CAMERA",
              help="The camera facing an agent [default: robot=cam_human, human=cam_robot].")
@knob_options(SANetConfig, [f.name for f in fields(SANetConfig)])
@quiet_option
def train(recordings, out, overwrite, held_out, camera_pairs, quiet, **values):
    """Train one network per agent on RECORDINGS with /groundtruth, write WEIGHTS."""
    import torch

    from hrcdata.labelers.sorting.sanet import save_weights
    from hrcdata.labelers.sorting.sanet_training import collect_clips, estimate_step_models, train_sanet
    from hrcdata.outputs import claim_output

    config = build_config(SANetConfig, values)
    cameras = _cameras(camera_pairs)
    held_out = list(held_out) or ([recordings[-1]] if len(recordings) > 1 else [])
    training = [r for r in recordings if r not in held_out]
    if not training:
        raise BadInputError("every recording is held out: give more RECORDINGS than --held-out ones")
    torch.manual_seed(config.seed)
    with claim_output(out, kind="file", inputs=[*recordings, *held_out], overwrite=overwrite):
        models, metrics = {}, {}
        for agent in AGENTS:
            if not quiet:
                click.echo(f"{agent}: reading {len(training)} recordings through {cameras[agent]} ...", err=True)
            clips = collect_clips(training, agent, config, cameras[agent])
            test = collect_clips(held_out, agent, config, cameras[agent]) if held_out else None
            models[agent], metrics[agent] = train_sanet(clips, config, test, progress=not quiet)
        metrics["training_recordings"] = [str(r) for r in training]
        metrics["held_out_recordings"] = [str(r) for r in held_out]
        save_weights(out, models, config, metrics, cameras, estimate_step_models(training))
    for agent in AGENTS:
        acc = metrics[agent].get("held_out")
        text = ", ".join(f"{k} {v:.3f}" for k, v in acc.items()) if acc else "no held-out recording"
        click.echo(f"{agent}: held-out frame accuracy {text} ({metrics[agent]['train_seconds']:.0f} s)")
    click.echo(f"wrote {out}")
    return 0


@labeler.command("add-step-models")
@click.argument("weights", type=click.Path(path_type=Path))
@click.argument("recordings", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Weights file to write (.pt).")
@overwrite_option("an existing weights file")
def add_step_models(weights, recordings, out, overwrite):
    """Give labeler WEIGHTS trained before the grammar decoder its step models, counted
    from the /groundtruth of RECORDINGS (the ones the networks were trained on); the
    networks are copied unchanged to OUT. `labeler train` writes them itself."""
    from hrcdata.fileio import read_weights_document, write_weights_document
    from hrcdata.labelers.sorting.sanet import WEIGHTS_FORMAT
    from hrcdata.labelers.sorting.sanet_training import estimate_step_models
    from hrcdata.outputs import claim_output

    doc = read_weights_document(weights, WEIGHTS_FORMAT, "labeler weights", "hrcdata labeler train")
    with claim_output(out, kind="file", inputs=[weights, *recordings], overwrite=overwrite):
        doc["step_models"] = estimate_step_models(recordings, tuple(doc["state_dicts"]))
        write_weights_document(out, doc)
    click.echo(f"wrote {out}: step models of {', '.join(doc['step_models'])} from {len(recordings)} recordings")
    return 0


@labeler.command("eval")
@click.argument("weights", type=click.Path(path_type=Path))
@click.argument("recordings", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="One JSON document on stdout.")
def evaluate(weights, recordings, as_json):
    """Frame accuracy per head of WEIGHTS on RECORDINGS with /groundtruth."""
    import numpy as np

    from hrcdata.labelers.sorting.sanet import load_weights
    from hrcdata.labelers.sorting.sanet_training import collect_clips, evaluate as accuracy

    models, config, extra = load_weights(weights)
    out = {}
    for agent, model in models.items():
        clips = collect_clips(recordings, agent, config, extra["cameras"].get(agent))
        out[agent] = accuracy(model, clips, np.arange(len(clips.episode)), config)
    if as_json:
        click.echo(json.dumps(out, indent=2))
    else:
        for agent, acc in out.items():
            click.echo(f"{agent}: " + ", ".join(f"{k} {v:.3f}" for k, v in acc.items()))
    return 0


@labeler.command("train-typed")
@weights_training_options("Typed recordings to measure on (repeatable) [default: none].")
@click.option("--epochs", type=click.IntRange(1, 1000), default=15, show_default=True,
              help="Passes over each network's (class-balanced) training frames.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True,
              help="Seed of the networks' initialisation, sampling and augmentation.")
@quiet_option
def train_typed(recordings, out, overwrite, held_out, epochs, seed, quiet):
    """Train the typed labeler's classifiers (the human's thumbs gestures from the glove's
    crop, the robot's SpeedUp / SlowDown from its joint velocities) on typed RECORDINGS
    with /groundtruth (`record sorting --typed`), write WEIGHTS for `extract --typed
    --typed-weights`."""
    from hrcdata.labelers.sorting.typed_nets import save_typed_nets
    from hrcdata.labelers.sorting.typed_training import train_typed_nets
    from hrcdata.outputs import claim_output

    training, held = list(recordings), list(held_out)
    if {Path(p).resolve() for p in training} & {Path(p).resolve() for p in held}:
        raise BadInputError("a recording is both trained on and held out: give --held-out recordings apart")
    with claim_output(out, kind="file", inputs=[*training, *held], overwrite=overwrite):
        nets = train_typed_nets(training, held, epochs=epochs, seed=seed, progress=not quiet)
        save_typed_nets(out, nets)
    scores = nets.metrics.get("held_out")
    if scores:
        def num(v):
            return "n/a" if v is None else f"{v:.3f}"

        for what in ("gesture", "signal"):
            net, rule = scores[what], scores[f"{what}_rule"]
            click.echo(f"{what}: held-out frame accuracy {num(net['accuracy'])} (the rule's {num(rule['accuracy'])}); "
                       f"recall up {num(net['up']['recall'])} down {num(net['down']['recall'])} (the rule's "
                       f"{num(rule['up']['recall'])} / {num(rule['down']['recall'])}) on {net['frames']} frames")
    else:
        click.echo("no held-out recording: give --held-out to measure the classifiers")
    click.echo(f"wrote {out} ({nets.metrics['train_seconds']:.0f} s)")
    return 0
