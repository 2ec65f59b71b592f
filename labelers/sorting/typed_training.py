"""Training data and training of the typed labels' classifiers
(`labelers.sorting.typed_nets`) from typed recordings with ground truth.

`read_examples(path)`: per frame of the camera facing the human, the glove crop and,
from /groundtruth/agents at the same stamp, its class: UP / DOWN while the human holds
its ThumbsUp / ThumbsDown pose (`gesture_shown`), NONE where it makes no gesture; frames
of a gesture's rise and fall (the pose not yet held) are left out, neither class. Per
frame, the robot's arm joint velocities (/joint_states) and its class: UP / DOWN while
its action is SpeedUp / SlowDown, NONE otherwise. The signal names are the recording's
own (its `hrcdata.typed` record's "signals", up first). Beside each example, the rule's
label of the same input (`labelers.sorting.typed`: `thumb_direction`, `signal_frames`),
so the held-out metrics hold the rules' figures on the same frames.

`train_typed_nets(training, held_out)`: both sets read and checked first (every class
present, one frame rate, one arm), then both networks, class-balanced sampling (the
gestures are a few percent of the frames), light augmentation (gain and noise on the
crops, which are rolled by up to 2 px; gain and noise on the velocities), AdamW; the
metrics per class on the held-out recordings, the networks' and the rules' on the same
frames, the signal network's as extract uses it (its frames' classes made events per
recording, `typed_nets.signal_events`, as the rule's are).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from hrcdata.errors import BadInputError
from hrcdata.labelers.sorting import typed as rules
from hrcdata.labelers.sorting.typed_nets import (CLASSES, CROP_PX, GestureNet, SignalNet, TypedNets, glove_crop,
                                                 predict_indices, signal_events, signal_windows)

IGNORED = -1
NAMES = {rules.UP: "up", rules.DOWN: "down", rules.NONE: "none"}
GESTURE_NAMES = {rules.UP: "ThumbsUp", rules.DOWN: "ThumbsDown", rules.NONE: "no gesture"}
SIGNAL_NAMES = {rules.UP: "SpeedUp", rules.DOWN: "SlowDown", rules.NONE: "no signal"}


@dataclass
class Examples:
    """Inputs, classes (index into CLASSES, IGNORED left out) and the rule's class, per recording."""

    inputs: np.ndarray
    classes: np.ndarray
    rule: np.ndarray
    episode: np.ndarray

    def split(self, episodes: int) -> tuple["Examples", "Examples"]:
        """(the examples of the first `episodes` episodes, the rest's)."""
        first = self.episode < episodes
        return tuple(Examples(*(getattr(self, k)[m] for k in ("inputs", "classes", "rule", "episode")))
                     for m in (first, ~first))

    @staticmethod
    def join(parts: list["Examples"]) -> "Examples":
        return Examples(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("inputs", "classes", "rule",
                                                                                    "episode")))


def _class_index(label: int) -> int:
    return CLASSES.index(label)


def read_examples(path, episode: int = 0, min_area_px: int = 12) -> tuple[Examples, Examples, float]:
    """(gesture examples, signal examples, frame rate) of one typed recording with ground
    truth (module docstring)."""
    from hrcdata.detectors.classical import ClassicalDetector
    from hrcdata.recording import Recording
    from hrcdata.rigs.resolve import resolve_rig

    detector = ClassicalDetector()
    with Recording(path) as rec:
        record = rules.typed_record(rec, path)
        try:
            signals = json.loads(record["signals"])
            names = {agent: dict(zip(signals[agent], (rules.UP, rules.DOWN))) for agent in ("human", "robot")}
        except (KeyError, ValueError, TypeError) as err:
            raise BadInputError(f"{path}: the typed record names no signals per agent ({err})") from None
        if "agents" not in rec.groundtruth_keys():
            raise BadInputError(f"{path}: no /groundtruth/agents to train the typed labeler on")
        rig = resolve_rig(rec).spec
        camera = rig.facing().get(record.get("gesture_camera_faces", "human"))
        if camera not in rec.camera_names:
            raise BadInputError(f"{path}: no camera facing the human ({camera!r}; cameras: "
                                f"{', '.join(rec.camera_names)})")
        truth = {m.stamp_ns: m.data for m in rec.groundtruth(["agents"])
                 if isinstance(m.data.get("human"), dict) and isinstance(m.data.get("robot"), dict)}
        crops, g_classes, g_rule, stamps, s_classes = [], [], [], [], []
        for synced in rec.frames():
            frame = synced[camera]
            t = truth.get(frame.stamp_ns)
            if t is None:
                continue
            stamps.append(frame.stamp_ns)
            s_classes.append(_class_index(names["robot"].get(t["robot"].get("gesture"), rules.NONE)))
            human = t["human"]
            gesture = names["human"].get(human.get("gesture"))
            if gesture is None:
                label = _class_index(rules.NONE)
            elif human.get("gesture_shown"):
                label = _class_index(gesture)
            else:
                label = IGNORED
            found = rules.largest_blob(detector.glove_mask(frame.color), min_area_px)
            if found is None:
                continue
            blob, (x, y, w, h) = found
            crops.append(glove_crop(frame.color, blob, (x, y, w, h)))
            g_classes.append(label)
            g_rule.append(_class_index(rules.thumb_direction(blob[y:y + h, x:x + w])))
        if not stamps:
            raise BadInputError(f"{path}: its ground truth does not meet the camera frames' stamps")
        velocities = rules.robot_velocities(rec, stamps, rig)
    if velocities is None:
        raise BadInputError(f"{path}: no /joint_states velocities to train the signal classifier on")
    fps = 1e9 / float(np.median(np.diff(stamps))) if len(stamps) > 1 else 10.0
    s_rule = np.array([_class_index(v) for v in rules.signal_frames(velocities, fps)], np.int64)
    shape = (0, 4, CROP_PX, CROP_PX)  # a recording where the glove never shows has no crops
    gestures = Examples(np.stack(crops) if crops else np.zeros(shape, np.float32),
                        np.asarray(g_classes, np.int64), np.asarray(g_rule, np.int64),
                        np.full(len(crops), episode, np.int64))
    signals = Examples(signal_windows(velocities), np.asarray(s_classes, np.int64), s_rule,
                       np.full(len(stamps), episode, np.int64))
    return gestures, signals, fps


def collect(recordings, progress: bool = False) -> tuple[Examples, Examples, float]:
    """Both example sets of `recordings`, and their common frame rate (one line where the
    recordings' rates or arms differ: the signal windows are in frames of one arm's joints)."""
    gestures, signals, rates = [], [], []
    for k, path in enumerate(recordings):
        if progress:
            print(f"typed labeler: reading {path} ...", file=sys.stderr)
        g, s, fps = read_examples(path, k)
        if signals and s.inputs.shape[1] != signals[0].inputs.shape[1]:
            raise BadInputError(f"{path}: its arm has {s.inputs.shape[1]} joints in /joint_states, "
                                f"{recordings[0]}'s {signals[0].inputs.shape[1]}: train on recordings of one arm")
        gestures.append(g)
        signals.append(s)
        rates.append(fps)
    if max(rates) - min(rates) > 0.05 * max(rates):
        raise BadInputError(f"the recordings' frame rates differ ({min(rates):.1f}-{max(rates):.1f} Hz); the "
                            f"signal windows are in frames: train on recordings of one rate")
    return Examples.join(gestures), Examples.join(signals), float(np.median(rates))


def check_classes(data: Examples, network: str, names: dict[int, str]) -> None:
    """One line where the training frames lack a class of `network`."""
    counts = np.bincount(data.classes[data.classes != IGNORED], minlength=len(CLASSES))
    missing = [names[CLASSES[c]] for c in np.flatnonzero(counts == 0)]
    if missing:
        raise BadInputError(f"the training recordings hold no frame of {' or '.join(missing)} for the {network} "
                            f"network: record more typed episodes")


def _augment_crops(x: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    n = len(x)
    gain = 0.8 + 0.4 * torch.rand(n, 1, 1, 1, generator=g)
    rgb = (x[:, :3] * gain + 0.02 * torch.randn(x[:, :3].shape, generator=g)).clamp(0, 1)
    x = torch.cat([rgb, x[:, 3:]], 1)
    dx, dy = (int(v) for v in torch.randint(-2, 3, (2,), generator=g))
    return torch.roll(x, shifts=(dy, dx), dims=(2, 3))


def _augment_windows(x: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    gain = 0.85 + 0.3 * torch.rand(len(x), 1, 1, generator=g)
    return x * gain + 0.01 * torch.randn(x.shape, generator=g)


def _fit(model: nn.Module, data: Examples, augment, epochs: int, seed: int, batch: int = 64,
         lr: float = 3e-3, network: str = "typed labeler's", names: dict[int, str] = NAMES) -> None:
    keep = np.flatnonzero(data.classes != IGNORED)
    if len(keep) == 0:
        raise BadInputError("no labelled frames to train on")
    y = data.classes[keep]
    counts = np.bincount(y, minlength=len(CLASSES)).astype(float)
    check_classes(data, network, names)
    p = (1.0 / counts)[y]
    p /= p.sum()
    rng = np.random.default_rng(seed)
    g = torch.Generator().manual_seed(seed)
    optimiser = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    loss_fn = nn.CrossEntropyLoss()
    model.train()
    for _ in range(epochs):
        order = rng.choice(len(keep), size=len(keep), p=p)
        for k in range(0, len(order), batch):
            idx = keep[order[k:k + batch]]
            x = augment(torch.from_numpy(data.inputs[idx]), g)
            loss = loss_fn(model(x), torch.from_numpy(data.classes[idx]))
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    model.eval()


def class_metrics(predicted: np.ndarray, classes: np.ndarray) -> dict:
    """Frame accuracy and, per class (by its typed label), recall and precision on the
    labelled frames."""
    keep = classes != IGNORED
    pred, true = predicted[keep], classes[keep]
    out = {"frames": int(keep.sum()), "accuracy": round(float(np.mean(pred == true)), 4) if keep.any() else None}
    for c, label in enumerate(CLASSES):
        name = NAMES[label]
        tp = int(np.sum((pred == c) & (true == c)))
        out[name] = {"frames": int(np.sum(true == c)),
                     "recall": round(tp / max(int(np.sum(true == c)), 1), 4),
                     "precision": round(tp / int(np.sum(pred == c)), 4) if np.any(pred == c) else None}
    return out


def signal_event_indices(model: nn.Module, data: Examples) -> np.ndarray:
    """[N] class indices of the signal network as extract uses it: each recording's frame
    classes made events (`signal_events`)."""
    labels = np.asarray(CLASSES, np.int64)[predict_indices(model, data.inputs)]
    for episode in np.unique(data.episode):
        rows = data.episode == episode
        labels[rows] = signal_events(labels[rows])
    return np.array([CLASSES.index(int(v)) for v in labels], np.int64)


def train_typed_nets(training, held_out=(), epochs: int = 15, seed: int = 0, progress: bool = False) -> TypedNets:
    """Both classifiers trained on the typed recordings `training`, measured on `held_out`
    (module docstring); the metrics say on which. Both sets are read and checked before
    any training."""
    t0 = time.perf_counter()
    torch.manual_seed(seed)
    # One read, one check of rate and arm for both sets; episodes past the training ones are held out.
    every_gesture, every_signal, fps = collect([*training, *held_out], progress)
    (gestures, g), (signals, s) = (data.split(len(training)) for data in (every_gesture, every_signal))
    check_classes(gestures, "gesture", GESTURE_NAMES)
    check_classes(signals, "signal", SIGNAL_NAMES)
    joints = signals.inputs.shape[1]
    gesture, signal = GestureNet(), SignalNet(joints)
    _fit(gesture, gestures, _augment_crops, epochs, seed, network="gesture", names=GESTURE_NAMES)
    _fit(signal, signals, _augment_windows, epochs, seed + 1, network="signal", names=SIGNAL_NAMES)
    metrics = {"training_recordings": [str(p) for p in training], "held_out_recordings": [str(p) for p in held_out],
               "training_frames": {"gesture": int(np.sum(gestures.classes != IGNORED)), "signal": len(signals.classes)},
               "epochs": epochs, "seed": seed}
    if held_out:
        metrics["held_out"] = {"gesture": class_metrics(predict_indices(gesture, g.inputs), g.classes),
                               "gesture_rule": class_metrics(g.rule, g.classes),
                               "signal": class_metrics(signal_event_indices(signal, s), s.classes),
                               "signal_frames": class_metrics(predict_indices(signal, s.inputs), s.classes),
                               "signal_rule": class_metrics(s.rule, s.classes)}
    metrics["train_seconds"] = round(time.perf_counter() - t0, 1)
    return TypedNets(gesture, signal, int(joints), fps, metrics)
