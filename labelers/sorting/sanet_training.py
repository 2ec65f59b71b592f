"""Training data and training of the SA-Net-style labeler from recordings with ground truth.

`collect_clips(recordings, config)` reads, per agent, the frames of the camera facing
it (downsampled, `sanet.prepare_frames`) and, from /groundtruth/agents at the same
stamps, the agent's instantaneous (observed) onion location, end-effector location
and action: the labels of a frame. `train_sanet` fits the network on windows centred
on every frame (windows never cross episodes), with augmentation, and reports per-head
accuracy on the held-out episodes.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from hrcdata.errors import BadInputError
from hrcdata.labelers.sorting.sanet import HEADS, SANet, SANetConfig, prepare_frames, window_indices
from hrcdata.labelers.sorting.task import mdp

decode_state = mdp.decode_state

@dataclass
class ClipSet:
    """One agent's frames and labels, episode after episode."""

    inputs: np.ndarray                 # [N, 4, h, w] float16
    targets: dict[str, np.ndarray]     # head -> [N] int64
    episode: np.ndarray                # [N] episode number of each frame
    stamps: np.ndarray                 # [N] int64

    def windows(self, centres: np.ndarray, window: int) -> np.ndarray:
        """[len(centres), window] indices, each window kept inside its centre's episode."""
        idx = window_indices(len(self.episode), centres, window)
        same = self.episode[idx] == self.episode[centres][:, None]
        return np.where(same, idx, centres[:, None])


def read_agent_frames(path, camera: str, config: SANetConfig, with_truth: bool, agent: str):
    """(inputs [N, 4, h, w], stamps [N], truth per frame or None) of one recording."""
    from hrcdata.recording import Recording

    colors, depths, stamps = [], [], []
    with Recording(path) as rec:
        if camera not in rec.camera_names:
            raise BadInputError(f"{path}: no camera {camera!r} facing the {agent} (cameras: {', '.join(rec.camera_names)}); "
                                f"pass --camera {agent}=NAME")
        for synced in rec.frames():
            frame = synced[camera]
            colors.append(frame.color)
            depths.append(frame.depth_m)
            stamps.append(frame.stamp_ns)
        truth = None
        if with_truth:
            if "agents" not in rec.groundtruth_keys():
                raise BadInputError(f"{path}: no /groundtruth/agents to train or evaluate a labeler on")
            by_stamp = {m.stamp_ns: m.data[agent] for m in rec.groundtruth(["agents"])}
            truth = [by_stamp.get(s) for s in stamps]
    if not colors:
        raise BadInputError(f"{path}: no synchronised frames to label")
    return prepare_frames(np.stack(colors), np.stack(depths), config), np.asarray(stamps, np.int64), truth


def collect_clips(recordings, agent: str, config: SANetConfig, camera: str | None = None) -> ClipSet:
    if camera is None:  # the camera facing the agent in the sorting cell (a real rig passes its own)
        from hrcdata.rigs import default_rig
        camera = default_rig().facing()[agent]
    inputs, targets, episodes, stamps = [], {k: [] for k in HEADS}, [], []
    for k, path in enumerate(recordings):
        x, s, truth = read_agent_frames(path, camera, config, True, agent)
        keep = np.array([t is not None for t in truth])
        if not keep.any():
            raise BadInputError(f"{path}: its ground truth does not meet the camera frames' stamps")
        inputs.append(x[keep])
        stamps.append(s[keep])
        episodes.append(np.full(int(keep.sum()), k))
        for t in (t for t in truth if t is not None):
            state = decode_state(t["observed_state_index"])
            targets["onion"].append(state.onion)
            targets["eef"].append(state.eef)
            targets["action"].append(t["action_index"])
    return ClipSet(np.concatenate(inputs), {k: np.asarray(v, np.int64) for k, v in targets.items()},
                   np.concatenate(episodes), np.concatenate(stamps))


def augment(batch: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Per window: brightness and contrast of the colour, sensor noise, a shift of up to
    3 px, and depth holes; the same for every frame of a window (one camera)."""
    b = batch.shape[0]
    gain = 0.7 + 0.6 * torch.rand(b, 1, 1, 1, 1, generator=generator)
    bias = 0.1 * (torch.rand(b, 1, 1, 1, 1, generator=generator) - 0.5)
    out = batch.clone()
    out[:, :, :3] = (out[:, :, :3] * gain + bias).clamp(0, 1)
    out = out + 0.02 * torch.randn(out.shape, generator=generator)
    holes = torch.rand(b, 1, 1, *out.shape[-2:], generator=generator) < 0.05
    out[:, :, 3:4] = out[:, :, 3:4].masked_fill(holes, 0.0)
    dy, dx = (int(v) for v in torch.randint(-3, 4, (2,), generator=generator))
    return torch.roll(out, shifts=(dy, dx), dims=(-2, -1))


def _batches(clips: ClipSet, centres: np.ndarray, config: SANetConfig, rng: np.random.Generator, shuffle: bool):
    order = rng.permutation(centres) if shuffle else centres
    for start in range(0, len(order), config.batch):
        c = order[start:start + config.batch]
        x = torch.from_numpy(clips.inputs[clips.windows(c, config.window)].astype(np.float32))
        y = {k: torch.from_numpy(v[c]) for k, v in clips.targets.items()}
        yield x, y


def evaluate(model: SANet, clips: ClipSet, centres: np.ndarray, config: SANetConfig) -> dict[str, float]:
    """Accuracy per head on the windows centred on `centres`."""
    model.eval()
    hits = {k: 0 for k in HEADS}
    with torch.no_grad():
        for x, y in _batches(clips, centres, config, np.random.default_rng(0), shuffle=False):
            out = model(x)
            for k in HEADS:
                hits[k] += int((out[k].argmax(dim=1) == y[k]).sum())
    return {k: hits[k] / max(1, len(centres)) for k in HEADS}


def train_sanet(train: ClipSet, config: SANetConfig, held_out: ClipSet | None = None,
                progress: bool = True) -> tuple[SANet, dict]:
    """Fit the network; returns it and metrics (training time, held-out accuracy per head)."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    model = SANet(config.channels)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps = config.epochs * int(np.ceil(len(train.episode) / config.batch))
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=config.lr, total_steps=max(1, steps))
    # Rare actions (Inspect, the placements) weigh as much as the frequent ones.
    weights = {k: torch.tensor(_balanced(v, HEADS[k]), dtype=torch.float32) for k, v in train.targets.items()}
    losses = {k: nn.CrossEntropyLoss(weight=weights[k]) for k in HEADS}
    centres = np.arange(len(train.episode))
    t0 = time.perf_counter()
    for epoch in range(config.epochs):
        model.train()
        total, seen = 0.0, 0
        for x, y in _batches(train, centres, config, rng, shuffle=True):
            if config.augment:
                x = augment(x, generator)
            out = model(x)
            loss = sum(losses[k](out[k], y[k]) for k in HEADS)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            total += float(loss.detach()) * len(x)
            seen += len(x)
        if progress:
            line = f"epoch {epoch + 1}/{config.epochs}: loss {total / max(1, seen):.3f}"
            if held_out is not None and (epoch + 1 == config.epochs or (epoch + 1) % 4 == 0):
                acc = evaluate(model, held_out, np.arange(len(held_out.episode)), config)
                line += "  held-out " + ", ".join(f"{k} {v:.3f}" for k, v in acc.items())
            print(f"{line} ({time.perf_counter() - t0:.0f}s)", file=sys.stderr, flush=True)
    metrics = {"train_seconds": round(time.perf_counter() - t0, 1), "train_frames": int(len(train.episode))}
    if held_out is not None:
        metrics["held_out"] = evaluate(model, held_out, np.arange(len(held_out.episode)), config)
        metrics["held_out_frames"] = int(len(held_out.episode))
    model.eval()
    return model, metrics


def _balanced(labels: np.ndarray, n: int) -> np.ndarray:
    counts = np.bincount(labels, minlength=n).astype(float)
    w = np.where(counts > 0, counts.sum() / np.maximum(counts, 1) / n, 0.0)
    return np.sqrt(w)  # square root: balanced, without making a handful of frames dominate


def estimate_step_models(recordings, agents=("robot", "human")) -> dict[str, dict]:
    """Each agent's `decoding.StepModel` (as a dict) from the recordings' /groundtruth/agents
    (one per rendered tick, i.e. per camera frame): how its decisions look and last,
    frame by frame; the robot's with its gripper per action where every recording has
    the gripper's joints on /joint_states, and with how often an onion it may take is in
    its reach per action (from /groundtruth/objects; an onion put back on the belt is
    taken by no hand again, and perception leaves it out too: `rules.returned_onions`)."""
    from hrcdata.labelers.sorting.decoding import estimate_step_model
    from hrcdata.perception.proprioception import robot_gripping
    from hrcdata.labelers.sorting.truth import truth_onion_points
    from hrcdata.labelers.sorting.reach import onions_in_reach
    from hrcdata.recording import Recording

    episodes = {agent: [] for agent in agents}
    grips: list = []   # the robot's gripper per truth frame, per recording (None: no gripper joints)
    # the true positions of the onions a hand may still take (not those put back on the
    # belt), per truth frame, per recording (None: not known)
    onions: list = []
    for path in recordings:
        with Recording(path) as rec:
            keys = rec.groundtruth_keys()
            if "agents" not in keys:
                raise BadInputError(f"{path}: no /groundtruth/agents to estimate the step model from")
            messages = sorted(rec.groundtruth(["agents"]), key=lambda m: m.stamp_ns)
            grips.append(robot_gripping(rec, [m.stamp_ns for m in messages]))
            objects = {m.stamp_ns: m.data for m in rec.groundtruth(["objects"])} if "objects" in keys else {}
        onions.append([truth_onion_points(objects[m.stamp_ns], returned=False) if m.stamp_ns in objects else None
                       for m in messages])
        for agent in agents:
            episodes[agent].append([m.data[agent] for m in messages])
    robot_grips = None if any(g is None for g in grips) else grips
    # The reach only for the robot: it is the one that waits at home for the other
    # (`protocol.robot_yields`), which the reach tells from looking; the human never waits.
    return {agent: estimate_step_model(frames, agent, gripping=robot_grips if agent == "robot" else None,
                                       reach=[onions_in_reach(points, agent) for points in onions]
                                       if agent == "robot" else None).to_dict()
            for agent, frames in episodes.items()}
