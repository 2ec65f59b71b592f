"""An SA-Net-style state-action network (Soans et al. 2020) in plain torch.

For one agent it looks at a short window of RGB-D frames of the camera that faces
the agent (the whole image, downsampled: the agent, the belt and its bin all show in
it) and predicts, for the window's middle frame, the agent's onion location, its
end-effector location and its action. A frame encoder (four strided convolutions)
feeds a convolutional GRU that runs over the window; three heads read its last
state. The window is centred on the frame it labels (offline labelling sees a little
of the future, as an annotator scrubbing a video does). The prediction factor (bad /
good / unknown) is not learned here: it comes from the detector's class of the onion
the agent handles, and the interaction flag from both agents' states
(`labelers.sorting.sanet_labeler`).

Measured on this machine's two cores (NOTES.md): a 3D ResNet is far too slow, a
ConvGRU of ~60k parameters learns a toy action task in minutes; this one has ~90k.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from hrcdata.config import Range, check_knobs, knob, positive
from hrcdata.labelers.sorting.task import mdp

ACTIONS, EEF_LOCATIONS, ONION_LOCATIONS = mdp.ACTIONS, mdp.EEF_LOCATIONS, mdp.ONION_LOCATIONS

HEADS = {"onion": len(ONION_LOCATIONS), "eef": len(EEF_LOCATIONS), "action": len(ACTIONS)}
WEIGHTS_FORMAT = "hrcdata.sanet/1"


@dataclass(frozen=True)
class SANetConfig:
    """Input size, architecture and training settings (their defaults are the only ones)."""

    window: int = knob(8, "frames in a window (centred on the frame labelled)", Range(1, 32, integer=True))
    height: int = knob(60, "input height after downsampling", Range(16, 480, integer=True), unit="px")
    width: int = knob(80, "input width after downsampling", Range(16, 640, integer=True), unit="px")
    channels: int = knob(32, "feature channels of the encoder and the ConvGRU", Range(4, 256, integer=True))
    epochs: int = knob(12, "passes over the training windows", Range(1, 1000, integer=True))
    batch: int = knob(32, "windows per gradient step", Range(1, 1024, integer=True))
    lr: float = knob(3e-3, "Adam learning rate", positive())
    weight_decay: float = knob(1e-4, "AdamW weight decay", Range(0.0))
    augment: bool = knob(True, "lighting, noise, blur and shift augmentation while training")
    seed: int = knob(0, "seed of initialisation, sampling and augmentation", Range(0, integer=True))

    def __post_init__(self):
        check_knobs(self)


class ConvGRUCell(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.gates = nn.Conv2d(2 * channels, 2 * channels, 3, padding=1)
        self.candidate = nn.Conv2d(2 * channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        z, r = torch.sigmoid(self.gates(torch.cat([x, h], dim=1))).chunk(2, dim=1)
        n = torch.tanh(self.candidate(torch.cat([x, r * h], dim=1)))
        return (1 - z) * h + z * n


class SANet(nn.Module):
    """[B, T, 4, H, W] windows (RGB and depth, normalised) -> logits per head."""

    def __init__(self, channels: int = 32):
        super().__init__()
        c = channels

        def block(i, o):
            return nn.Sequential(nn.Conv2d(i, o, 3, stride=2, padding=1), nn.BatchNorm2d(o), nn.ReLU(inplace=True))

        self.encoder = nn.Sequential(block(4, 16), block(16, c), block(c, c), block(c, c))
        self.gru = ConvGRUCell(c)
        self.heads = nn.ModuleDict({name: nn.Sequential(nn.Linear(2 * c, 64), nn.ReLU(inplace=True), nn.Linear(64, n))
                                    for name, n in HEADS.items()})

    def forward(self, windows: torch.Tensor) -> dict[str, torch.Tensor]:
        b, t = windows.shape[:2]
        features = self.encoder(windows.flatten(0, 1))
        features = features.view(b, t, *features.shape[1:])
        h = torch.zeros_like(features[:, 0])
        for k in range(t):
            h = self.gru(features[:, k], h)
        pooled = torch.cat([h.mean(dim=(2, 3)), h.amax(dim=(2, 3))], dim=1)
        return {name: head(pooled) for name, head in self.heads.items()}


def prepare_frames(colors: np.ndarray, depths_m: np.ndarray, config: SANetConfig) -> np.ndarray:
    """[N, H, W, 3] uint8 colour and [N, H, W] metres (NaN none) -> [N, 4, h, w] float16
    inputs: RGB / 255 and depth / 4 m (0 where none), downsampled by area."""
    import cv2

    out = np.empty((len(colors), 4, config.height, config.width), dtype=np.float16)
    size = (config.width, config.height)
    for i, (color, depth) in enumerate(zip(colors, depths_m)):
        small = cv2.resize(color, size, interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        d = np.nan_to_num(np.asarray(depth, dtype=np.float32), nan=0.0) / 4.0
        out[i, :3] = small.transpose(2, 0, 1)
        out[i, 3] = cv2.resize(d, size, interpolation=cv2.INTER_AREA)
    return out


def window_indices(n: int, centre: np.ndarray, window: int) -> np.ndarray:
    """[len(centre), window] frame indices of windows centred on `centre` (clamped at the ends)."""
    offsets = np.arange(window) - window // 2
    return np.clip(centre[:, None] + offsets[None, :], 0, n - 1)


def save_weights(path, models: dict[str, SANet], config: SANetConfig, metrics: dict,
                 cameras: dict[str, str], step_models: dict | None = None) -> None:
    """One network per agent (each looks through its own camera) in one file, with each
    agent's step model (`labelers.sorting.decoding`, as its to_dict) when given."""
    from hrcdata.fileio import write_weights_document

    doc = {"format": WEIGHTS_FORMAT, "config": asdict(config), "cameras": dict(cameras),
           "state_dicts": {agent: m.state_dict() for agent, m in models.items()}, "metrics": metrics}
    if step_models:
        doc["step_models"] = step_models
    write_weights_document(path, doc)


def load_weights(path) -> tuple[dict[str, SANet], SANetConfig, dict]:
    from hrcdata.errors import BadInputError
    from hrcdata.fileio import read_weights_document

    doc = read_weights_document(path, WEIGHTS_FORMAT, "labeler weights", "hrcdata labeler train")
    try:
        config = SANetConfig(**doc["config"])
        models = {}
        for agent, state in doc["state_dicts"].items():
            models[agent] = SANet(config.channels)
            models[agent].load_state_dict(state)
            models[agent].eval()
    except (KeyError, TypeError, RuntimeError) as err:
        raise BadInputError(f"{path}: weights do not fit the network ({' '.join(str(err).split())[:200]})") from None
    return models, config, {"metrics": doc.get("metrics", {}), "cameras": doc.get("cameras", {}),
                            "step_models": doc.get("step_models", {})}
