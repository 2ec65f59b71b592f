"""Labelling accuracy, occlusion, throughput and IRL on extracted datasets (issue 7's figures).

    .venv/bin/python tools/bench_extract.py RECORDINGS... [--perception detector|oracle]
        [--labeler-weights W] [--detector classical|centernet] [--blemish shipped|W] [--jobs 2] [--train-irl]
        [--labelers sanet,rules]

On held-out recordings with ground truth, for each labeler (the SA-Net-style one and
the rule-based one, in the same run):
- step accuracy per state factor and for the action, on the steps not marked occluded
  (a step's label against the ground truth of its middle frame: decision state and
  action), and the occluded share;
- extraction throughput in frames per second with `--jobs` workers, as a ratio to
  recording the same frames (the recordings' manifest gives nothing about time, so
  the reference is measured here: `hrcdata record sorting` of an episode of the same
  size and rate, in the same run);
- with --train-irl, MMAP-BIRL on the human's extracted trajectories (with the
  observation model estimated from them) against the same learner on the
  ground-truth trajectories of the same episodes (the same step rule applied to the
  true frame labels): ILE of both.
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hrcdata.extraction import Pipeline, PipelineOptions, extract_batch, groundtruth_episode, step_accuracy, to_dataset


def record_reference_fps(width: int, height: int, fps: float, seconds: float) -> float:
    """Frames per second of recording one episode of this size here, now."""
    from hrcdata.recording.batch import record_episodes
    from hrcdata.sim.cells import CellFactory
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        record_episodes(Path(tmp) / "r", episodes=1, seconds=seconds, seed=12345, jobs=1, progress=False,
                        cell_factory=CellFactory("sorting", SortingCellConfig(width=width, height=height, fps=fps)))
        return round(seconds * fps) / (time.perf_counter() - t0)


def irl_ile(episodes, agent: str = "human") -> dict:
    from hrcdata.datasets.observation_models import estimate_dataset_models
    from hrcdata.irl.metrics import evaluate
    from hrcdata.irl.mmap_birl import MMAPBIRL

    extracted, _ = estimate_dataset_models(to_dataset(episodes, {}))
    truth = to_dataset([groundtruth_episode(e.path) for e in episodes], {})
    out = {}
    for name, ds in (("extracted", extracted), ("ground_truth", truth)):
        model = MMAPBIRL(seed=0).fit(ds, agent=agent)
        m = evaluate(model.mdp_, model.weights_, policy=model.policy_)
        out[name] = {"ile": m["ile"], "lba": m["lba"], "weights": [round(float(w), 3) for w in model.weights_]}
    return out


def model_against_held_out(episodes) -> dict:
    """The observation model estimated on the first half of the episodes against the
    error rates the pipeline really makes on the second half: per agent and factor, the
    rate the model predicts for the held-out steps' true (s, a), and the measured one."""
    from hrcdata.datasets.observation_models import estimate_dataset_models, factor_values

    half = max(1, len(episodes) // 2)
    fitted, _ = estimate_dataset_models(to_dataset(episodes[:half], {}))
    held = to_dataset(episodes[half:], {})
    meta, out = held.meta, {}
    sizes, A = meta.factor_sizes, meta.n_actions
    for agent in meta.agents:
        rows = held.steps[(held.steps["agent"] == agent) & (held.steps["obs_state"] >= 0)
                          & held.steps["gt_state"].notna()]
        if rows.empty:
            continue
        s, a = rows["gt_state"].to_numpy(np.int64), rows["gt_action"].to_numpy(np.int64)
        o_s, o_a = rows["obs_state"].to_numpy(np.int64), rows["obs_action"].to_numpy(np.int64)
        P = fitted.observation_model_for(agent)[s * A + a]          # [n, S·A] predicted P(o | s, a)
        seen_states = np.arange(P.shape[1]) // A
        seen_actions = np.arange(P.shape[1]) % A
        entry = {"steps": int(len(rows))}
        for name, true_v, obs_v, seen_v in zip([f.name for f in meta.state_factors], factor_values(s, sizes),
                                               factor_values(o_s, sizes), factor_values(seen_states, sizes)):
            predicted = float(np.mean((P * (seen_v[None, :] != true_v[:, None])).sum(axis=1)))
            entry[name] = {"predicted": round(predicted, 3), "measured": round(float(np.mean(true_v != obs_v)), 3)}
        predicted = float(np.mean((P * (seen_actions[None, :] != a[:, None])).sum(axis=1)))
        entry["action"] = {"predicted": round(predicted, 3), "measured": round(float(np.mean(a != o_a)), 3)}
        out[agent] = entry
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+", type=Path)
    parser.add_argument("--perception", choices=("detector", "oracle"), default="detector")
    parser.add_argument("--labeler-weights", default=None)
    parser.add_argument("--detector", choices=("classical", "centernet"), default="classical")
    parser.add_argument("--blemish", default=None,
                        help="the blemish classifier on the detector's onions: 'shipped' (the default), 'none' or "
                             "a weights file")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--train-irl", action="store_true")
    parser.add_argument("--labelers", default="sanet,rules", help="labelers to run, comma-separated")
    args = parser.parse_args(argv)
    options = PipelineOptions(detector=args.detector if args.perception == "detector" else None,
                              labeler_weights=args.labeler_weights,
                              blemish={"shipped": True, "none": False}.get(args.blemish, args.blemish)
                              if args.blemish else True)
    result = {"benchmark": "extract", "perception": args.perception, "recordings": len(args.recordings),
              "detector": args.detector if args.perception == "detector" else None, "blemish": args.blemish}
    frames = 0
    labelers = [name.strip() for name in args.labelers.split(",") if name.strip()]
    for labeler in labelers:
        t0 = time.perf_counter()
        batch = extract_batch(args.recordings, Pipeline(perception=args.perception, labeler=labeler, options=options),
                              jobs=args.jobs)
        seconds = time.perf_counter() - t0
        if batch.failures:
            print(f"failed: {batch.failures}", file=sys.stderr)
        frames = sum(e.frames for e in batch.episodes)
        result[labeler] = {"accuracy": step_accuracy(batch.episodes), "seconds": round(seconds, 1),
                           "frames_per_second": round(frames / seconds, 2)}
        if args.train_irl and labeler == "sanet":
            result["irl"] = irl_ile(batch.episodes)
        if len(batch.episodes) > 1:
            result[labeler]["observation_model_held_out"] = model_against_held_out(batch.episodes)
    from hrcdata.recording import Recording
    with Recording(args.recordings[0]) as rec:
        k = rec.intrinsics[rec.camera_names[0]]
        period = rec.frame_period_ns or 10**8
    fps = 1e9 / period
    reference = record_reference_fps(k.width, k.height, fps, seconds=10.0)
    result["record_frames_per_second"] = round(reference, 2)
    for labeler in labelers:
        result[labeler]["ratio_to_recording"] = round(result[labeler]["frames_per_second"] / reference, 2)
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
