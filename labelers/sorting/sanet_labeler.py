"""The SA-Net-style labeler at work: frames of a recording -> per-frame labels.

For each agent the network gives, for every frame, posteriors of the agent's onion
location, end-effector location and action from the window of the facing camera's
frames around it. The default decoder ("grammar", `labelers.sorting.decoding`) turns them into
the agent's decisions under the task's grammar and labels every frame with the
decision it belongs to; the "frames" decoder takes each frame's argmax. What the
network does not learn comes from the scene, through the rule pass (`labelers.sorting.rules`):
- the prediction is the detector's verdict on the onion the agent handles (evidence
  for the decoder; the network's onion location says whether there is one in focus);
- the interaction flag is set where both agents contend for the belt
  (`protocol.contends`), judged from both agents' decisions (grammar) or frame labels;
- the robot's gripper (closed or open, from its /joint_states) is evidence for the
  decoder in every frame, seen by a camera or not; so is whether any camera sees an
  onion in the robot's reach (`reach.reach_frames`: at rest at home with none, it is
  looking, not waiting on the human; the onions put back on the belt do not count,
  `rules.returned_onions`); where its hand (its own /tf) is held still in mid-air
  inside a pick or placement, it waits for the human (`decoding.split_waits`: a Noop,
  in an interaction), and so it does where its Inspect before a placement on the belt
  lasts well over the inspection's fixed time (`decoding.split_front_waits`);
- a frame where perception does not see the agent's hand carries no evidence; a
  decision seen in too few frames, and a long unseen stretch, are unknown (-1):
  occlusion is marked, not guessed. A frame's confidence is the smallest of the three
  heads' top probabilities (the mean over its decision's seen frames with the grammar
  decoder); `extract` treats a frame below its threshold as unseen too.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hrcdata.labelers.sorting.decoding import DecoderConfig
from hrcdata.labelers.sorting.rules import held_still, interaction_flags, lifted, returned_onions, rule_passes
from hrcdata.labelers.sorting.sanet import load_weights, prepare_frames, window_indices
from hrcdata.labelers.sorting.sanet_training import read_agent_frames
from hrcdata.labelers.scene import scene_gripping
from hrcdata.labelers.sorting.reach import cell_reach, reach_frames
from hrcdata.labelers.steps import UNKNOWN, FrameLabel
from hrcdata.labelers.sorting.task import mdp, protocol

LocalState, Onion, Prediction = mdp.LocalState, mdp.Onion, mdp.Prediction

# The weights shipped with hrcdata, reproduced by (seed 0, the config's defaults: window 8,
# 12 epochs; 412 s + 380 s on 2 idle cores, 2026-12-23):
#   hrcdata record sorting --episodes 6 --seconds 40 --seed 100 --width 320 --height 240 --out train
#   hrcdata labeler train train/sorting_100_00{0,1,2,3,4}.mcap --held-out train/sorting_100_005.mcap \
#       --seed 0 --out sanet.pt
# (`labeler train` also writes the grammar decoder's step models; the shipped networks
# predate it and got theirs from the same five recordings with
#   hrcdata labeler add-step-models sanet_2026-12-23.pt train/sorting_100_00{0,1,2,3,4}.mcap --out sanet.pt
# on 2026-12-24 for the steps' shortest durations, `StepModel.min_duration`, and again
# for the robot's gripper per action, `StepModel.gripping`, and for an onion in each
# agent's reach per action, `StepModel.reach`, and on 2026-12-24 again for the reach
# counting only the onions a hand may still take (not those put back on the belt); the
# networks and the other tables are unchanged, tensor for tensor.)
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "sanet.pt"  # labelers/weights/


DECODERS = ("grammar", "frames")


class SANetLabeler:
    """decoder "grammar": the frames' posteriors are decoded into decisions under the
    task's grammar (`labelers.sorting.decoding`; the weights carry each agent's step model);
    "frames": each frame is labelled with its heads' argmax and `steps.collapse` cuts
    where the labels change (the labeler before the decoder; kept to compare)."""

    name = "sanet"

    def __init__(self, weights: str | Path | None = None, batch: int = 64, decoder: str = "grammar",
                 decoder_config: DecoderConfig = DecoderConfig(), fill_frames: int = 10,
                 cameras: dict[str, str] | None = None):
        from hrcdata.errors import BadInputError
        from hrcdata.labelers.sorting.decoding import StepModel

        if decoder not in DECODERS:
            raise BadInputError(f"decoder must be one of {', '.join(DECODERS)}, got {decoder!r}")
        self.weights = Path(weights) if weights else DEFAULT_WEIGHTS
        self.models, self.config, extra = load_weights(self.weights)
        # The camera facing each agent: the training's, or the rig's (`cameras`, agent -> name).
        self.cameras = {**extra.get("cameras", {}), **(cameras or {})}
        self.batch, self.decoder, self.decoder_config = batch, decoder, decoder_config
        self.fill_frames = fill_frames
        self.step_models = {}
        if decoder == "grammar":
            try:
                self.step_models = {agent: StepModel.from_dict(extra["step_models"][agent]) for agent in self.models}
            except (KeyError, ValueError, TypeError):
                raise BadInputError(f"{self.weights}: these labeler weights carry no step model for the grammar "
                                    "decoder; add them with `hrcdata labeler add-step-models WEIGHTS "
                                    "TRAINING_RECORDINGS... --out W2`, or use --decoder frames")

    def facing(self, rig=None) -> dict[str, str]:
        """agent -> the camera its network looks through: the rig's facing camera, else
        the one it was trained on."""
        return {**self.cameras, **(rig.facing() if rig is not None else {})}

    def frame_collector(self, rig=None) -> "AgentFrames":
        """What gathers this labeler's inputs during perception's pass over a recording
        (`extract_episode` hands it to perception), so the recording is read once."""
        return AgentFrames({agent: self.facing(rig).get(agent) for agent in self.models}, self.config)

    def predict(self, recording_path, agent: str, stamps: list[int], camera: str | None = None) -> dict[str, np.ndarray]:
        """Per head, the [len(stamps), classes] probabilities at those frame stamps, from
        `camera`'s frames (default: the one facing the agent in training, or `cameras`),
        read from the recording."""
        camera = camera or self.cameras.get(agent)
        inputs, frame_stamps, _ = read_agent_frames(recording_path, camera, self.config, False, agent)
        return self.predict_inputs(agent, inputs, frame_stamps, stamps)

    def predict_inputs(self, agent: str, inputs: np.ndarray, frame_stamps: np.ndarray,
                       stamps: list[int]) -> dict[str, np.ndarray]:
        """`predict` of the agent's prepared camera frames (`sanet.prepare_frames`)."""
        index = {int(s): i for i, s in enumerate(frame_stamps)}
        rows = np.array([index.get(int(s), -1) for s in stamps])
        centres = np.where(rows >= 0, rows, 0)
        windows = window_indices(len(frame_stamps), centres, self.config.window)
        model = self.models[agent]
        out: dict[str, list] = {}
        with torch.no_grad():
            for start in range(0, len(centres), self.batch):
                x = torch.from_numpy(inputs[windows[start:start + self.batch]].astype(np.float32))
                for head, logits in model(x).items():
                    out.setdefault(head, []).append(torch.softmax(logits, dim=1).numpy())
        probs = {head: np.concatenate(parts) for head, parts in out.items()}
        for head in probs:
            probs[head][rows < 0] = np.nan  # a scene frame without its camera frame
        return probs

    def label(self, recording, scene, rig=None, frames: "AgentFrames | None" = None) -> dict[str, list[FrameLabel]]:
        """Frame labels of a recording's scene; `rig` (`RigSpec`, None: the sorting
        cell's) says which camera faces each agent and where its reach is; `frames` the
        inputs gathered during perception's pass (`frame_collector`; None or empty:
        read from the recording)."""
        stamps = [f.stamp_ns for f in scene]
        if frames is not None and frames.filled:
            probs = {agent: self.predict_inputs(agent, *frames.of(agent, recording.path), stamps) for agent in self.models}
        else:
            facing = self.facing(rig)
            probs = {agent: self.predict(recording.path, agent, stamps, facing.get(agent)) for agent in self.models}
        return self.label_posteriors(scene, probs, rig)

    def label_posteriors(self, scene, probs: dict[str, dict[str, np.ndarray]], rig=None) -> dict[str, list[FrameLabel]]:
        """Frame labels from the network's posteriors (agent -> `predict`'s output) and
        the scene (hand visibility, the detector's verdicts, contention); `rig` gives the
        belt speed and the reach windows (None: the sorting cell's defaults)."""
        stamps = [f.stamp_ns for f in scene]
        passes = rule_passes(scene)
        actions, states, confidence = {}, {}, {}
        for agent, rules in passes.items():
            p = probs[agent]
            known = ~np.isnan(p["action"][:, 0]) & rules.visible
            action = np.where(known, np.nan_to_num(p["action"]).argmax(axis=1), UNKNOWN)
            onion = np.nan_to_num(p["onion"]).argmax(axis=1)
            eef = np.nan_to_num(p["eef"]).argmax(axis=1)
            confidence[agent] = np.where(known, np.nanmin(np.stack([np.nanmax(q, axis=1) for q in p.values()]),
                                                         axis=0), 0.0)
            agent_states = []
            for t in range(len(scene)):
                if not known[t]:
                    agent_states.append(None)
                    continue
                has_onion = onion[t] != Onion.Unknown
                agent_states.append(LocalState(int(onion[t]), int(eef[t]), _verdict(rules.states[t], has_onion), 0))
            actions[agent], states[agent] = action, agent_states
        if self.decoder == "grammar":
            gripping = scene_gripping(scene)
            belt = cell_reach("robot", rig).belt_speed_m_s
            returned = returned_onions(scene, passes, gripping, belt_speed_m_s=belt)
            reach = {agent: reach_frames(scene, agent, cell_reach(agent, rig), excluded=returned)
                     for agent in passes if self.step_models[agent].reach is not None}
            return self._decoded(stamps, probs, actions, passes, confidence, gripping, reach)
        # The interaction flag of each frame, from both agents' frame labels.
        flags = interaction_flags(actions, states, passes)
        return {agent: [FrameLabel(stamp, UNKNOWN, UNKNOWN, 0.0) if s is None else
                        FrameLabel(stamp, s.with_interaction(int(flags[t])).index, int(actions[agent][t]),
                                   float(confidence[agent][t]))
                        for t, (stamp, s) in enumerate(zip(stamps, states[agent]))]
                for agent in passes}

    def _decoded(self, stamps, probs, actions, passes, confidence, gripping, reach) -> dict[str, list[FrameLabel]]:
        """Every frame labelled with the decision the grammar decoder puts it in, its
        interaction flag from both agents' decisions (`decision_interactions`); a
        decision seen in fewer than `min_frames` frames is occluded (unknown), and so
        are unseen stretches of `fill_frames` or more inside a decision (the decoder
        bridges them with the cheapest guess; `steps.collapse` then makes them
        occluded steps, or part of the action where it is the same on both sides)."""
        from hrcdata.labelers.sorting.decoding import decode, split_front_waits, split_waits

        decisions, seen = {}, {}
        for agent, rules in passes.items():
            seen[agent] = actions[agent] >= 0
            verdicts = np.array([0 if s is None else s.prediction for s in rules.states])
            decisions[agent] = decode(probs[agent], seen[agent], verdicts, self.step_models[agent],
                                      self.decoder_config, gripping.get(agent), reach.get(agent))
            # An agent with a gripper: its hand is its own /tf (`perception.scene_from_tracks`).
            if self.step_models[agent].yields and agent in gripping:
                decisions[agent] = split_waits(decisions[agent], held_still(rules.track, stamps))
            if self.step_models[agent].yields:
                decisions[agent] = split_front_waits(decisions[agent], self.step_models[agent], self.decoder_config)
        flags = decision_interactions(decisions, passes)
        out = {}
        for agent in passes:
            labels = [FrameLabel(stamp, UNKNOWN, UNKNOWN, 0.0) for stamp in stamps]
            for d, flag in zip(decisions[agent], flags[agent]):
                span = np.arange(d.first, d.last + 1)
                visible = span[seen[agent][span]]
                if len(visible) < self.decoder_config.min_frames:
                    continue
                index = d.state.with_interaction(int(flag)).index
                score = float(np.mean(confidence[agent][visible]))
                for t in _filled(span, seen[agent], self.fill_frames):
                    labels[t] = FrameLabel(stamps[t], index, d.action, score)
            out[agent] = labels
        return out


def decision_interactions(decisions: dict[str, list], passes: dict) -> dict[str, list[bool]]:
    """Each decision's interaction flag at the decision's first frame: the deciding agent
    contends for the belt as its new decision state says (`contends_for_belt`), the
    other as the decision it is in says (`protocol.contends`: a Pick until the onion is
    lifted off the belt, a PlaceOnConveyor while it holds the onion, a Noop as its state
    says; held and over the belt from the scene's hand track, a Pick's onion lifted once
    its hand has left the belt and a PlaceOnConveyor's held until the hand sets it down,
    `rules.lifted`; at its own first frame as its new state
    says). (Reading the deciding agent's contention off the action it just
    finished, as the cell's code does, measured worse on the development episodes: the
    decoded boundaries are a few frames off the true ones; BENCHMARKS.md.)"""
    contends_for_belt = mdp.contends_for_belt

    current = {}
    for agent, ds in decisions.items():
        index = np.full(len(passes[agent].held), -1, np.int64)
        for k, d in enumerate(ds):
            index[d.first:d.last + 1] = k
        current[agent] = index
    out = {}
    for agent, ds in decisions.items():
        other = "human" if agent == "robot" else "robot"
        track = passes[other].track
        flags = []
        for d in ds:
            if d.yielded:  # the robot cuts an action short only in an interaction (`protocol.robot_yields`)
                flags.append(True)
                continue
            t = d.first
            j = int(current[other][t])
            if j < 0 or not contends_for_belt(d.state):
                flags.append(False)
                continue
            o = decisions[other][j]
            action = None if o.first == t else o.action
            flags.append(protocol.contends(action, o.state, lifted(track, o.action, o.first, t),
                                           bool(track.over_belt[t])))
        out[agent] = flags
    return out


def _filled(span: np.ndarray, seen: np.ndarray, fill_frames: int) -> np.ndarray:
    """The frames of `span` that are seen or in an unseen gap shorter than fill_frames."""
    keep = seen[span].copy()
    k = 0
    while k < len(span):
        if keep[k]:
            k += 1
            continue
        end = k
        while end < len(span) and not seen[span[end]]:
            end += 1
        if end - k < fill_frames:
            keep[k:end] = True
        k = end
    return span[keep]


def _verdict(rule_state, has_onion: bool) -> int:
    """The prediction factor of a frame: the detector's verdict on the onion in focus
    (an onion in focus without a verdict counts Good, the detector's default)."""
    prediction = rule_state.prediction if has_onion and rule_state is not None else int(Prediction.Unknown)
    if has_onion and prediction == Prediction.Unknown:
        prediction = int(Prediction.Good)
    return prediction


class AgentFrames:
    """Each agent's network inputs (`sanet.prepare_frames` of the camera facing it),
    gathered one synchronised frame at a time (`__call__`, perception's per-frame hook),
    so that extraction reads a recording once for perception and labelling alike."""

    def __init__(self, cameras: dict[str, str | None], config):
        self.cameras, self.config = cameras, config
        self._inputs: dict[str, list] = {agent: [] for agent in cameras}
        self._stamps: dict[str, list] = {agent: [] for agent in cameras}
        self.missing: dict[str, str] = {}

    def __call__(self, synced) -> None:
        for agent, camera in self.cameras.items():
            if camera not in synced.frames:
                self.missing[agent] = camera
                continue
            frame = synced.frames[camera]
            self._inputs[agent].append(prepare_frames(frame.color[None], frame.depth_m[None], self.config)[0])
            self._stamps[agent].append(frame.stamp_ns)

    @property
    def filled(self) -> bool:
        return any(self._stamps.values()) or bool(self.missing)

    def of(self, agent: str, where) -> tuple[np.ndarray, np.ndarray]:
        """(inputs [N, 4, h, w], stamps [N]) of the agent's camera."""
        from hrcdata.errors import BadInputError

        if agent in self.missing:
            raise BadInputError(f"{where}: no camera {self.missing[agent]!r} facing the {agent}; "
                                f"pass --camera {agent}=NAME")
        if not self._stamps[agent]:
            raise BadInputError(f"{where}: no synchronised frames to label")
        return np.stack(self._inputs[agent]), np.asarray(self._stamps[agent], np.int64)
