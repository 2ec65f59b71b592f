"""`hrcdata extract --typed`: a typed sorting recording's steps as a `sorting-typed`
dataset (format version 3, thesis ch. 8), the sorting labels with the typed ones.

Per recording, beside the sorting pipeline (`extraction.pipeline`):
1. during perception's pass, the glove's shape in the camera facing the human
   (`labelers.sorting.typed.GloveShapes`: the learned gesture classifier's class of its
   crop, or with `--typed-labeler rules` the thumb rule's); the recording must be typed (its
   `hrcdata.typed` record, which names where gestures are shown), else one line;
2. the human's frames in a gesture (`gesture_frames`) are relabelled ThumbsUp /
   ThumbsDown, their state the one labelled before the gesture (a gesture changes no
   task factor), so the step rule makes them steps of their own;
   the robot's frames in a signal (its wrist's turn in /joint_states: the learned signal
   classifier, `TypedNets.signal_frames`, or the rule, `signal_frames`) SpeedUp /
   SlowDown the same way;
3. after the step rule: the robot's mode per step from its signals and its joint speeds
   (`step_modes`); the human's type and indication flag from its gestures, as the domain's
   expert gives them (a ThumbsDown step is (Fatigued, 0), the steps after it until
   ThumbsUp (Fatigued, 1), a ThumbsUp step (Unfatigued, 0), the rest (Unfatigued, 1):
   the expert signals its new type at its first step in it);
4. the typed local state `base + 96·(type + 2·indication)` (the domain's `encode`), the
   type and gesture columns by the domain's names, and from /groundtruth, where the
   recording has it, the typed truth of each step's middle frame (`typed_state_index`,
   `typed_action_index`; never read for a label) and, in `gt_type` / `gt_gesture`, the
   type and gesture the truth gives (kept with the episode for evaluation,
   `typed_accuracy`, which also judges the truth's own steps).

The human's `type` column is thus labelled from its gestures, not copied from the
truth; a fatigue the human did not signal (a gesture not seen) is missed there.
The dataset's rows are per agent (each agent's t counts its own decisions, as every
extracted sorting dataset); the typed learners need joint steps (see
`TypedEpisodes.from_dataset`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hrcdata.labelers.sorting import typed as rules
from hrcdata.labelers.steps import UNKNOWN, FrameLabel, _runs
from hrcdata.tasks import task_spec

# The typed task's rules, from the sorting TaskSpec (`hrcdata.tasks.sorting.typed`).
domain = task_spec("sorting").typed
GESTURE_OF = {rules.UP: domain.THUMBS_UP, rules.DOWN: domain.THUMBS_DOWN}
SIGNAL_OF = {rules.UP: domain.SPEED_UP, rules.DOWN: domain.SLOW_DOWN}
TYPED_COLUMNS = ("type_index", "gesture_action", "gt_type_index", "gt_gesture_action")


TYPED_LABELERS = ("nets", "rules")


class TypedLabelling:
    """One recording's typed labelling (module docstring), made inside its `with Recording`:
    its frame classes from the learned classifiers (`labeler` "nets": `weights`, None the
    shipped ones, `labelers.sorting.typed_nets`) or from the rules ("rules")."""

    def __init__(self, recording, rig, where, labeler: str = "nets", weights=None):
        from hrcdata.errors import BadInputError

        if labeler not in TYPED_LABELERS:
            raise BadInputError(f"no typed labeler {labeler!r}; choices: {', '.join(TYPED_LABELERS)}")
        self.where = str(where)
        self.nets = None
        if labeler == "nets":
            from hrcdata.labelers.sorting.typed_nets import load_typed_nets
            self.nets = load_typed_nets(weights)
        record = rules.typed_record(recording, where)
        self.region = rules.gesture_region(record, where)
        facing = rig.facing().get(record.get("gesture_camera_faces", "human"))
        if facing is None:
            raise BadInputError(f"{where}: the rig names no camera facing the human, which the gestures are read "
                                f"from; pass --camera human=NAME")
        self.shapes = rules.GloveShapes(facing, nets=self.nets)
        if self.nets is not None:  # an arm the signal network was not trained on: one line before perception
            first = next((m for m in recording.joint_states() if m.velocities), None)
            if first is not None:
                self.nets.check_joints(len(rules.arm_velocities(first, set(rig.gripper_joints("robot")))), where)
        self.velocities = self.speeds = None

    def chain(self, collector):
        """Perception's per-frame hook: the labeler's collector (if any) and the glove's shapes."""
        if collector is None:
            return self.shapes

        def both(synced):
            collector(synced)
            self.shapes(synced)
        return both

    def read_joints(self, recording, stamps, rig) -> None:
        """The robot's arm joint velocities at the scene's stamps (before `relabel`)."""
        self.velocities = rules.robot_velocities(recording, stamps, rig)
        if self.velocities is None:
            from hrcdata.errors import BadInputError
            raise BadInputError(f"{self.where}: no /joint_states velocities, which the robot's signals and mode are "
                                f"read from")
        self.speeds = rules.speeds(self.velocities)

    def relabel(self, labels: dict[str, list[FrameLabel]], scene) -> dict[str, list[FrameLabel]]:
        """Step 2: the human's gesture frames and the robot's signal frames."""
        stamps = np.array([f.stamp_ns for f in scene], np.int64)
        fps = 1e9 / float(np.median(np.diff(stamps))) if len(stamps) > 1 else 10.0
        gestures = rules.gesture_frames(stamps, [f.hands.get("human") for f in scene], self.shapes.directions(),
                                        self.region)
        signals = (rules.signal_frames(self.velocities, fps) if self.nets is None else
                   self.nets.signal_frames(self.velocities, fps, self.where))
        return {**labels, "human": _relabel_runs(labels["human"], gestures, GESTURE_OF),
                "robot": _relabel_runs(labels["robot"], signals, SIGNAL_OF)}

    def apply(self, episode, stamps, truth) -> None:
        """Steps 3 and 4 on one recording's `EpisodeSteps` (in place)."""
        index = {int(s): i for i, s in enumerate(stamps)}
        for i, agent in enumerate(domain.AGENTS):
            cols = episode.columns[agent]
            n = len(cols["obs_state"])
            obs_a = cols["obs_action"].copy()
            if agent == "robot":
                types = self._robot_modes(cols, index)
                indication = np.ones(n, np.int64)
            else:
                types, indication = self._human_types(obs_a)
            seen = cols["obs_state"] >= 0
            cols["obs_state"] = np.where(seen, domain.encode(np.maximum(cols["obs_state"], 0), types, indication),
                                         UNKNOWN).astype(np.int64)
            cols["obs_action"] = np.where(cols["obs_action"] >= 0, obs_a, UNKNOWN).astype(np.int64)
            cols["type_index"] = np.where(seen, types, UNKNOWN).astype(np.int64)
            cols["gesture_action"] = np.where(seen, np.where(obs_a >= domain.N_TASK_ACTIONS, obs_a, 0),
                                              UNKNOWN).astype(np.int64)
            middle = [(index[int(f)] + index[int(l)]) // 2 for f, l in zip(cols["first_ns"], cols["last_ns"])]
            gt = [truth.get(int(stamps[m]), {}).get(agent) for m in middle]
            known = [g is not None and "typed_state_index" in g for g in gt]
            cols["gt_state"] = np.array([g["typed_state_index"] if ok else UNKNOWN for g, ok in zip(gt, known)], np.int64)
            cols["gt_action"] = np.array([g["typed_action_index"] if ok else UNKNOWN for g, ok in zip(gt, known)],
                                         np.int64)
            # The type of the decision state (as the typed state holds it), and the signal given.
            cols["gt_type_index"] = np.where(cols["gt_state"] >= 0, domain.decode(np.maximum(cols["gt_state"], 0))[1],
                                             UNKNOWN).astype(np.int64)
            cols["gt_gesture_action"] = np.where(cols["gt_action"] >= domain.N_TASK_ACTIONS, cols["gt_action"],
                                                 np.where(cols["gt_action"] >= 0, 0, UNKNOWN)).astype(np.int64)

    def _robot_modes(self, cols, index) -> np.ndarray:
        spans = [(index[int(f)], index[int(l)]) for f, l in zip(cols["first_ns"], cols["last_ns"])]
        signals = np.select([cols["obs_action"] == domain.SPEED_UP, cols["obs_action"] == domain.SLOW_DOWN],
                            [rules.UP, rules.DOWN], rules.NONE)
        return rules.step_modes(rules.step_evidence(self.speeds, spans), signals)

    @staticmethod
    def _human_types(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(type, indication) per human step from its gestures (module docstring, step 3)."""
        n = len(actions)
        types, indication = np.zeros(n, np.int64), np.ones(n, np.int64)
        tired = False
        for k, a in enumerate(actions):
            if a == domain.THUMBS_DOWN:
                tired = True
                types[k], indication[k] = 1, 0
            elif a == domain.THUMBS_UP:
                tired = False
                types[k], indication[k] = 0, 0
            else:
                types[k] = int(tired)
        return types, indication


def _relabel_runs(labels: list[FrameLabel], seen: np.ndarray, action_of: dict) -> list[FrameLabel]:
    """Frames of each run of one signal relabelled with its action; their state the one
    labelled before the run (a signal changes no task factor)."""
    out = list(labels)
    fresh = max((l.decision for l in out), default=-1) + 1
    for signal, k, end in _runs(np.asarray(seen, np.int64)):
        if signal == rules.NONE:
            continue
        before = next((out[j].state for j in range(k - 1, -1, -1) if out[j].state >= 0), UNKNOWN)
        decision = fresh if fresh > 0 else -1  # the labeler's own decisions: the signal is one more
        for j in range(k, end + 1):
            out[j] = replace(out[j], state=before, action=action_of[signal], confidence=1.0, decision=decision)
        fresh += fresh > 0
    return out


def to_typed_dataset(episodes, provenance: dict):
    """A `sorting-typed` TrajectoryDataset (format version 3) of typed episodes: the
    sorting dataset's rows with typed states and actions and the type and gesture columns
    by the domain's names (null where the step is occluded)."""
    import pandas as pd

    from hrcdata.datasets.trajectories import DatasetMeta, StateFactor, TrajectoryDataset
    from hrcdata.extraction.episodes import to_dataset

    # The sorting rows (the task's domain checks them in its base states and actions), then the typed values.
    untyped = []
    for ep in episodes:
        cols = {agent: {**c, **{k: np.where(c[k] >= 0, c[k] % domain.N_BASE if k.endswith("state") else
                                         np.where(c[k] < domain.N_TASK_ACTIONS, c[k], 0), c[k])
                                for k in ("obs_state", "gt_state", "obs_action", "gt_action")}}
                for agent, c in ep.columns.items()}
        untyped.append(replace(ep, columns=cols))
    base = to_dataset(untyped, provenance)
    steps = base.steps.copy()
    typed = {k: [] for k in ("obs_state", "obs_action", "gt_state", "gt_action")}
    types, gestures = [], []
    for k, ep in enumerate(episodes):
        for agent in domain.AGENTS:
            cols = ep.columns[agent]
            if len(cols["obs_state"]) == 0:
                continue
            for k in typed:
                typed[k].append(cols[k])
            names = np.array(domain.TYPES[agent], dtype=object)
            types.append(np.where(cols["type_index"] >= 0, names[np.maximum(cols["type_index"], 0)], None))
            g = cols["gesture_action"]
            gestures.append(np.where(g < 0, None, np.where(g > 0, np.array(domain.ACTIONS, dtype=object)[np.maximum(g, 0)],
                                                             "none")))
    for k, values in typed.items():
        v = np.concatenate(values)
        steps[k] = v if k.startswith("obs") else pd.array(np.where(v < 0, None, v), dtype="Int64")
    steps["type"] = pd.array(np.concatenate(types), dtype="string")
    steps["gesture"] = pd.array(np.concatenate(gestures), dtype="string")
    meta = DatasetMeta(domain=domain.NAME, agents=domain.AGENTS,
                       state_factors=tuple(StateFactor(n, v) for n, v in domain.STATE_FACTORS),
                       action_names=domain.ACTIONS,
                       provenance={**base.meta.provenance, "typed": "hrcdata.extraction.typed"})
    return TrajectoryDataset(meta, steps)


def typed_accuracy(episodes, truths) -> dict:
    """The typed labels against the truth, per agent. `truths`: per episode its
    /groundtruth/agents by stamp. Per extracted step (seen, with truth at its middle
    frame): the share whose type and whose gesture (a signal or none) are the truth's;
    per TRUE step (the truth's own decisions, judged by the extracted step holding its
    middle frame, as `decision_recall`): the same shares, and over the true signal steps
    the share labelled with that signal (`signal_recall`); over the extracted signal
    steps the share whose truth is it (`signal_precision`)."""
    out = {}
    for agent in domain.AGENTS:
        cat = {c: np.concatenate([e.columns[agent][c] for e in episodes]) for c in TYPED_COLUMNS}
        ok = (cat["type_index"] >= 0) & (cat["gt_type_index"] >= 0)
        g, tg = cat["gesture_action"][ok], cat["gt_gesture_action"][ok]
        true_type, true_gesture, found_type, found_gesture = [], [], [], []
        for ep, truth in zip(episodes, truths):
            cols = ep.columns[agent]
            for middle, decided in _true_steps(truth, agent):
                k = np.flatnonzero((cols["first_ns"] <= middle) & (middle <= cols["last_ns"]))
                if len(k) == 0 or cols["type_index"][k[0]] < 0:
                    continue
                true_type.append(int(domain.decode(decided["typed_state_index"])[1]))
                a = decided["typed_action_index"]
                true_gesture.append(a if a >= domain.N_TASK_ACTIONS else 0)
                found_type.append(int(cols["type_index"][k[0]]))
                found_gesture.append(int(cols["gesture_action"][k[0]]))
        tt, tgs, ft, fg = (np.array(v, np.int64) for v in (true_type, true_gesture, found_type, found_gesture))
        out[agent] = {
            "steps": int(ok.sum()),
            "type": float(np.mean(cat["type_index"][ok] == cat["gt_type_index"][ok])) if ok.any() else None,
            "gesture": float(np.mean(g == tg)) if ok.any() else None,
            "labelled_signals": int((g > 0).sum()),
            "signal_precision": float(np.mean(g[g > 0] == tg[g > 0])) if (g > 0).any() else None,
            "true_steps_seen": int(len(tt)),
            "true_step_type": float(np.mean(ft == tt)) if len(tt) else None,
            "true_step_gesture": float(np.mean(fg == tgs)) if len(tt) else None,
            "true_signals": int((tgs > 0).sum()),
            "signal_recall": float(np.mean(fg[tgs > 0] == tgs[tgs > 0])) if (tgs > 0).any() else None,
        }
    return out


def _true_steps(truth: dict, agent: str):
    """(middle stamp, the truth there) of each of `agent`'s true decisions."""
    stamps = sorted(truth)
    runs, start = [], 0
    for k in range(1, len(stamps) + 1):
        if k == len(stamps) or truth[stamps[k]][agent]["decision_id"] != truth[stamps[start]][agent]["decision_id"]:
            runs.append((start, k - 1))
            start = k
    return [(stamps[(a + b) // 2], truth[stamps[(a + b) // 2]][agent]) for a, b in runs]


def check_typed(paths) -> None:
    """One line for the first recording that is not typed (before any work is done)."""
    from hrcdata.recording import Recording

    for path in paths:
        with Recording(path) as recording:
            rules.typed_record(recording, path)
