"""The SA-Net-style labeler at work: frames of a recording -> per-frame labels.

For each agent the network labels every frame from the window of the facing camera's
frames around it (onion location, end-effector location, action). What the network
does not learn comes from the scene, through the rule pass (`labelers.rules`):
- the prediction is the detector's verdict on the onion the agent handles (the
  network's onion location says whether there is one in focus);
- the interaction flag is set where both agents contend for the belt, judged from the
  network's states and actions (`protocol.contends`);
- a frame where perception does not see the agent's hand is unknown (-1): occlusion
  is marked, not guessed. The frame's confidence is the smallest of the three heads'
  top probabilities; `extract` treats a frame below its threshold as unseen too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hrcdata.labelers.rules import interaction_flags, rule_passes
from hrcdata.labelers.sanet import load_weights, window_indices
from hrcdata.labelers.sanet_training import read_agent_frames
from hrcdata.labelers.steps import UNKNOWN, FrameLabel
from hrcdata.tasks.sorting.mdp import LocalState, Onion, Prediction

# The weights shipped with hrcdata, reproduced by (seed 0, the config's defaults: window 8,
# 12 epochs; 412 s + 380 s on 2 idle cores, 2026-12-23):
#   hrcdata record sorting --episodes 6 --seconds 40 --seed 100 --width 320 --height 240 --out train
#   hrcdata labeler train train/sorting_100_00{0,1,2,3,4}.mcap --held-out train/sorting_100_005.mcap \
#       --seed 0 --out sanet.pt
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "sanet.pt"


class SANetLabeler:
    name = "sanet"

    def __init__(self, weights: str | Path | None = None, batch: int = 64):
        self.weights = Path(weights) if weights else DEFAULT_WEIGHTS
        self.models, self.config, extra = load_weights(self.weights)
        self.cameras = extra.get("cameras", {})
        self.batch = batch

    def predict(self, recording_path, agent: str, stamps: list[int]) -> dict[str, np.ndarray]:
        """Per head, the [len(stamps), classes] probabilities at those frame stamps."""
        inputs, frame_stamps, _ = read_agent_frames(recording_path, self.cameras.get(agent), self.config, False, agent)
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

    def label(self, recording, scene) -> dict[str, list[FrameLabel]]:
        stamps = [f.stamp_ns for f in scene]
        passes = rule_passes(scene)
        actions, states, confidence = {}, {}, {}
        for agent, rules in passes.items():
            probs = self.predict(recording.path, agent, stamps)
            known = ~np.isnan(probs["action"][:, 0]) & rules.visible
            action = np.where(known, np.nan_to_num(probs["action"]).argmax(axis=1), UNKNOWN)
            onion = np.nan_to_num(probs["onion"]).argmax(axis=1)
            eef = np.nan_to_num(probs["eef"]).argmax(axis=1)
            confidence[agent] = np.where(known, np.nanmin(np.stack([np.nanmax(p, axis=1) for p in probs.values()]),
                                                         axis=0), 0.0)
            agent_states = []
            for t in range(len(scene)):
                if not known[t]:
                    agent_states.append(None)
                    continue
                rule_state = rules.states[t]
                has_onion = onion[t] != Onion.Unknown
                prediction = rule_state.prediction if has_onion and rule_state is not None else int(Prediction.Unknown)
                if has_onion and prediction == Prediction.Unknown:
                    prediction = int(Prediction.Good)  # an onion in focus has a prediction; the detector's default
                agent_states.append(LocalState(int(onion[t]), int(eef[t]), int(prediction), 0))
            actions[agent], states[agent] = action, agent_states
        flags = interaction_flags(actions, states, passes)
        out = {}
        for agent in passes:
            labels = []
            for t, (stamp, s) in enumerate(zip(stamps, states[agent])):
                if s is None:
                    labels.append(FrameLabel(stamp, UNKNOWN, UNKNOWN, 0.0))
                else:
                    labels.append(FrameLabel(stamp, s.with_interaction(int(flags[t])).index, int(actions[agent][t]),
                                             float(confidence[agent][t])))
            out[agent] = labels
        return out
