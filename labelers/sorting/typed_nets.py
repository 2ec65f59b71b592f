"""The typed labels' learned classifiers (issue 32 s. 3: the labeler learns the new
classes): the human's thumbs gesture from the glove's crop, the robot's SpeedUp /
SlowDown signal from a window of its arm joint velocities. Plain torch, trained on typed
recordings with ground truth (`labelers.sorting.typed_training`, `hrcdata labeler
train-typed`); the shipped weights are `labelers/weights/typed.pt`.

`GestureNet`: per frame of the camera facing the human, the glove's largest colour blob
(`ClassicalDetector.glove_mask`, as the rules read it) is cropped square about its box
centre, `CROP_MARGIN` times its longer side, and resized to `CROP_PX`; its RGB and its
mask are the four input channels. Three convolutions and a linear head say NONE (no
gesture pose), UP (a fist, thumb up) or DOWN. It sees what the shape rule
(`labelers.sorting.typed.thumb_direction`) reads, the thumb's rows, and also the glove's
shading and the fist's roll (palm up for ThumbsUp, down for ThumbsDown), which show where
the fingers round a held onion hide the thumb.

`SignalNet`: per frame, the arm's joint velocities over `SIGNAL_WINDOW` frames centred
on it (zeros past the ends), two 1-D convolutions and a linear head: NONE, UP (SpeedUp:
the gripper turned out one way and back, the arm still) or DOWN (SlowDown). The frames'
classes become events (`signal_events`): a run of signal frames, gaps of a frame bridged,
of at least `MIN_SIGNAL_FRAMES` frames, in its majority direction. The window is in
frames, so the weights know the frame rate they were trained at and refuse a recording
whose rate differs by more than `RATE_TOLERANCE` (`check_rate`), and the number of arm
joints (`check_joints`).

Both give the labels of `labelers.sorting.typed` (UP, DOWN, NONE), which the rest of the
typed labelling (the gesture stays, the robot's modes) reads unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from hrcdata.errors import BadInputError
from hrcdata.labelers.sorting.typed import DOWN, NONE, UP

WEIGHTS_FORMAT = "hrcdata.typed-labeler/1"
SHIPPED_WEIGHTS = Path(__file__).resolve().parent.parent / "weights" / "typed.pt"
CLASSES = (NONE, UP, DOWN)             # the networks' output index -> the typed label
CROP_PX = 24
CROP_MARGIN = 1.5
SIGNAL_WINDOW = 9
MIN_SIGNAL_FRAMES = 3
RATE_TOLERANCE = 0.25                 # a recording's frame rate may differ this much from the training one


def glove_crop(color: np.ndarray, mask: np.ndarray, box) -> np.ndarray:
    """[4, CROP_PX, CROP_PX] float32: RGB in [0, 1] and the blob's mask (uint8/bool
    [h, w], 1 on the blob) cropped about `box` = (x, y, w, h) (module docstring); the
    crop may run past the image (zeros there)."""
    import cv2

    x, y, w, h = (int(v) for v in box)
    side = max(int(round(max(w, h) * CROP_MARGIN)), 4)
    x0, y0 = int(round(x + w / 2 - side / 2)), int(round(y + h / 2 - side / 2))
    rgb = np.zeros((side, side, 3), np.uint8)
    m = np.zeros((side, side), np.uint8)
    H, W = mask.shape
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + side, W), min(y0 + side, H)
    if sx1 > sx0 and sy1 > sy0:
        rgb[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = color[sy0:sy1, sx0:sx1]
        m[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = mask[sy0:sy1, sx0:sx1] > 0
    rgb = cv2.resize(rgb, (CROP_PX, CROP_PX), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    m = cv2.resize(m.astype(np.float32), (CROP_PX, CROP_PX), interpolation=cv2.INTER_AREA)
    return np.concatenate([rgb.transpose(2, 0, 1), m[None]], axis=0)


class GestureNet(nn.Module):
    """NONE / UP / DOWN logits of glove crops [N, 4, CROP_PX, CROP_PX]."""

    def __init__(self, channels: int = 16):
        super().__init__()
        c = channels
        self.features = nn.Sequential(
            nn.Conv2d(4, c, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c, 2 * c, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(2 * c, 2 * c, 3, padding=1), nn.ReLU(), nn.AdaptiveAvgPool2d(1))
        self.head = nn.Linear(2 * c, len(CLASSES))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x).flatten(1))


def signal_windows(velocities: np.ndarray, window: int = SIGNAL_WINDOW) -> np.ndarray:
    """[n, J, window] float32: each frame's window of arm joint velocities [n, J]
    centred on it, zeros past the ends."""
    v = np.asarray(velocities, np.float32)
    half = window // 2
    padded = np.concatenate([np.zeros((half, v.shape[1]), np.float32), v, np.zeros((half, v.shape[1]), np.float32)])
    idx = np.arange(len(v))[:, None] + np.arange(window)[None, :]
    return padded[idx].transpose(0, 2, 1).copy()


class SignalNet(nn.Module):
    """NONE / UP / DOWN logits of joint-velocity windows [N, J, window]."""

    def __init__(self, joints: int, window: int = SIGNAL_WINDOW, channels: int = 16):
        super().__init__()
        self.window = window
        self.net = nn.Sequential(
            nn.Conv1d(joints, channels, 3, padding=1), nn.ReLU(),
            nn.Conv1d(channels, channels, 3, padding=1), nn.ReLU(),
            nn.Flatten(), nn.Linear(channels * window, len(CLASSES)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def predict_indices(model: nn.Module, inputs: np.ndarray, batch: int = 512) -> np.ndarray:
    """[N] the model's most probable class (an index into CLASSES) of each input."""
    if len(inputs) == 0:
        return np.zeros(0, np.int64)
    out = []
    with torch.no_grad():
        for k in range(0, len(inputs), batch):
            out.append(model(torch.from_numpy(np.ascontiguousarray(inputs[k:k + batch]))).argmax(1).numpy())
    return np.concatenate(out)


def _classes(model: nn.Module, inputs: np.ndarray) -> np.ndarray:
    """[N] the typed labels (UP / DOWN / NONE) the model gives `inputs`."""
    return np.asarray(CLASSES, np.int64)[predict_indices(model, inputs)]


@dataclass
class TypedNets:
    """Both classifiers, with what they were trained on (`joints`, `fps`, `metrics`)."""

    gesture: GestureNet
    signal: SignalNet
    joints: int
    fps: float
    metrics: dict = field(default_factory=dict)
    source: str = ""

    def gestures(self, crops: np.ndarray) -> np.ndarray:
        """[N] UP / DOWN / NONE of glove crops [N, 4, CROP_PX, CROP_PX]."""
        return _classes(self.gesture, crops)

    def check_joints(self, joints: int, where) -> None:
        if joints != self.joints:
            raise BadInputError(f"{where}: the robot's arm has {joints} joints in /joint_states but the typed labeler "
                                f"{self.source} was trained on an arm of {self.joints}; train one on this rig's "
                                f"recordings with `hrcdata labeler train-typed`")

    def check_rate(self, fps: float, where) -> None:
        if abs(fps - self.fps) > RATE_TOLERANCE * self.fps:
            raise BadInputError(f"{where}: its cameras run at {fps:.1f} Hz but the typed labeler {self.source} reads "
                                f"signals in windows of frames at {self.fps:.1f} Hz; train one at this rate with "
                                f"`hrcdata labeler train-typed`")

    def signal_frames(self, velocities: np.ndarray, fps: float, where="recording") -> np.ndarray:
        """[n] UP (SpeedUp), DOWN (SlowDown) or NONE per frame of arm joint velocities
        [n, J]: the network's classes as events (`signal_events`)."""
        self.check_joints(velocities.shape[1], where)
        self.check_rate(fps, where)
        return signal_events(_classes(self.signal, signal_windows(velocities, self.signal.window)))


def signal_events(frames: np.ndarray, max_gap: int = 1, min_frames: int = MIN_SIGNAL_FRAMES) -> np.ndarray:
    """Per-frame signal classes [n] as events: runs of signal frames (either direction)
    with gaps of up to `max_gap` frames joined into one, of at least `min_frames` frames,
    each in its frames' majority direction (a turn out and back has two halves whose
    velocities have opposite signs, so a frame's class may flip inside one signal)."""
    frames = np.asarray(frames, np.int64)
    out = np.zeros_like(frames)
    signal = np.flatnonzero(frames != NONE)
    if len(signal) == 0:
        return out
    breaks = np.flatnonzero(np.diff(signal) > max_gap + 1)
    for first, last in zip(np.r_[signal[0], signal[breaks + 1]], np.r_[signal[breaks], signal[-1]]):
        if last - first + 1 < min_frames:
            continue
        ups, downs = int(np.sum(frames[first:last + 1] == UP)), int(np.sum(frames[first:last + 1] == DOWN))
        out[first:last + 1] = UP if ups >= downs else DOWN
    return out


def save_typed_nets(path, nets: TypedNets) -> None:
    from hrcdata.fileio import write_weights_document

    write_weights_document(path, {"format": WEIGHTS_FORMAT, "joints": nets.joints, "fps": nets.fps,
                                  "crop_px": CROP_PX, "window": SIGNAL_WINDOW,
                                  "gesture": nets.gesture.state_dict(), "signal": nets.signal.state_dict(),
                                  "metrics": nets.metrics})


def load_typed_nets(path=None) -> TypedNets:
    """The typed labeler's weights at `path` (None: the shipped ones), or one line."""
    from hrcdata.fileio import read_weights_document

    path = SHIPPED_WEIGHTS if path is None else Path(path)
    doc = read_weights_document(path, WEIGHTS_FORMAT, "typed labeler weights", "hrcdata labeler train-typed")
    try:
        if doc["crop_px"] != CROP_PX or doc["window"] != SIGNAL_WINDOW:
            raise ValueError(f"crop {doc['crop_px']} px and window {doc['window']} frames, this version reads "
                             f"{CROP_PX} and {SIGNAL_WINDOW}")
        joints, fps = int(doc["joints"]), float(doc["fps"])
        gesture, signal = GestureNet(), SignalNet(joints, SIGNAL_WINDOW)
        gesture.load_state_dict(doc["gesture"])
        signal.load_state_dict(doc["signal"])
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise BadInputError(f"{path}: typed labeler weights do not fit the networks "
                            f"({' '.join(str(err).split())[:200]})") from None
    gesture.eval()
    signal.eval()
    return TypedNets(gesture, signal, joints, fps, doc.get("metrics", {}), str(path))
