"""`hrcdata detector train RECORDINGS... --out WEIGHTS`, `hrcdata detector train-blemish`
and `hrcdata detector eval`: the learned CenterNet-style detector, the classical
baseline and the blemish classifier on onion crops (hrcdata.detectors)."""

from __future__ import annotations

import json
import shlex
from dataclasses import fields
from pathlib import Path

import click

from hrcdata.cli.options import (blemish_choice, blemish_options, build_config, knob_options, overwrite_option,
                                 quiet_option, weights_training_options)
from hrcdata.config import cli_flag
from hrcdata.detectors.blemish import BlemishConfig, BlemishTrainingConfig
from hrcdata.detectors.centernet import CenterNetConfig
from hrcdata.detectors.training import TrainingConfig
from hrcdata.errors import EXIT_PARTIAL_FAILURE, HrcdataError

MODEL_KNOBS = [f.name for f in fields(CenterNetConfig)]
TRAINING_KNOBS = [f.name for f in fields(TrainingConfig)]
BLEMISH_MODEL_KNOBS = [f.name for f in fields(BlemishConfig)]
BLEMISH_TRAINING_KNOBS = [f.name for f in fields(BlemishTrainingConfig)]
# Detections down to this score go into AP (a ranking measure): perception's default
# threshold would cut the precision-recall curve short.
EVAL_SCORE_THRESHOLD = 0.05


def _command(recordings, out: Path, values: dict, verb: str = "train",
             classes=(CenterNetConfig, TrainingConfig)) -> str:
    """The command line that reproduces these weights (recordings by file name)."""
    flags = []
    for cls in classes:
        for f in fields(cls):
            value = values.get(f.name)
            if value is None:
                continue
            flag = cli_flag(f)
            flags.append(flag if value is True else f"--no-{flag[2:]}" if value is False else f"{flag} {value}")
    return shlex.join(["hrcdata", "detector", verb, *[Path(r).name for r in recordings], "--out", out.name]) \
        + ("" if not flags else " " + " ".join(flags))


@click.group("detector")
def detector():
    """Train and evaluate the object detectors (good onion, blemished onion, glove)."""


@detector.command("train")
@weights_training_options("Recordings to measure AP on after training (repeatable; not trained on).")
@knob_options(CenterNetConfig, MODEL_KNOBS)
@knob_options(TrainingConfig, TRAINING_KNOBS)
@quiet_option
def train(recordings, out, overwrite, held_out, quiet, **values):
    """Train the CenterNet-style detector on RECORDINGS with /groundtruth/cameras."""
    from dataclasses import asdict

    from hrcdata.detectors.centernet import CenterNetDetector, save_weights
    from hrcdata.detectors.evaluation import evaluate_detector, format_result
    from hrcdata.detectors.labels import labelled_frames
    from hrcdata.detectors.training import collect_frames, train_centernet
    from hrcdata.outputs import claim_output

    model_config = build_config(CenterNetConfig, {k: values[k] for k in MODEL_KNOBS})
    config = build_config(TrainingConfig, {k: values[k] for k in TRAINING_KNOBS})
    with claim_output(out, kind="file", inputs=[*recordings, *held_out], overwrite=overwrite):
        if not quiet:
            click.echo(f"reading {len(recordings)} recordings ...", err=True)
        frames = collect_frames(recordings, model_config, config)
        model, metrics = train_centernet(frames, model_config, config, progress=not quiet)
        metrics["training_recordings"] = [Path(r).name for r in recordings]
        if held_out:
            det = CenterNetDetector(model, model_config, score_threshold=EVAL_SCORE_THRESHOLD)
            result = evaluate_detector(det, (f for r in held_out for f in labelled_frames(r)))
            metrics["held_out"] = {"recordings": [Path(r).name for r in held_out], **result}
            click.echo(format_result("held-out", result))
        save_weights(out, model, model_config, asdict(config), metrics, _command(recordings, out, values))
    click.echo(f"wrote {out} ({metrics['train_seconds']:.0f} s of training on {metrics['train_frames']} frames)")
    return 0


@detector.command("train-blemish")
@click.argument("recordings", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Weights file to write (.pt).")
@overwrite_option("an existing weights file")
@click.option("--held-out", "held_out", multiple=True, type=click.Path(path_type=Path),
              help="Recordings to measure crop accuracy on after training (repeatable; not trained on).")
@knob_options(BlemishConfig, BLEMISH_MODEL_KNOBS)
@knob_options(BlemishTrainingConfig, BLEMISH_TRAINING_KNOBS)
@quiet_option
def train_blemish(recordings, out, overwrite, held_out, quiet, **values):
    """Train the blemish classifier on the onion crops of RECORDINGS with /groundtruth/cameras."""
    import dataclasses
    from dataclasses import asdict

    from hrcdata.detectors.blemish import BlemishClassifier, collect_crops, save_classifier, train_classifier
    from hrcdata.outputs import claim_output

    config = build_config(BlemishConfig, {k: values[k] for k in BLEMISH_MODEL_KNOBS})
    training = build_config(BlemishTrainingConfig, {k: values[k] for k in BLEMISH_TRAINING_KNOBS})
    with claim_output(out, kind="file", inputs=[*recordings, *held_out], overwrite=overwrite):
        if not quiet:
            click.echo(f"reading {len(recordings)} recordings ...", err=True)
        data = collect_crops(recordings, config, training)
        model, metrics = train_classifier(data, config, training, progress=not quiet)
        metrics["training_recordings"] = [Path(r).name for r in recordings]
        if held_out:
            # Measured on the frames as recorded, without the training's JPEG copies.
            as_recorded = dataclasses.replace(training, jpeg_copies=0)
            result = BlemishClassifier(model, config).accuracy(collect_crops(held_out, config, as_recorded))
            metrics["held_out"] = {"recordings": [Path(r).name for r in held_out], **result}
            click.echo(f"held-out crops: {result['crops']}, accuracy {result['accuracy']:.3f}, recall blemished "
                       f"{result['recall_blemished']}, good {result['recall_good']}")
        save_classifier(out, model, config, asdict(training), metrics,
                        _command(recordings, out, values, "train-blemish", (BlemishConfig, BlemishTrainingConfig)))
    click.echo(f"wrote {out} ({metrics['train_seconds']:.0f} s of training on {metrics['train_crops']} crops, "
               f"{metrics['blemished_crops']} blemished)")
    return 0


@detector.command("eval")
@click.argument("recordings", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--weights", type=click.Path(path_type=Path), default=None,
              help="CenterNet weights [default: the ones shipped with hrcdata].")
@click.option("--classical", is_flag=True, help="Evaluate the classical colour + depth detector instead.")
@click.option("--every", type=click.IntRange(1), default=1, show_default=True,
              help="Evaluate every n-th synchronised frame.")
@click.option("--json", "as_json", is_flag=True, help="One JSON document on stdout.")
@blemish_options
@quiet_option
def evaluate(recordings, weights, classical, every, as_json, blemish_weights, no_blemish, quiet):
    """AP@0.5 per class, mAP, blemish accuracy and onion confusion on RECORDINGS with /groundtruth."""
    from hrcdata.detectors.evaluation import DetectionTally, format_result, tally_detections
    from hrcdata.detectors.labels import labelled_frames
    from hrcdata.detectors.loading import load_detector

    if classical and weights is not None:
        raise click.UsageError("--weights and --classical exclude each other")
    blemish = blemish_choice(no_blemish, blemish_weights)
    det = load_detector("classical", None, blemish) if classical else \
        load_detector("centernet", weights, blemish, score_threshold=EVAL_SCORE_THRESHOLD)
    tally, failed = DetectionTally(), []
    for path in recordings:
        try:
            tally_detections(det, labelled_frames(path, every=every), tally)
        except HrcdataError as err:
            click.echo(f"hrcdata: error: {err}", err=True)
            failed.append(str(path))
        else:
            if not quiet:
                click.echo(f"{path}: {len(tally.images)} frames so far", err=True)
    if not tally.images:
        click.echo("hrcdata: error: no recording could be evaluated", err=True)
        return 2
    result = {"detector": det.name, "recordings": [str(r) for r in recordings if str(r) not in failed],
              "failed": failed, **tally.result()}
    click.echo(json.dumps(result, indent=2) if as_json else format_result(det.name, result))
    return EXIT_PARTIAL_FAILURE if failed else 0
