"""One recording's extracted steps (`EpisodeSteps`), their ground truth, how they are
scored against it, and a batch of them as a trajectory dataset (`to_dataset`).

Rows: one per (episode, t, agent), each agent's t counting its own decisions;
`stamp_ns` is the stamp of the step's middle frame in its recording. Where the
recording has /groundtruth, each step gets the ground truth of its middle frame: the
decision state and the action being executed (`gt_state`, `gt_action`). Ground truth
is read for that only: it never shapes a label.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hrcdata.config import Range, check_knobs, knob
from hrcdata.errors import BadInputError
from hrcdata.labelers.steps import ABSENT, UNKNOWN, FrameLabel, collapse
from hrcdata.tasks import task_spec

# How the agents' rows line up: each agent's t counts its own decisions (the cell's
# agents decide asynchronously); learners that need joint pairs join them by stamp_ns.
STEP_ALIGNMENT = "per-agent"
LABELERS = ("rules", "sanet")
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


@dataclass
class EpisodeSteps:
    """One recording's steps per agent, as dataset columns."""

    path: str
    sha256: str
    frames: int
    columns: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # agent -> column -> values
    has_groundtruth: bool = False
    rig: dict = field(default_factory=dict)       # which rig it was read with (`ResolvedRig.provenance`)
    task: str = "sorting"                         # the registered task its steps are of
    note: str | None = None                       # e.g. that the task's default rig was used


def save_episode(path: Path, episode: EpisodeSteps) -> None:
    """An episode's steps as .npz (arrays and a JSON header): data only, no pickles."""
    import json

    from hrcdata.fileio import atomic_output_file

    arrays = {f"{agent}/{col}": v for agent, cols in episode.columns.items() for col, v in cols.items()}
    header = json.dumps({"path": episode.path, "sha256": episode.sha256, "frames": episode.frames,
                         "has_groundtruth": episode.has_groundtruth, "rig": episode.rig, "note": episode.note,
                         "task": episode.task})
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
                        rig=header.get("rig", {}), note=header.get("note"), task=header.get("task", "sorting"))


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


def steps_of_labels(path, sha256: str, stamps: list[int], labels: dict[str, list[FrameLabel]], truth: dict,
                    config: ExtractConfig = ExtractConfig(), task: str = "sorting") -> EpisodeSteps:
    """One recording's frame labels -> its steps per agent of `task` (steps 3 and 4 of
    `hrcdata.extraction.pipeline`'s docstring); `truth`: /groundtruth/agents by stamp ({} without)."""
    out = EpisodeSteps(str(path), sha256, len(stamps), has_groundtruth=bool(truth), task=task)
    for agent in task_spec(task).agents:
        frame_labels = [l if l.confidence >= config.min_confidence else replace(l, state=UNKNOWN, action=UNKNOWN,
                                                                                confidence=0.0)
                        for l in labels[agent]]
        steps = collapse(frame_labels, config.min_frames, config.state_frames)
        gt_state, gt_action = [], []
        for step in steps:
            t = truth.get(stamps[(step.first + step.last) // 2], {}).get(agent)
            gt_state.append(t["state_index"] if t else UNKNOWN)
            gt_action.append(t["action_index"] if t else UNKNOWN)
        absent = np.array([s.action == ABSENT for s in steps], bool)
        out.columns[agent] = {
            "obs_state": np.array([UNKNOWN if a else s.state for s, a in zip(steps, absent)], np.int64),
            "obs_action": np.array([UNKNOWN if a else s.action for s, a in zip(steps, absent)], np.int64),
            "gt_state": np.array(gt_state, np.int64), "gt_action": np.array(gt_action, np.int64),
            "stamp_ns": np.array([s.stamp_ns for s in steps], np.int64),
            "confidence": np.array([s.confidence for s in steps], np.float64),
            **_spans(steps, stamps),
        }
        if any(l.team >= 0 for l in labels[agent]):  # an open team: the team id and absent rows (format 2)
            middle = [(s.first + s.last) // 2 for s in steps]
            out.columns[agent]["team"] = np.array([labels[agent][m].team for m in middle], np.int64)
            out.columns[agent]["absent"] = absent
            gt_in = [truth.get(stamps[m], {}).get(agent, {}).get("in_team") for m in middle]
            out.columns[agent]["gt_absent"] = np.array([-1 if g is None else int(not g) for g in gt_in], np.int64)
    return out


def _spans(steps, stamps) -> dict[str, np.ndarray]:
    """The stamps of each step's first and last frame (kept with the episode's steps for
    evaluation; the dataset itself has the middle frame's)."""
    return {"first_ns": np.array([stamps[s.first] for s in steps], np.int64),
            "last_ns": np.array([stamps[s.last] for s in steps], np.int64)}


def groundtruth_episode(path, config: ExtractConfig = ExtractConfig(), task: str = "sorting") -> EpisodeSteps:
    """The same episode's ground-truth trajectories, through the same step rule: each
    frame labelled with its true observed state and action (what a perfect labeler
    would give), then collapsed. The reference an extracted dataset is compared with."""
    from hrcdata.recording import Recording

    with Recording(path) as recording:
        truth = _truth_by_stamp(recording)
    if not truth:
        raise BadInputError(f"{path}: no /groundtruth/agents to build ground-truth trajectories from")
    stamps = sorted(truth)
    out = EpisodeSteps(str(path), sha256_file(Path(path)), len(stamps), has_groundtruth=True, task=task)
    for agent in task_spec(task).agents:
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
    task = _task_of(episodes)
    out = {}
    for agent in task.agents:
        obs_s = np.concatenate([e.columns[agent]["obs_state"] for e in episodes])
        obs_a = np.concatenate([e.columns[agent]["obs_action"] for e in episodes])
        gt_s = np.concatenate([e.columns[agent]["gt_state"] for e in episodes])
        gt_a = np.concatenate([e.columns[agent]["gt_action"] for e in episodes])
        seen = (obs_s >= 0) & (gt_s >= 0)
        entry = {"steps": int(len(obs_s)), "occluded_share": float(np.mean(obs_s < 0)) if len(obs_s) else 0.0,
                 "state": float(np.mean(obs_s[seen] == gt_s[seen])) if seen.any() else None,
                 "action": float(np.mean(obs_a[seen] == gt_a[seen])) if seen.any() else None}
        if seen.any():
            o = [task.decode_state(int(x)) for x in obs_s[seen]]
            g = [task.decode_state(int(x)) for x in gt_s[seen]]
            for name, _ in task.state_factors:
                entry[name] = float(np.mean([getattr(a, name) == getattr(b, name) for a, b in zip(o, g)]))
        out[agent] = entry
    return out


def decision_recall(episodes: list[EpisodeSteps], truth: list[EpisodeSteps]) -> dict:
    """The other side of `step_accuracy`: per agent, each TRUE step (`groundtruth_episode`)
    judged by the extracted step that holds its middle frame: found (that step is not
    occluded), and among those the share with the true state / action. An extraction
    that merges decisions keeps a high per-step accuracy but loses here."""
    out = {}
    for agent in _task_of(episodes).agents:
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
    """A TrajectoryDataset of the episodes (numbered in order) in their task's domain
    (`TaskSpec.domain`: sorting-team for the sorting task)."""
    import pandas as pd

    from hrcdata.datasets.trajectories import DatasetMeta, StateFactor, TrajectoryDataset

    task = _task_of(episodes)
    frames = []
    for k, ep in enumerate(episodes):
        for agent in task.agents:
            cols = ep.columns[agent]
            n = len(cols["obs_state"])
            if n == 0:
                continue
            gt_s, gt_a = cols["gt_state"], cols["gt_action"]
            absent = cols["absent"] if "absent" in cols else np.zeros(n, bool)
            frames.append(pd.DataFrame({
                "episode": np.full(n, k, np.int64), "t": np.arange(n, dtype=np.int64), "agent": agent,
                "obs_state": cols["obs_state"], "obs_action": cols["obs_action"],
                "occluded": (cols["obs_state"] < 0) & ~absent,
                "gt_state": pd.array(np.where(gt_s < 0, None, gt_s), dtype="Int64"),
                "gt_action": pd.array(np.where(gt_a < 0, None, gt_a), dtype="Int64"),
                "stamp_ns": cols["stamp_ns"], "confidence": cols["confidence"],
                **({"team": cols["team"], "absent": absent} if "team" in cols else {}),
            }))
    if not frames:
        raise BadInputError("no step was extracted from any recording: nothing to write")
    meta = DatasetMeta(domain=task.domain, agents=task.agents,
                       state_factors=tuple(StateFactor(n, v) for n, v in task.state_factors), action_names=task.actions,
                       provenance={**provenance, "step_alignment": STEP_ALIGNMENT,
                                   "recordings": [{"path": ep.path, "sha256": ep.sha256, "frames": ep.frames,
                                                   **({"rig": ep.rig} if ep.rig else {}),
                                                   **({"note": ep.note} if ep.note else {})} for ep in episodes]})
    return TrajectoryDataset(meta, pd.concat(frames, ignore_index=True))


def _task_of(episodes: list[EpisodeSteps]):
    """The TaskSpec the episodes' steps are of (one task per batch)."""
    tasks = {e.task for e in episodes} or {"sorting"}
    if len(tasks) > 1:
        raise BadInputError(f"the episodes are of several tasks ({', '.join(sorted(tasks))}); extract each task apart")
    return task_spec(tasks.pop())
