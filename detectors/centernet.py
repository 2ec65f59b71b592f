"""A CenterNet-style detector (Zhou et al. 2019, "Objects as Points") in plain torch.

The network maps an RGB image (optionally downscaled by `input_scale`) to three maps
at 1/4 of its resolution (`STRIDE`): a heatmap per class (sigmoid; a peak at each
object's centre), the box size (w, h in output cells) and the sub-cell offset of the
centre. The backbone is four strided stages of 3 x 3 convolutions (widths w, 2w, 4w,
4w at 1/2 ... 1/16) with a small feature pyramid back up to 1/4, so the 1/4 map sees
~100 px of context: enough for a 20-40 px onion and the glove beside a hand; the three
heads share one hidden 3 x 3 layer. Width and input scale were picked by measurement
(BENCHMARKS.md, "Detection"): the network must keep up with the renderer on one core.

Decoding (`decode`): the onion classes (good, blemished) share one peak per location
(the larger of their two heatmaps, labelled by it), so an onion is never reported
twice with both labels; a peak is a cell equal to the 3 x 3 max-pool of its group's
heatmap (the max-pool NMS of CenterNet), the `max_detections` best above the score
threshold are kept.

Coordinates: inside this module boxes are in pixel-edge coordinates (pixel i covers
[i, i + 1)), which scale with the image; `Detection` boxes are in the intrinsics'
convention (pixel centres at integers), 0.5 px less.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from hrcdata.config import Range, check_knobs, knob
from hrcdata.detectors.base import LABELS, ONION_LABELS, Detection
from hrcdata.errors import BadInputError

STRIDE = 4
WEIGHTS_FORMAT = "hrcdata.centernet/1"
# Classes that share a peak (one object, one label): the onions; the glove alone.
CLASS_GROUPS = (tuple(LABELS.index(n) for n in ONION_LABELS), (LABELS.index("glove"),))
_PAD = 16  # the input is padded to a multiple of the coarsest stage's stride


@dataclass(frozen=True)
class CenterNetConfig:
    """Architecture and input size (what inference needs to rebuild the network)."""

    channels: int = knob(8, "channels of the first stage (2x, 4x, 4x in the next ones)", Range(4, 128, integer=True))
    input_scale: float = knob(1.0, "scale the image is resized by before the network (0.5: 640x480 -> 320x240)",
                              Range(0.1, 1.0))
    head_channels: int = knob(16, "channels of the heads' shared hidden layer", Range(4, 256, integer=True))

    def __post_init__(self):
        check_knobs(self)


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class CenterNet(nn.Module):
    """RGB [B, 3, H, W] in [0, 1] -> (heat logits [B, C, H/4, W/4], size [B, 2, ...], offset [B, 2, ...])."""

    def __init__(self, config: CenterNetConfig, classes: int = len(LABELS)):
        super().__init__()
        w = config.channels
        self.stage2 = _conv(3, w, 2)  # one convolution at 1/2: the costliest resolution
        self.stage4 = nn.Sequential(_conv(w, 2 * w, 2), _conv(2 * w, 2 * w))
        self.stage8 = nn.Sequential(_conv(2 * w, 4 * w, 2), _conv(4 * w, 4 * w))
        self.stage16 = nn.Sequential(_conv(4 * w, 4 * w, 2), _conv(4 * w, 4 * w), _conv(4 * w, 4 * w))
        self.lateral16 = nn.Conv2d(4 * w, 2 * w, 1)
        self.lateral8 = nn.Conv2d(4 * w, 2 * w, 1)
        self.lateral4 = nn.Conv2d(2 * w, 2 * w, 1)
        self.smooth8 = _conv(2 * w, 2 * w)
        self.smooth4 = _conv(2 * w, 2 * w)
        hc = config.head_channels
        # One hidden layer shared by the three heads (at 1/4 each would cost as much as the backbone).
        self.hidden = nn.Sequential(nn.Conv2d(2 * w, hc, 3, padding=1), nn.ReLU(inplace=True))
        self.heat, self.size, self.offset = nn.Conv2d(hc, classes, 1), nn.Conv2d(hc, 2, 1), nn.Conv2d(hc, 2, 1)
        # Start every cell at a prior of 0.1 object (CenterNet's -2.19): the loss does not
        # open with a flood of confident false positives.
        nn.init.constant_(self.heat.bias, -2.19)

    def forward(self, x: torch.Tensor):
        f4 = self.stage4(self.stage2(x))
        f8 = self.stage8(f4)
        f16 = self.stage16(f8)
        p8 = self.smooth8(self.lateral8(f8) + F.interpolate(self.lateral16(f16), size=f8.shape[-2:], mode="nearest"))
        p4 = self.smooth4(self.lateral4(f4) + F.interpolate(p8, size=f4.shape[-2:], mode="nearest"))
        hidden = self.hidden(p4)
        return self.heat(hidden), self.size(hidden), self.offset(hidden)


def image_tensor(color: np.ndarray, input_scale: float) -> torch.Tensor:
    """[1, 3, H', W'] float of an RGB uint8 image resized by input_scale and zero-padded
    to a multiple of 16 at the bottom and right (boxes keep their coordinates)."""
    if input_scale != 1.0:
        h, w = color.shape[:2]
        color = cv2.resize(color, (max(1, round(w * input_scale)), max(1, round(h * input_scale))),
                           interpolation=cv2.INTER_AREA)
    h, w = color.shape[:2]
    ph, pw = -h % _PAD, -w % _PAD
    x = torch.from_numpy(np.ascontiguousarray(color)).permute(2, 0, 1).float().div_(255.0)
    if ph or pw:
        x = F.pad(x, (0, pw, 0, ph))
    return x.unsqueeze(0)


def decode(heat_logits: torch.Tensor, size: torch.Tensor, offset: torch.Tensor, score_threshold: float,
           max_detections: int = 100) -> list[tuple[tuple[float, float, float, float], float, int]]:
    """(box in input pixel-edge coordinates, score, class) of one image's maps
    ([C, h, w], [2, h, w], [2, h, w]), best first (module docstring)."""
    heat = torch.sigmoid(heat_logits)
    out = []
    for group in CLASS_GROUPS:
        scores, which = heat[list(group)].max(dim=0)
        peaks = scores == F.max_pool2d(scores[None, None], 3, stride=1, padding=1)[0, 0]
        candidates = torch.where(peaks & (scores >= score_threshold), scores, torch.zeros_like(scores)).flatten()
        k = min(max_detections, int((candidates > 0).sum()))
        if k == 0:
            continue
        top, index = torch.topk(candidates, k)
        rows, cols = index // scores.shape[1], index % scores.shape[1]
        for s, r, c in zip(top.tolist(), rows.tolist(), cols.tolist()):
            cx = (c + float(offset[0, r, c])) * STRIDE
            cy = (r + float(offset[1, r, c])) * STRIDE
            w, h = max(float(size[0, r, c]), 0.25) * STRIDE, max(float(size[1, r, c]), 0.25) * STRIDE
            out.append(((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), s, group[int(which[r, c])]))
    out.sort(key=lambda d: -d[1])
    return out[:max_detections]


class CenterNetDetector:
    """The learned detector behind the `Detector` interface (depth is not used)."""

    name = "centernet"

    def __init__(self, model: CenterNet, config: CenterNetConfig, score_threshold: float = 0.3,
                 max_detections: int = 100):
        if not 0.0 <= score_threshold <= 1.0:
            raise BadInputError(f"score_threshold must be in [0, 1], got {score_threshold}")
        self.model, self.config = model.eval(), config
        self.score_threshold, self.max_detections = float(score_threshold), int(max_detections)

    def detect(self, color: np.ndarray, depth_m: np.ndarray | None = None) -> list[Detection]:
        if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
            raise ValueError(f"color must be uint8 [H, W, 3], got {color.dtype} {color.shape}")
        h, w = color.shape[:2]
        scale = self.config.input_scale
        sx, sy = max(1, round(w * scale)) / w, max(1, round(h * scale)) / h
        with torch.inference_mode():
            heat, size, offset = self.model(image_tensor(color, scale))
        dets = []
        for (u0, v0, u1, v1), score, cls in decode(heat[0], size[0], offset[0], self.score_threshold,
                                                   self.max_detections):
            # Back to the image's pixel-edge coordinates, clipped, then to pixel centres.
            u0, u1 = max(u0 / sx, 0.0) - 0.5, min(u1 / sx, w) - 0.5
            v0, v1 = max(v0 / sy, 0.0) - 0.5, min(v1 / sy, h) - 0.5
            if u1 > u0 and v1 > v0:
                dets.append(Detection((u0, v0, u1, v1), score, LABELS[cls]))
        return dets


def save_weights(path, model: CenterNet, config: CenterNetConfig, training: dict, metrics: dict, command: str) -> None:
    """Weights, the configs that made them, class names and the training command, in one file."""
    from hrcdata.fileio import write_weights_document

    write_weights_document(path, {"format": WEIGHTS_FORMAT, "config": asdict(config), "training": training,
                                  "labels": list(LABELS), "state_dict": model.state_dict(), "metrics": metrics,
                                  "command": command})


def load_weights(path) -> tuple[CenterNet, CenterNetConfig, dict]:
    from hrcdata.fileio import read_weights_document

    doc = read_weights_document(path, WEIGHTS_FORMAT, "detector weights", "hrcdata detector train")
    if tuple(doc.get("labels", ())) != LABELS:
        raise BadInputError(f"{path}: weights for classes {doc.get('labels')}, this version detects {list(LABELS)}")
    try:
        config = CenterNetConfig(**doc["config"])
        model = CenterNet(config)
        model.load_state_dict(doc["state_dict"])
    except (KeyError, TypeError, RuntimeError, BadInputError) as err:
        raise BadInputError(f"{path}: weights do not fit the network ({' '.join(str(err).split())[:200]})") from None
    model.eval()
    return model, config, {k: doc.get(k) for k in ("training", "metrics", "command")}
