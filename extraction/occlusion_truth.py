"""Whether an extracted step's agent was really unseen: the visibility truth of a
simulated recording, and the dataset's `occluded` flag scored against it.

Visibility truth, per frame and agent (from the recording's /groundtruth only):
the agent's evidence is **seen** in a frame when, in at least one of the cameras that
decide it - the rig's camera facing it (`RigSpec.facing`) and the camera that gives
its verdicts (`RigSpec.verdict`) - its hand shows at least `min_pixels` pixels
(/groundtruth/cameras `bodies[HAND_BODIES[agent]].pixels`: the robot's gripper, the
human's glove), or the onion it holds does (`objects[...].pixels` of its
/groundtruth/agents `focus_onion` while /groundtruth/objects gives that onion the
status `held_by_<agent>`). Pixels are counted in the published image, after every
occluder (the other agent's arm, a passer-by, a screen) has hidden what it hides.

A decision (one `decision_id` of the agent in /groundtruth/agents) is **truly
occluded** when its evidence is missing for the whole decision: no frame of it is
seen. An extracted step is truly occluded when the decision of the frame at its
`stamp_ns` (the step's middle frame) is. The flag's scores (`score_steps`): per
agent and pooled, the steps, those flagged (`occluded`), those truly occluded, true
and false positives, false negatives, precision = TP / flagged and recall = TP /
truly occluded (None where the denominator is 0); and per true decision, whether the
extracted step nearest its middle frame is flagged (`decisions`, `decision_recall`).
Absent rows (open teams) are left out.

Nothing here shapes a label: this is evaluation, as `episodes.step_accuracy` is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcdata.errors import BadInputError

# The /groundtruth/cameras body group that is each agent's hand (the sorting cell's,
# `hrcdata.sim.rig.BODY_GROUPS`).
HAND_BODIES = {"robot": "gripper", "human": "glove"}
# Pixels of the hand or of the held onion that make a frame's evidence seen, in one
# camera (at 320x240, the development size: a glove there shows 150-300 pixels
# unhidden, an onion at the hand 200-400).
MIN_PIXELS = 20
KEYS = ("cameras", "agents", "objects")


@dataclass
class AgentVisibility:
    """One agent's visibility truth over a recording's frames (module docstring)."""

    agent: str
    cameras: tuple[str, ...]   # those that decide it
    stamps: np.ndarray         # [T] int64
    decision: np.ndarray       # [T] int64 decision_id
    hand_pixels: np.ndarray    # [T, len(cameras)] its hand's pixels per camera
    held_pixels: np.ndarray    # [T, len(cameras)] the held onion's pixels per camera (0: none held)
    min_pixels: int

    @property
    def seen(self) -> np.ndarray:
        """[T] whether the frame shows its hand or its held onion in a deciding camera."""
        return ((self.hand_pixels >= self.min_pixels) | (self.held_pixels >= self.min_pixels)).any(axis=1)

    def seen_in(self, camera: str) -> np.ndarray:
        """[T] whether the frame shows its hand or its held onion in `camera` alone."""
        c = self.cameras.index(camera)
        return (self.hand_pixels[:, c] >= self.min_pixels) | (self.held_pixels[:, c] >= self.min_pixels)

    def decisions(self) -> dict[int, bool]:
        """decision_id -> truly occluded (no frame of it seen)."""
        seen = self.seen
        out: dict[int, bool] = {}
        for d, s in zip(self.decision.tolist(), seen.tolist()):
            out[d] = out.get(d, True) and not s
        return out

    def occluded_at(self, stamps) -> np.ndarray:
        """[len(stamps)] whether the decision of the frame at (or nearest before) each stamp
        is truly occluded."""
        occluded = self.decisions()
        k = np.clip(np.searchsorted(self.stamps, np.asarray(stamps, np.int64), side="right") - 1, 0,
                    len(self.stamps) - 1)
        return np.array([occluded[int(d)] for d in self.decision[k]], bool)


CAMERA_CHOICES = ("deciding", "facing")


def deciding_cameras(rig, agent: str, which: str = "deciding") -> tuple[str, ...]:
    """The cameras that decide `agent` in `rig` (a `RigSpec`): its facing camera, then its
    verdict camera where that is another; `which` "facing": the facing camera only (a
    diagnostic: what the SA-Net network looks through)."""
    if which not in CAMERA_CHOICES:
        raise BadInputError(f"cameras must be one of {', '.join(CAMERA_CHOICES)}, got {which!r}")
    verdict = rig.verdict().get(agent) if which == "deciding" else None
    cameras = [c for c in (rig.facing().get(agent), verdict) if c]
    return tuple(dict.fromkeys(cameras))


def visibility_truth(recording, rig=None, min_pixels: int = MIN_PIXELS,
                     cameras_of: str = "deciding") -> dict[str, AgentVisibility]:
    """agent -> its `AgentVisibility` in `recording` (a path or an open `Recording` with
    /groundtruth/cameras, /agents and /objects), the deciding cameras from `rig` (a
    `RigSpec`; None: the one the recording is read with, `rigs.resolve_rig`; `cameras_of`:
    `deciding_cameras`' `which`)."""
    from hrcdata.recording import Recording

    if isinstance(recording, (str, Path)):
        with Recording(recording) as opened:
            return visibility_truth(opened, rig, min_pixels, cameras_of)
    missing = [k for k in KEYS if k not in recording.groundtruth_keys()]
    if missing:
        raise BadInputError(f"{recording.path}: no /groundtruth/{missing[0]}: the visibility truth needs a simulated "
                            "recording's ground truth")
    if rig is None:
        from hrcdata.rigs.resolve import resolve_rig

        rig = resolve_rig(recording).spec
    by_stamp: dict[int, dict] = {}
    for message in recording.groundtruth(KEYS):
        by_stamp.setdefault(message.stamp_ns, {})[message.key] = message.data
    stamps = sorted(s for s, d in by_stamp.items() if all(k in d for k in KEYS))
    out = {}
    for agent in HAND_BODIES:
        cameras = deciding_cameras(rig, agent, cameras_of)
        if not cameras:
            continue
        hand = np.zeros((len(stamps), len(cameras)), np.int64)
        held = np.zeros_like(hand)
        decision = np.zeros(len(stamps), np.int64)
        for t, stamp in enumerate(stamps):
            frame = by_stamp[stamp]
            truth = frame["agents"][agent]
            decision[t] = truth["decision_id"]
            focus = truth.get("focus_onion")
            holding = focus is not None and any(o["id"] == focus and o["status"] == f"held_by_{agent}"
                                                for o in frame["objects"])
            for c, camera in enumerate(cameras):
                view = frame["cameras"].get(camera)
                if view is None:
                    continue
                hand[t, c] = view["bodies"][HAND_BODIES[agent]]["pixels"]
                if holding:
                    held[t, c] = next((o["pixels"] for o in view["objects"] if o["id"] == focus), 0)
        out[agent] = AgentVisibility(agent, cameras, np.array(stamps, np.int64), decision, hand, held, int(min_pixels))
    return out


COUNTS = ("steps", "flagged", "truly_occluded", "tp", "fp", "fn")


def _with_scores(counts: dict) -> dict:
    tp, fp, fn = counts["tp"], counts["fp"], counts["fn"]
    return {**counts, "precision": tp / (tp + fp) if tp + fp else None, "recall": tp / (tp + fn) if tp + fn else None}


def flag_counts(flagged, truth) -> dict:
    """Counts and scores of a flag against the truth (two bool arrays of one length)."""
    flagged, truth = np.asarray(flagged, bool), np.asarray(truth, bool)
    return _with_scores({"steps": int(len(flagged)), "flagged": int(flagged.sum()), "truly_occluded": int(truth.sum()),
                         "tp": int(np.sum(flagged & truth)), "fp": int(np.sum(flagged & ~truth)),
                         "fn": int(np.sum(~flagged & truth))})


def pooled_counts(parts) -> dict:
    """`flag_counts` of several sets of steps (e.g. episodes scored apart), pooled."""
    parts = list(parts)
    return _with_scores({k: sum(int(p.get(k, 0)) for p in parts) for k in COUNTS})


# Why a flagged step's decision was not truly occluded (`score_steps`' "false_positives"):
# - "other_camera": its facing camera never shows the agent in that decision, another
#   camera that decides it does (evidence the labeler does not read);
# - "long_decision": the facing camera shows the agent in part of the decision, and the
#   decision is over 3x the agent's median decision (a long wait: the unseen part
#   became steps of its own);
# - "partly_seen": the facing camera shows part of the decision (its start or end
#   beside the unseen stretch);
# - "seen": the facing camera shows the agent at the step's own middle frame (a flag
#   perception, not the view, caused).
WRONG_FLAG_CAUSES = ("other_camera", "long_decision", "partly_seen", "seen")


def _wrong_flag_causes(v: AgentVisibility, stamps: np.ndarray, flagged: np.ndarray, truth: np.ndarray) -> list[str]:
    facing = v.seen_in(v.cameras[0])
    ids, lengths = np.unique(v.decision, return_counts=True)
    long = 3 * float(np.median(lengths))
    length = dict(zip(ids.tolist(), lengths.tolist()))
    k = np.clip(np.searchsorted(v.stamps, stamps, side="right") - 1, 0, len(v.stamps) - 1)
    out = []
    for i in np.flatnonzero(flagged & ~truth):
        d = int(v.decision[k[i]])
        mine = v.decision == d
        if facing[k[i]]:
            out.append("seen")
        elif not facing[mine].any():
            out.append("other_camera")
        else:
            out.append("long_decision" if length[d] > long else "partly_seen")
    return out


def score_steps(steps, recordings, min_pixels: int = MIN_PIXELS, rigs=None, cameras_of: str = "deciding") -> dict:
    """The `occluded` flag of `steps` (a steps table: episode, agent, stamp_ns, occluded,
    and optionally absent) scored against the visibility truth of `recordings` (episode
    k's recording is recordings[k]; `rigs`: a RigSpec per recording, None: each
    recording's own). Returns {"min_pixels", "agents": {agent: counts}, "all": counts,
    "decisions": {agent: {"decisions", "truly_occluded", "flagged"}}, "decision_recall"}
    (`flag_counts`' counts; module docstring), and "false_positives": {agent: {cause:
    count}}, why each wrongly flagged step's decision was not truly occluded
    (`WRONG_FLAG_CAUSES`); `cameras_of`: which cameras' views count (`deciding_cameras`)."""
    steps = steps[~steps["absent"].astype(bool)] if "absent" in steps.columns else steps
    flagged: dict[str, list] = {}
    truth: dict[str, list] = {}
    decisions: dict[str, dict] = {}
    wrong: dict[str, dict] = {}
    for episode, rows in steps.groupby("episode"):
        if not 0 <= int(episode) < len(recordings):
            raise BadInputError(f"steps of episode {episode}, but {len(recordings)} recordings to score them against")
        vis = visibility_truth(recordings[int(episode)], None if rigs is None else rigs[int(episode)], min_pixels,
                               cameras_of)
        for agent, mine in rows.groupby("agent"):
            if agent not in vis:
                continue
            mine = mine.sort_values("stamp_ns")
            flags = mine["occluded"].to_numpy(bool)
            flagged.setdefault(agent, []).append(flags)
            truth.setdefault(agent, []).append(vis[agent].occluded_at(mine["stamp_ns"].to_numpy(np.int64)))
            why = wrong.setdefault(agent, dict.fromkeys(WRONG_FLAG_CAUSES, 0))
            for cause in _wrong_flag_causes(vis[agent], mine["stamp_ns"].to_numpy(np.int64), flags, truth[agent][-1]):
                why[cause] += 1
            entry = decisions.setdefault(agent, {"decisions": 0, "truly_occluded": 0, "flagged": 0})
            step_stamps = mine["stamp_ns"].to_numpy(np.int64)
            v = vis[agent]
            for d, occluded in v.decisions().items():
                entry["decisions"] += 1
                if not occluded:
                    continue
                frames = v.stamps[v.decision == d]
                middle = frames[len(frames) // 2]
                entry["truly_occluded"] += 1
                entry["flagged"] += int(len(flags) > 0 and flags[int(np.argmin(np.abs(step_stamps - middle)))])
    agents = {a: flag_counts(np.concatenate(flagged[a]), np.concatenate(truth[a])) for a in flagged}
    pooled = flag_counts(np.concatenate([np.concatenate(f) for f in flagged.values()]) if flagged else [],
                         np.concatenate([np.concatenate(t) for t in truth.values()]) if truth else [])
    n_occ = sum(d["truly_occluded"] for d in decisions.values())
    return {"min_pixels": int(min_pixels), "cameras": cameras_of, "agents": agents, "all": pooled, "decisions": decisions,
            "false_positives": wrong, "decision_recall": sum(d["flagged"] for d in decisions.values()) / n_occ if n_occ else None}


def score_dataset(dataset, recordings=None, min_pixels: int = MIN_PIXELS, cameras_of: str = "deciding") -> dict:
    """`score_steps` of an extracted dataset (a folder or a `TrajectoryDataset`) against
    its source recordings (provenance `recordings`, in episode order; `recordings`
    overrides their paths, e.g. where the files have moved)."""
    from hrcdata.datasets.trajectories import TrajectoryDataset

    ds = dataset if isinstance(dataset, TrajectoryDataset) else TrajectoryDataset.read(dataset)
    if recordings is None:
        sources = ds.meta.provenance.get("recordings") or []
        recordings = [r["path"] for r in sources]
        if not recordings:
            raise BadInputError("the dataset names no source recordings (provenance 'recordings'); pass them")
    return score_steps(ds.steps, [str(p) for p in recordings], min_pixels, cameras_of=cameras_of)
