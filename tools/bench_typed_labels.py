"""Benchmark: `hrcdata extract --typed` on typed sorting recordings (issue 32 s. 3): the
human's gesture labels (from the glove in cam_robot) and the robot's mode labels (from
its /joint_states speeds) against the ground truth.

    nice .venv/bin/hrcdata record sorting --typed --episodes 4 --seconds 90 --seed 9920 \\
        --width 320 --height 240 --passerby-stop 0 --cameras cam_robot,cam_human --jobs 2 \\
        --out /tmp/typed/bench3
    nice .venv/bin/python tools/bench_typed_labels.py /tmp/typed/bench3 --jobs 2 [--typed-labeler rules]

Each recording goes through the pipeline `hrcdata extract --typed` runs
(`hrcdata.extraction.Pipeline(typed=True)`, its default labeler); nothing of /groundtruth
reaches a label. Scores (`hrcdata.extraction.typed.typed_accuracy`): per agent, on the
extracted steps (truth of the middle frame) and on the truth's own steps (the extracted
step holding each true step's middle frame): the type (the robot's mode, the human's
fatigue) and the gesture / signal (or none), the recall of the true signals and the
precision of the labelled ones. The reference measured on the same steps: the majority
labels (always collaborative / unfatigued, never a signal), what a labeler that reads
nothing gets. Beside them, the sorting labels of the same steps by each agent's true type
(`sorting_errors_by_type`: the base state, its factors and the action seen wrong).
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def majority(episodes, truths) -> dict:
    """`typed_accuracy` of labels that say the first type and no signal everywhere."""
    from hrcdata.extraction.typed import typed_accuracy

    blank = []
    for ep in episodes:
        cols = {agent: {**c, "type_index": np.where(c["type_index"] >= 0, 0, -1),
                        "gesture_action": np.where(c["gesture_action"] >= 0, 0, -1)} for agent, c in ep.columns.items()}
        blank.append(type(ep)(ep.path, ep.sha256, ep.frames, cols, ep.has_groundtruth, ep.rig, ep.task, ep.note))
    return typed_accuracy(blank, truths)


def sorting_errors_by_type(episodes) -> dict:
    """Per agent and true type (of the decision state at each extracted step's middle
    frame): steps, and the share whose sorting state (the base state: onion, eef,
    prediction, interaction) and whose action are seen wrong, and of each base factor."""
    from hrcdata.extraction.typed import domain
    from hrcdata.labelers.sorting.task import mdp

    out = {}
    for agent in domain.AGENTS:
        cols = {c: np.concatenate([e.columns[agent][c] for e in episodes])
                for c in ("obs_state", "gt_state", "obs_action", "gt_action")}
        ok = (cols["obs_state"] >= 0) & (cols["gt_state"] >= 0)
        gb, gt_type, _ = domain.decode(cols["gt_state"][ok])
        ob, _, _ = domain.decode(cols["obs_state"][ok])
        for t, name in enumerate(domain.TYPES[agent]):
            m = gt_type == t
            if not m.any():
                continue
            pairs = [(mdp.decode_state(int(g)), mdp.decode_state(int(o))) for g, o in zip(gb[m], ob[m])]
            out[f"{agent}/{name}"] = {
                "steps": int(m.sum()), "state_wrong": round(float(np.mean(gb[m] != ob[m])), 4),
                "action_wrong": round(float(np.mean(cols["gt_action"][ok][m] != cols["obs_action"][ok][m])), 4),
                **{f"{f}_wrong": round(float(np.mean([getattr(g, f) != getattr(o, f) for g, o in pairs])), 4)
                   for f in ("onion", "eef", "prediction", "interaction")}}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recordings", nargs="+", type=Path, help="typed recordings or folders of them")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--labeler", default=None, help="the sorting labeler [default: extract's]")
    parser.add_argument("--typed-labeler", default="nets", choices=["nets", "rules"],
                        help="the gestures' and signals' frame classes: the learned classifiers or the rules")
    parser.add_argument("--typed-weights", default=None, help="the typed labeler's weights [default: the shipped]")
    args = parser.parse_args(argv)

    from hrcdata.cli.extract import recordings_in
    from hrcdata.extraction import ExtractConfig, Pipeline, extract_batch
    from hrcdata.extraction.episodes import _truth_by_stamp
    from hrcdata.extraction.typed import check_typed, typed_accuracy
    from hrcdata.recording import Recording

    paths = recordings_in(args.recordings)
    check_typed(paths)
    config = ExtractConfig(**({"labeler": args.labeler} if args.labeler else {}))
    t0 = time.perf_counter()
    from hrcdata.extraction import PipelineOptions
    pipeline = Pipeline(labeler=config.labeler, config=config, typed=True, typed_labeler=args.typed_labeler,
                        options=PipelineOptions(typed_weights=args.typed_weights))
    batch = extract_batch(paths, pipeline, jobs=args.jobs)
    wall = time.perf_counter() - t0
    if batch.failures:
        for path, error in batch.failures:
            print(f"bench_typed_labels: {path}: {error}", file=sys.stderr)
        return 1
    truths = []
    for ep in batch.episodes:
        with Recording(ep.path) as recording:
            truths.append(_truth_by_stamp(recording))
    rounded = lambda d: {a: {k: round(v, 4) if isinstance(v, float) else v for k, v in e.items()}  # noqa: E731
                         for a, e in d.items()}
    print(json.dumps({"bench": "typed_labels", "recordings": [str(p) for p in paths], "labeler": config.labeler,
                      "typed_labeler": args.typed_labeler, "typed_weights": args.typed_weights,
                      "frames": int(sum(e.frames for e in batch.episodes)),
                      "labels": rounded(typed_accuracy(batch.episodes, truths)),
                      "reference_majority": rounded(majority(batch.episodes, truths)),
                      "sorting_errors_by_type": sorting_errors_by_type(batch.episodes),
                      "extract_wall_s": round(wall, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
