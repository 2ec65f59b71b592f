"""The SA-Net labeler's two decoders on the same perception and posteriors: step accuracy.

    .venv/bin/python tools/bench_decoder.py RECORDINGS... [--labeler-weights W] [--cache DIR]
        [--grid] [--detector classical]

Per recording, perception (the detector, tracking, localisation) and the network's
posteriors run once (cached in --cache by content hash, so a grid over the decoder's
settings costs seconds); then the frames decoder (per-frame argmax, cut where the
labels change) and the grammar decoder (`labelers.sorting.decoding`, its defaults, or with
--grid every combination of emission_scale x prior_power x verdict_accuracy x min_share) label
the same frames, and `steps_of_labels` + `step_accuracy` score each against the
ground truth, as `hrcdata extract` and tools/bench_extract.py do. Prints one JSON line
per setting.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import pickle
import sys
from pathlib import Path

from hrcdata.extraction.episodes import (ExtractConfig, _truth_by_stamp, decision_recall, groundtruth_episode, sha256_file,
                                      step_accuracy, steps_of_labels)
from hrcdata.labelers.sorting.decoding import DecoderConfig
from hrcdata.labelers.sorting.sanet_labeler import SANetLabeler
from hrcdata.rigs import resolve_rig


def cached_inputs(path: Path, labeler: SANetLabeler, perception, cache: Path):
    """(sha, perception pass, posteriors, truth) of a recording: the perception pass
    (`DetectorPerception.perceive`) is cached, not its scene frames, so settings of the
    scene (`--verdict`) are tried without perceiving again."""
    from hrcdata.recording import Recording

    sha = sha256_file(path)
    file = cache / f"{sha[:16]}_perceived_{perception.name.replace(':', '-')}_{labeler.weights.stem}.pkl"
    if file.exists():
        return pickle.loads(file.read_bytes())
    with Recording(path) as rec:
        perceived = perception.perceive(rec, resolve_rig(rec).spec)
        truth = _truth_by_stamp(rec)
    probs = {agent: labeler.predict(path, agent, perceived.synced_stamps) for agent in labeler.models}
    value = (sha, perceived, probs, truth)
    cache.mkdir(parents=True, exist_ok=True)
    file.write_bytes(pickle.dumps(value))
    return value


def _rig(path: Path, verdict: str):
    """The recording's rig; with `verdict` "facing", each agent's verdict from its facing camera."""
    from hrcdata.recording import Recording

    with Recording(path) as rec:
        rig = resolve_rig(rec).spec
    return rig.with_cameras(verdict=rig.facing()) if verdict == "facing" else rig


def _gripping(perception, path: Path, perceived, rig):
    """The robot's gripper per synchronised frame (read from the recording: the cached
    perception pass does not hold it)."""
    from hrcdata.recording import Recording

    with Recording(path) as rec:
        return perception.gripping(rec, perceived, rig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+", type=Path)
    parser.add_argument("--labeler-weights", default=None)
    parser.add_argument("--detector", default="classical")
    parser.add_argument("--cache", type=Path, default=Path(".bench_decoder_cache"))
    parser.add_argument("--grid", action="store_true")
    parser.add_argument("--scales", default="0.1,0.2,0.3,0.5,1.0", help="emission_scale values of the grid")
    parser.add_argument("--powers", default="0.0,0.5,1.0", help="prior_power values of the grid")
    parser.add_argument("--verdicts", default="0.7,0.8,0.9", help="verdict_accuracy values of the grid")
    parser.add_argument("--min-shares", default="0.0", help="min_share values of the grid")
    parser.add_argument("--verdict", choices=("own", "facing"), default="own",
                        help="which camera judges an agent's blemish verdicts: the one on its own side "
                             "(`verdict_cameras`, the default) or the one facing it")
    args = parser.parse_args(argv)

    from hrcdata.labelers.tracked_scene import make_perception

    labeler = SANetLabeler(args.labeler_weights)
    perception = make_perception(detector=args.detector)  # perceives every camera either view needs
    cached = [cached_inputs(p, labeler, perception, args.cache) for p in args.recordings]
    rigs = [_rig(p, args.verdict) for p in args.recordings]
    inputs = [(sha, perception.scene_of(p, perceived, rig, _gripping(perception, p, perceived, rig)), probs, truth, rig)
              for p, rig, (sha, perceived, probs, truth) in zip(args.recordings, rigs, cached)]
    settings = [("frames", None), ("grammar", DecoderConfig())]
    if args.grid:
        settings += [("grammar", DecoderConfig(emission_scale=e, prior_power=p, verdict_accuracy=v, min_share=ms))
                     for e, p, v, ms in itertools.product(*(map(float, x.split(",")) for x in
                                                            (args.scales, args.powers, args.verdicts, args.min_shares)))]
    config = ExtractConfig()
    truth_steps = [groundtruth_episode(p, config) for p in args.recordings]
    for decoder, decoder_config in settings:
        labeler.decoder = decoder
        if decoder_config is not None:
            labeler.decoder_config = decoder_config
        episodes = [steps_of_labels(path, sha, [f.stamp_ns for f in scene], labeler.label_posteriors(scene, probs, rig),
                                    truth, config)
                    for path, (sha, scene, probs, truth, rig) in zip(args.recordings, inputs)]
        print(json.dumps({"decoder": decoder,
                          "settings": dataclasses.asdict(decoder_config) if decoder_config else None,
                          "accuracy": step_accuracy(episodes), "recall": decision_recall(episodes, truth_steps)}),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
