"""Recordings -> a `sorting-team` trajectory dataset (`hrcdata extract`).

Per recording (one episode):
1. perception turns the camera frames (and /tf for the robot's own hand) into
   `SceneFrame`s: where each agent's hand is and which onions the camera facing it
   sees, in the world frame, each with the agent's verdict on it from the camera on
   the agent's own side (`hrcdata.labelers.scene`, `labelers.perception.verdict_cameras`);
2. a labeler labels each frame with each agent's local state (the flat index of
   `hrcdata.tasks.sorting`) and action: the rule-based labeler from the scene
   (`labelers.rules`), or the SA-Net-style network from the facing camera's frames
   with the prediction and interaction from the scene (`labelers.sanet`), its frame
   posteriors decoded into decisions under the task's grammar (`labelers.decoding`,
   `--decoder grammar`, the default: each frame carries the decision it belongs to)
   or taken frame by frame (`--decoder frames`); a frame labelled with less than
   `min_confidence` counts as unseen;
3. `labelers.steps.collapse` turns the frame labels into one step per decision (the
   rule is documented there), unseen stretches into occluded steps (-1);
4. where the recording has /groundtruth, each step gets the ground truth of its middle
   frame: the decision state and the action being executed (`gt_state`, `gt_action`).
   Ground truth is read for that only: it never shapes a label.

Rows: one per (episode, t, agent) for `robot` and `human`, each agent's t counting its
own decisions; `stamp_ns` is the stamp of the step's middle frame in its recording.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from hrcdata.config import Range, check_knobs, knob
from hrcdata.errors import BadInputError
from hrcdata.labelers.scene import SceneFrame
from hrcdata.labelers.steps import UNKNOWN, FrameLabel, collapse
from hrcdata.rigs.resolve import RigChoice, resolve_rig
from hrcdata.tasks.sorting.mdp import AGENTS

LABELERS = ("rules", "sanet")
# How the agents' rows line up: each agent's t counts its own decisions (the cell's
# agents decide asynchronously); learners that need joint pairs join them by stamp_ns.
STEP_ALIGNMENT = "per-agent"


@dataclass(frozen=True)
class ExtractConfig:
    """How frames become steps (their defaults are the only ones)."""

    labeler: str = knob("sanet", "which labeler labels the frames (sanet keeps the human's steps where the rules, "
                               "from short-lived glove tracks, lose them; BENCHMARKS.md)", choices=LABELERS)
    decoder: str = knob("grammar", "how the SA-Net labeler's frame posteriors become decisions: grammar (Viterbi "
                                   "under the task's grammar, labelers.decoding) or frames (per-frame argmax, cut "
                                   "where the labels change)", choices=("grammar", "frames"))
    min_frames: int = knob(2, "a label must last this many frames to be a decision", Range(1, 100, integer=True))
    state_frames: int = knob(3, "frames at a step's start its decision state is read from", Range(1, 100, integer=True))
    min_confidence: float = knob(0.5, "frames labelled with less confidence count as unseen", Range(0.0, 1.0))

    def __post_init__(self):
        check_knobs(self)


class Perception(Protocol):
    """Turns a recording into scene frames (one per synchronised frame), read with its rig."""

    name: str

    def scene_frames(self, recording, rig) -> list[SceneFrame]: ...


class Labeler(Protocol):
    name: str

    def label(self, recording, scene: list[SceneFrame], rig) -> dict[str, list[FrameLabel]]: ...


class RuleLabeler:
    name = "rules"

    def label(self, recording, scene, rig=None):
        from hrcdata.labelers.rules import label_frames
        return label_frames(scene)


@dataclass
class EpisodeSteps:
    """One recording's steps per agent, as dataset columns."""

    path: str
    sha256: str
    frames: int
    columns: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # agent -> column -> values
    has_groundtruth: bool = False
    rig: dict = field(default_factory=dict)       # which rig it was read with (`ResolvedRig.provenance`)
    note: str | None = None                       # e.g. that the task's default rig was used


def save_episode(path: Path, episode: EpisodeSteps) -> None:
    """An episode's steps as .npz (arrays and a JSON header): data only, no pickles."""
    import json

    from hrcdata.fileio import atomic_output_file

    arrays = {f"{agent}/{col}": v for agent, cols in episode.columns.items() for col, v in cols.items()}
    header = json.dumps({"path": episode.path, "sha256": episode.sha256, "frames": episode.frames,
                         "has_groundtruth": episode.has_groundtruth, "rig": episode.rig, "note": episode.note})
    with atomic_output_file(path, "wb") as f:
        np.savez(f, header=np.array(header), **arrays)


def load_episode(path: Path) -> EpisodeSteps:
    import json

    with np.load(path, allow_pickle=False) as npz:
        header = json.loads(str(npz["header"]))
        columns: dict = {}
        for name in npz.files:
            if "/" in name:
                agent, col = name.split("/", 1)
                columns.setdefault(agent, {})[col] = npz[name]
    return EpisodeSteps(header["path"], header["sha256"], header["frames"], columns, header["has_groundtruth"],
                        header.get("rig", {}), header.get("note"))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    target = Path(path)
    files = sorted(p for p in target.rglob("*") if p.is_file()) if target.is_dir() else [target]
    for f in files:
        with open(f, "rb") as stream:
            for block in iter(lambda: stream.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def _truth_by_stamp(recording) -> dict[int, dict]:
    if "agents" not in recording.groundtruth_keys():
        return {}
    return {m.stamp_ns: m.data for m in recording.groundtruth(["agents"])}


def extract_episode(path, perception: Perception, labeler: Labeler, config: ExtractConfig = ExtractConfig(),
                    sha256: str | None = None, rig: RigChoice = RigChoice()) -> EpisodeSteps:
    """Steps of one recording (module docstring), read with the rig `rig` picks
    (`hrcdata.rigs.resolve_rig`: a --rig file, the recording's own, the task's default)."""
    from hrcdata.recording import Recording

    with Recording(path) as recording:
        resolved = resolve_rig(recording, rig)
        scene = perception.scene_frames(recording, resolved.spec)
        if not scene:
            raise BadInputError(f"{path}: no synchronised frames to extract (an empty episode)")
        labels = labeler.label(recording, scene, resolved.spec)
        truth = _truth_by_stamp(recording)
    out = steps_of_labels(path, sha256 or sha256_file(Path(path)), [f.stamp_ns for f in scene], labels, truth,
                          config)
    out.rig, out.note = resolved.provenance(), resolved.note
    return out


def steps_of_labels(path, sha256: str, stamps: list[int], labels: dict[str, list[FrameLabel]], truth: dict,
                    config: ExtractConfig = ExtractConfig()) -> EpisodeSteps:
    """One recording's frame labels -> its steps per agent (steps 3 and 4 of the module
    docstring); `truth`: /groundtruth/agents by stamp ({} without)."""
    out = EpisodeSteps(str(path), sha256, len(stamps), has_groundtruth=bool(truth))
    for agent in AGENTS:
        frame_labels = [l if l.confidence >= config.min_confidence else FrameLabel(l.stamp_ns, UNKNOWN, UNKNOWN, 0.0)
                        for l in labels[agent]]
        steps = collapse(frame_labels, config.min_frames, config.state_frames)
        gt_state, gt_action = [], []
        for step in steps:
            t = truth.get(stamps[(step.first + step.last) // 2], {}).get(agent)
            gt_state.append(t["state_index"] if t else UNKNOWN)
            gt_action.append(t["action_index"] if t else UNKNOWN)
        out.columns[agent] = {
            "obs_state": np.array([s.state for s in steps], np.int64),
            "obs_action": np.array([s.action for s in steps], np.int64),
            "gt_state": np.array(gt_state, np.int64), "gt_action": np.array(gt_action, np.int64),
            "stamp_ns": np.array([s.stamp_ns for s in steps], np.int64),
            "confidence": np.array([s.confidence for s in steps], np.float64),
            **_spans(steps, stamps),
        }
    return out


def _spans(steps, stamps) -> dict[str, np.ndarray]:
    """The stamps of each step's first and last frame (kept with the episode's steps for
    evaluation; the dataset itself has the middle frame's)."""
    return {"first_ns": np.array([stamps[s.first] for s in steps], np.int64),
            "last_ns": np.array([stamps[s.last] for s in steps], np.int64)}


def groundtruth_episode(path, config: ExtractConfig = ExtractConfig()) -> EpisodeSteps:
    """The same episode's ground-truth trajectories, through the same step rule: each
    frame labelled with its true observed state and action (what a perfect labeler
    would give), then collapsed. The reference an extracted dataset is compared with."""
    from hrcdata.recording import Recording

    with Recording(path) as recording:
        truth = _truth_by_stamp(recording)
    if not truth:
        raise BadInputError(f"{path}: no /groundtruth/agents to build ground-truth trajectories from")
    stamps = sorted(truth)
    out = EpisodeSteps(str(path), sha256_file(Path(path)), len(stamps), has_groundtruth=True)
    for agent in AGENTS:
        labels = [FrameLabel(s, truth[s][agent]["observed_state_index"], truth[s][agent]["action_index"]) for s in stamps]
        steps = collapse(labels, config.min_frames, config.state_frames)
        middle = [truth[stamps[(s.first + s.last) // 2]][agent] for s in steps]
        out.columns[agent] = {
            "obs_state": np.array([m["state_index"] for m in middle], np.int64),
            "obs_action": np.array([m["action_index"] for m in middle], np.int64),
            "gt_state": np.array([m["state_index"] for m in middle], np.int64),
            "gt_action": np.array([m["action_index"] for m in middle], np.int64),
            "stamp_ns": np.array([s.stamp_ns for s in steps], np.int64),
            "confidence": np.ones(len(steps)),
            **_spans(steps, stamps),
        }
    return out


def step_accuracy(episodes: list[EpisodeSteps]) -> dict:
    """Per agent: steps, occluded share, and on the steps not occluded (with ground truth)
    the share whose label matches the truth of its middle frame, per state factor, for
    the whole state and for the action."""
    from hrcdata.tasks.sorting.mdp import STATE_FACTORS, decode_state

    out = {}
    for agent in AGENTS:
        obs_s = np.concatenate([e.columns[agent]["obs_state"] for e in episodes])
        obs_a = np.concatenate([e.columns[agent]["obs_action"] for e in episodes])
        gt_s = np.concatenate([e.columns[agent]["gt_state"] for e in episodes])
        gt_a = np.concatenate([e.columns[agent]["gt_action"] for e in episodes])
        seen = (obs_s >= 0) & (gt_s >= 0)
        entry = {"steps": int(len(obs_s)), "occluded_share": float(np.mean(obs_s < 0)) if len(obs_s) else 0.0,
                 "state": float(np.mean(obs_s[seen] == gt_s[seen])) if seen.any() else None,
                 "action": float(np.mean(obs_a[seen] == gt_a[seen])) if seen.any() else None}
        if seen.any():
            o = [decode_state(int(x)) for x in obs_s[seen]]
            g = [decode_state(int(x)) for x in gt_s[seen]]
            for name, _ in STATE_FACTORS:
                entry[name] = float(np.mean([getattr(a, name) == getattr(b, name) for a, b in zip(o, g)]))
        out[agent] = entry
    return out


def decision_recall(episodes: list[EpisodeSteps], truth: list[EpisodeSteps]) -> dict:
    """The other side of `step_accuracy`: per agent, each TRUE step (`groundtruth_episode`)
    judged by the extracted step that holds its middle frame: found (that step is not
    occluded), and among those the share with the true state / action. An extraction
    that merges decisions keeps a high per-step accuracy but loses here."""
    out = {}
    for agent in AGENTS:
        n = found = state = action = 0
        for ep, gt in zip(episodes, truth):
            cols, true = ep.columns[agent], gt.columns[agent]
            for stamp, s, a in zip(true["stamp_ns"], true["gt_state"], true["gt_action"]):
                n += 1
                k = np.flatnonzero((cols["first_ns"] <= stamp) & (stamp <= cols["last_ns"]))
                if len(k) == 0 or cols["obs_state"][k[0]] < 0:
                    continue
                found += 1
                state += int(cols["obs_state"][k[0]] == s)
                action += int(cols["obs_action"][k[0]] == a)
        out[agent] = {"true_steps": n, "found": found / n if n else None,
                      "state": state / found if found else None, "action": action / found if found else None}
    return out


def to_dataset(episodes: list[EpisodeSteps], provenance: dict):
    """A sorting-team TrajectoryDataset of the episodes (numbered in order)."""
    import pandas as pd

    from hrcdata.datasets.trajectories import DatasetMeta, StateFactor, TrajectoryDataset
    from hrcdata.tasks.sorting.mdp import ACTIONS, STATE_FACTORS

    frames = []
    for k, ep in enumerate(episodes):
        for agent in AGENTS:
            cols = ep.columns[agent]
            n = len(cols["obs_state"])
            if n == 0:
                continue
            gt_s, gt_a = cols["gt_state"], cols["gt_action"]
            frames.append(pd.DataFrame({
                "episode": np.full(n, k, np.int64), "t": np.arange(n, dtype=np.int64), "agent": agent,
                "obs_state": cols["obs_state"], "obs_action": cols["obs_action"], "occluded": cols["obs_state"] < 0,
                "gt_state": pd.array(np.where(gt_s < 0, None, gt_s), dtype="Int64"),
                "gt_action": pd.array(np.where(gt_a < 0, None, gt_a), dtype="Int64"),
                "stamp_ns": cols["stamp_ns"], "confidence": cols["confidence"],
            }))
    if not frames:
        raise BadInputError("no step was extracted from any recording: nothing to write")
    meta = DatasetMeta(domain="sorting-team", agents=AGENTS,
                       state_factors=tuple(StateFactor(n, v) for n, v in STATE_FACTORS), action_names=ACTIONS,
                       provenance={**provenance, "step_alignment": STEP_ALIGNMENT,
                                   "recordings": [{"path": ep.path, "sha256": ep.sha256, "frames": ep.frames,
                                                   **({"rig": ep.rig} if ep.rig else {}),
                                                   **({"note": ep.note} if ep.note else {})} for ep in episodes]})
    return TrajectoryDataset(meta, pd.concat(frames, ignore_index=True))


def describe_config(config: ExtractConfig, perception: str, labeler: str) -> dict:
    return {"extract": asdict(config), "perception": perception, "labeler": labeler}


# ----------------------------------------------------------------------------- batches
@dataclass(frozen=True)
class Pipeline:
    """What to run on each recording, by name (picklable: workers build their own)."""

    perception: str = "detector"   # "detector" (labelers.perception) or "oracle" (evaluation only)
    labeler: str = "rules"
    config: ExtractConfig = field(default_factory=ExtractConfig)
    options: tuple = ()            # (key, value) pairs for the perception and labeler (weights, calibration)
    rig: RigChoice = field(default_factory=RigChoice)   # which rig each recording is read with

    def build(self) -> tuple[Perception, Labeler]:
        options = dict(self.options)
        if self.perception == "oracle":
            from hrcdata.labelers.scene import OraclePerception
            perception = OraclePerception()
        else:
            from hrcdata.labelers.perception import make_perception
            perception = make_perception(**{k: options[k] for k in ("detector", "detector_weights", "calibration",
                                                                    "blemish") if k in options})
        if self.labeler == "rules":
            labeler = RuleLabeler()
        else:
            from hrcdata.labelers.sanet_labeler import SANetLabeler
            from hrcdata.labelers.decoding import DecoderConfig
            labeler = SANetLabeler(options.get("labeler_weights"), decoder=self.config.decoder,
                                   decoder_config=DecoderConfig(min_frames=self.config.min_frames))
        return perception, labeler

    def describe(self) -> dict:
        return {"perception": self.perception, "labeler": self.labeler, "extract": asdict(self.config),
                "options": {k: str(v) for k, v in self.options}, "rig_choice": self.rig.describe()}

    def weight_files(self) -> list[Path]:
        """The network weights this pipeline loads (the shipped ones where none are given)."""
        options, files = dict(self.options), []
        if self.perception == "detector":
            from hrcdata.detectors.loading import resolve_kind, weight_files

            weights = options.get("detector_weights")
            files += weight_files(resolve_kind(options.get("detector"), weights), weights, options.get("blemish", True))
        if self.labeler == "sanet":
            from hrcdata.labelers.sanet_labeler import DEFAULT_WEIGHTS as SANET_WEIGHTS

            files.append(Path(options.get("labeler_weights") or SANET_WEIGHTS))
        return files

    def key(self) -> str:
        """What `--resume` matches done recordings by: the settings and the content of
        the weights they load (new shipped weights are a new pipeline)."""
        import json
        weights = {str(p): sha256_file(p) for p in self.weight_files() if p.is_file()}
        if self.rig.rig_file:  # an edited rig file is a new pipeline
            weights[self.rig.rig_file] = sha256_file(Path(self.rig.rig_file))
        described = json.dumps({**self.describe(), "weights": weights}, sort_keys=True)
        return hashlib.sha256(described.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class _Job:
    path: str
    sha256: str
    pipeline: Pipeline


def _run(job: _Job) -> EpisodeSteps | str:
    """One recording; bad input is one line (the batch goes on), a bug raises."""
    from hrcdata.errors import HrcdataError

    try:
        perception, labeler = job.pipeline.build()
        return extract_episode(job.path, perception, labeler, job.pipeline.config, sha256=job.sha256,
                               rig=job.pipeline.rig)
    except HrcdataError as err:
        return str(err)


@dataclass
class BatchExtract:
    episodes: list[EpisodeSteps]
    failures: list[tuple[str, str]]   # (recording, one-line error)
    reused: int                       # recordings skipped by --resume (their steps came from the cache)


def extract_batch(recordings, pipeline: Pipeline, *, jobs: int = 1, executor=None, cache_dir: Path | None = None,
                  resume: bool = False, on_done=None) -> BatchExtract:
    """Every recording through `pipeline`, in `jobs` processes (or on a Dask cluster),
    keeping the input order. With `cache_dir`, each recording's steps are kept there
    under its content hash and the pipeline's settings, so `resume` skips the
    recordings already done (a changed file or setting is done again)."""
    from hrcdata.parallel import WorkerDied, run_pool

    paths = [str(p) for p in recordings]
    key = pipeline.key()
    results: dict[int, EpisodeSteps | str] = {}
    reused = 0
    todo = []
    for i, p in enumerate(paths):
        try:
            digest = sha256_file(Path(p))
        except OSError as err:
            results[i] = f"{p}: cannot read ({err.strerror or err}); check the path"
            if on_done:
                on_done(p, results[i])
            continue
        cached = cache_dir / f"{digest}-{key}.npz" if cache_dir is not None else None
        if resume and cached is not None and cached.exists():
            try:
                results[i] = load_episode(cached)
            except (OSError, ValueError, KeyError):  # a damaged cache entry: do the recording again
                todo.append((i, _Job(p, digest, pipeline)))
                continue
            results[i].path = p
            reused += 1
            if on_done:
                on_done(p, None)
        else:
            todo.append((i, _Job(p, digest, pipeline)))

    def keep(item, result):
        i, job = item
        if isinstance(result, WorkerDied):
            result = f"{job.path}: {result.error}"
        results[i] = result
        if cache_dir is not None and isinstance(result, EpisodeSteps):
            cache_dir.mkdir(parents=True, exist_ok=True)
            save_episode(cache_dir / f"{job.sha256}-{key}.npz", result)
        if on_done:
            on_done(job.path, result if isinstance(result, str) else None)

    run_pool(_run_item, todo, jobs, on_result=keep, executor=executor)
    episodes = [results[i] for i in sorted(results) if isinstance(results[i], EpisodeSteps)]
    failures = [(paths[i], results[i]) for i in sorted(results) if isinstance(results[i], str)]
    return BatchExtract(episodes, failures, reused)


def _run_item(item):
    return _run(item[1])
