"""A blemish classifier on onion crops: good or blemished, for any detector's onion boxes.

Why a second stage: a visible blemish is a few pixels (median ~5 px across at 640x480,
1-2 px at 320x240) on an onion of 15-40 px. A detector that finds onions on the whole
image at a coarse stride either never learns it (the shipped CenterNet: blemished AP
0.000; its focal loss is dominated by finding onions at all) or guesses; the classical
dark-pixel rule finds about half. Classifying the onion's crop at the image's own
resolution, resized to a fixed `crop` square, puts the blemish in front of a network
whose whole job is that decision (the two-stage design of most inspection systems).

- Crops: each onion box grown by `margin` of its size on every side, cut from the
  colour image (replicating the border), resized to `crop + 2·jitter` px square. The
  network sees the `crop`-px centre (inference) or a random `crop`-px window of it
  (training: the box jitter of a real detector, ± jitter px).
- Network: three conv blocks (3x3 conv, batch norm, ReLU, twice; max pool), widths
  `channels`, 2·`channels`, 4·`channels`, global average pool, one logit of
  P(blemished). Plain torch, ~30k parameters at 16 channels.
- Training: binary cross-entropy weighted by the classes' inverse frequency (about one
  onion in six shows a blemish), AdamW with a one-cycle schedule; augmentation by
  `detectors.training.augment_crop` (lighting, blur, occlusion patches), the random
  window, flips and 90° turns (a blemish has no up), and a JPEG copy of every training
  frame at a quality drawn from 60-95 (`jpeg_copies`). Labels from
  `detectors.labels` (blemished only where the blemish shows in that frame).
- `ClassifiedDetector(detector, classifier)` wraps any `Detector`: every onion
  detection gets the class the classifier gives it, and its score is the detector's
  times the classifier's confidence in that class (so AP ranks uncertain ones last);
  the detector's own score stays as the detection's `objectness`, which is what
  perception gates tracking on (an onion surely there but of uncertain class is still
  tracked).

The shipped weights (`detectors/weights/blemish.pt`, 0.3 MB; since 2026-12-25, trained
on each frame as recorded and on a JPEG copy of it, `jpeg_copies`, so that they serve
compressed recordings: BENCHMARKS.md, "The blemish classifier retrained for JPEG") are
reproduced by (seed 0, one torch thread; 967 s on 2 shared cores; 26,614 crops at both
resolutions, half of them JPEG copies):

    hrcdata record sorting --episodes 2 --seconds 12 --seed 300 --image-transport raw --out train640
    hrcdata record sorting --episodes 2 --seconds 12 --seed 302 --image-transport raw --out train302
    hrcdata record sorting --episodes 3 --seconds 12 --seed 301 --width 320 --height 240 --image-transport raw --out train320
    hrcdata detector train-blemish train640/sorting_300_00{0,1}.mcap train302/sorting_302_00{0,1}.mcap \
        train320/sorting_301_00{0,1}.mcap --held-out train320/sorting_301_002.mcap --epochs 30 --seed 0 --out blemish.pt

(episodes 2 and 3 of seed 300 are the detectors' held-out benchmark, BENCHMARKS.md).
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from hrcdata.config import Range, check_knobs, knob, positive
from hrcdata.detectors.base import ONION_LABELS, Detection, Detector, track_presence
from hrcdata.errors import BadInputError

WEIGHTS_FORMAT = "hrcdata-blemish-classifier-v1"


@dataclass(frozen=True)
class BlemishConfig:
    """The crop geometry and the network's width (stored with the weights)."""

    crop: int = knob(32, "side of the square crop the network sees", Range(8, 256, integer=True), unit="px")
    jitter: int = knob(4, "random shift of the crop window while training (box jitter)", Range(0, 64, integer=True),
                       unit="px")
    margin: float = knob(0.15, "context around the box on each side, as a share of its size", Range(0.0, 1.0))
    channels: int = knob(16, "width of the first conv block (then 2x, 4x)", Range(2, 256, integer=True))

    def __post_init__(self):
        check_knobs(self)


@dataclass(frozen=True)
class BlemishTrainingConfig:
    """Training settings of the classifier (their defaults are the only ones)."""

    epochs: int = knob(20, "passes over the training crops", Range(1, 10000, integer=True))
    batch: int = knob(64, "crops per gradient step", Range(1, 4096, integer=True))
    lr: float = knob(3e-3, "AdamW peak learning rate (one-cycle schedule)", positive())
    weight_decay: float = knob(1e-4, "AdamW weight decay", Range(0.0))
    every: int = knob(1, "use every n-th synchronised frame of a recording", Range(1, 1000, integer=True))
    min_pixels: int = knob(40, "onions with fewer visible pixels are not trained on", Range(0, integer=True), unit="px")
    augment: bool = knob(True, "lighting, blur, occlusion patches, shifts, flips and turns while training")
    jpeg_copies: int = knob(1, "JPEG re-encodings of each training frame whose crops are trained on too (the "
                            "compression a rig's image_transport applies; 0: the frames as recorded only)",
                            Range(0, 8, integer=True))
    jpeg_quality_min: int = knob(60, "lowest JPEG quality of a re-encoding (drawn uniformly up to jpeg_quality_max)",
                                 Range(1, 100, integer=True))
    jpeg_quality_max: int = knob(95, "highest JPEG quality of a re-encoding", Range(1, 100, integer=True))
    threads: int = knob(1, "torch CPU threads", Range(1, 256, integer=True))
    seed: int = knob(0, "seed of initialisation, order and augmentation", Range(0, integer=True))

    def __post_init__(self):
        check_knobs(self)
        if self.jpeg_quality_min > self.jpeg_quality_max:
            raise ValueError(f"jpeg_quality_min {self.jpeg_quality_min} is above jpeg_quality_max {self.jpeg_quality_max}")


class BlemishNet(nn.Module):
    def __init__(self, config: BlemishConfig):
        super().__init__()
        c = config.channels
        layers, cin = [], 3
        for cout in (c, 2 * c, 4 * c):
            layers += [nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                       nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                       nn.MaxPool2d(2)]
            cin = cout
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(cin, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x).mean(dim=(2, 3))).squeeze(1)


def onion_crops(color: np.ndarray, boxes, config: BlemishConfig) -> np.ndarray:
    """[N, S, S, 3] uint8 crops (S = crop + 2·jitter) of `boxes` (u0, v0, u1, v1 pixel
    centres, inclusive, as `Detection`s have them) grown by the margin."""
    import cv2

    side = config.crop + 2 * config.jitter
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    out = np.empty((len(boxes), side, side, 3), np.uint8)
    h, w = color.shape[:2]
    for k, (u0, v0, u1, v1) in enumerate(boxes):
        # Pixel edges, grown by the margin; the window covers the crop plus the jitter band.
        bw, bh = u1 - u0 + 1.0, v1 - v0 + 1.0
        cx, cy = (u0 + u1) / 2.0, (v0 + v1) / 2.0
        half_w = bw * (0.5 + config.margin) * side / config.crop
        half_h = bh * (0.5 + config.margin) * side / config.crop
        x0, x1 = int(np.floor(cx - half_w + 0.5)), int(np.ceil(cx + half_w + 0.5))
        y0, y1 = int(np.floor(cy - half_h + 0.5)), int(np.ceil(cy + half_h + 0.5))
        x1, y1 = max(x1, x0 + 1), max(y1, y0 + 1)
        patch = color[max(y0, 0):min(y1, h), max(x0, 0):min(x1, w)]
        if patch.size == 0:
            out[k] = 0
            continue
        patch = cv2.copyMakeBorder(patch, max(0, -y0), max(0, y1 - h), max(0, -x0), max(0, x1 - w),
                                   cv2.BORDER_REPLICATE)
        shrink = patch.shape[0] > side or patch.shape[1] > side
        out[k] = cv2.resize(patch, (side, side), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return out


def _tensor(crops: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(crops)).permute(0, 3, 1, 2).float().div_(255.0)


@dataclass
class CropSet:
    crops: np.ndarray        # [N, S, S, 3] uint8
    blemished: np.ndarray    # [N] bool

    def __len__(self) -> int:
        return len(self.blemished)


def jpeg_copy(rgb: np.ndarray, quality: int) -> np.ndarray:
    """`rgb` (uint8 [H, W, 3]) as a rig's image_transport would publish it at `quality`:
    encoded as JPEG the way `record` writes colour (`recording.compressed`), decoded back."""
    from hrcdata.recording.compressed import decode_color_jpeg, encode_color_jpeg

    return decode_color_jpeg(encode_color_jpeg(rgb, quality))


def collect_crops(recordings, config: BlemishConfig, training: BlemishTrainingConfig) -> CropSet:
    """Crops of every true onion (at least `min_pixels` visible) of every `every`-th
    frame, and of `jpeg_copies` JPEG re-encodings of that frame at qualities drawn
    (seeded by `seed`) from [jpeg_quality_min, jpeg_quality_max]: JPEG's 8x8 blocks and
    halved chroma blur and displace a blemish of a few pixels, which a classifier that
    saw only raw frames reads as one on a good onion's skin (BENCHMARKS.md, issue 28)."""
    from hrcdata.detectors.labels import CLASS_INDEX, labelled_frames

    crops, labels = [], []
    onion = [CLASS_INDEX[n] for n in ONION_LABELS]
    rng = np.random.default_rng(training.seed)
    for path in recordings:
        n_before = len(labels)
        for lf in labelled_frames(path, every=training.every, min_visible_px=training.min_pixels):
            keep = np.isin(lf.labels.classes, onion) & ~lf.labels.ignore
            if not keep.any():
                continue
            boxes = lf.labels.boxes[keep] + np.array([0.5, 0.5, -0.5, -0.5], np.float32)  # edges -> pixel centres
            blemished = lf.labels.classes[keep] == CLASS_INDEX["onion_blemished"]
            qualities = rng.integers(training.jpeg_quality_min, training.jpeg_quality_max + 1, training.jpeg_copies)
            for color in (lf.color, *(jpeg_copy(lf.color, int(q)) for q in qualities)):
                crops.append(onion_crops(color, boxes, config))
                labels.append(blemished)
        if len(labels) == n_before:
            raise BadInputError(f"{path}: no onion of at least {training.min_pixels} px in any labelled frame")
    return CropSet(np.concatenate(crops), np.concatenate(labels))


def _batch(crops: np.ndarray, config: BlemishConfig, rng: np.random.Generator | None) -> torch.Tensor:
    """The network's input: the centre window, or (rng) augmented random windows."""
    from hrcdata.detectors.training import augment_crop

    j, c = config.jitter, config.crop
    if rng is None:
        return _tensor(crops[:, j:j + c, j:j + c])
    out = np.empty((len(crops), c, c, 3), np.uint8)
    for i, crop in enumerate(crops):
        y, x = rng.integers(0, 2 * j + 1, 2)
        window = augment_crop(np.ascontiguousarray(crop[y:y + c, x:x + c]), rng)
        window = np.rot90(window, int(rng.integers(0, 4)))
        out[i] = window[:, ::-1] if rng.random() < 0.5 else window
    return _tensor(out)


def train_classifier(data: CropSet, config: BlemishConfig, training: BlemishTrainingConfig,
                     progress: bool = True, log=None) -> tuple[BlemishNet, dict]:
    """Fit the classifier; returns it in eval mode and its training record."""
    n_pos = int(data.blemished.sum())
    if len(data) == 0 or n_pos == 0 or n_pos == len(data):
        raise BadInputError(f"need crops of both classes to train on, got {len(data) - n_pos} good and {n_pos} blemished")
    torch.set_num_threads(training.threads)
    torch.manual_seed(training.seed)
    rng = np.random.default_rng(training.seed)
    model = BlemishNet(config)
    optimiser = torch.optim.AdamW(model.parameters(), lr=training.lr, weight_decay=training.weight_decay)
    steps = int(np.ceil(len(data) / training.batch))
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=training.lr, total_steps=training.epochs * steps,
                                                   pct_start=0.15)
    pos_weight = torch.tensor((len(data) - n_pos) / n_pos)
    targets = torch.from_numpy(data.blemished.astype(np.float32))
    history, t0 = [], time.perf_counter()
    for epoch in range(training.epochs):
        model.train()
        order = rng.permutation(len(data))
        total = 0.0
        for start in range(0, len(order), training.batch):
            idx = order[start:start + training.batch]
            x = _batch(data.crops[idx], config, rng if training.augment else None)
            loss = F.binary_cross_entropy_with_logits(model(x), targets[idx], pos_weight=pos_weight)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            total += float(loss.detach()) * len(idx)
        history.append(round(total / len(data), 5))
        if progress:
            print(f"epoch {epoch + 1}/{training.epochs}: loss {history[-1]:.4f} {time.perf_counter() - t0:.0f}s",
                  file=log or sys.stderr, flush=True)
    model.eval()
    return model, {"loss_per_epoch": history, "train_seconds": round(time.perf_counter() - t0, 1),
                   "train_crops": len(data), "blemished_crops": n_pos, "training_config": asdict(training)}


class BlemishClassifier:
    """P(blemished) of onion boxes in a colour image."""

    def __init__(self, model: BlemishNet, config: BlemishConfig):
        self.model, self.config = model.eval(), config

    def probabilities(self, color: np.ndarray, boxes) -> np.ndarray:
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
        if not len(boxes):
            return np.empty(0)
        with torch.inference_mode():
            logits = self.model(_batch(onion_crops(color, boxes, self.config), self.config, None))
        return torch.sigmoid(logits).numpy().astype(np.float64)

    def accuracy(self, data: CropSet, batch: int = 512) -> dict:
        """Accuracy and per-class recall on crops (centre windows)."""
        p = []
        with torch.inference_mode():
            for start in range(0, len(data), batch):
                p.append(torch.sigmoid(self.model(_batch(data.crops[start:start + batch], self.config, None))).numpy())
        said = np.concatenate(p) >= 0.5 if p else np.empty(0, bool)
        truth = data.blemished
        return {"crops": int(len(truth)), "accuracy": float(np.mean(said == truth)) if len(truth) else None,
                "recall_blemished": float(said[truth].mean()) if truth.any() else None,
                "recall_good": float((~said[~truth]).mean()) if (~truth).any() else None}


class ClassifiedDetector:
    """Any detector with its onion classes decided by a `BlemishClassifier` (module docstring)."""

    def __init__(self, detector: Detector, classifier: BlemishClassifier):
        self.detector, self.classifier = detector, classifier
        self.name = f"{detector.name}+blemish"
        self.min_track_presence = track_presence(detector)   # presence is the detector's, kept below

    def detect(self, color: np.ndarray, depth_m: np.ndarray | None = None) -> list[Detection]:
        dets = self.detector.detect(color, depth_m)
        onions = [k for k, d in enumerate(dets) if d.label in ONION_LABELS]
        if not onions:
            return dets
        p = self.classifier.probabilities(color, [dets[k].box for k in onions])
        out = list(dets)
        for k, pk in zip(onions, p):
            blemished = pk >= 0.5
            d = dets[k]
            out[k] = Detection(d.box, float(d.score) * float(pk if blemished else 1.0 - pk),
                               "onion_blemished" if blemished else "onion_good", d.embedding, d.presence)
        return sorted(out, key=lambda d: -d.score)


def save_classifier(path, model: BlemishNet, config: BlemishConfig, training: dict, metrics: dict, command: str) -> None:
    from hrcdata.fileio import write_weights_document

    write_weights_document(path, {"format": WEIGHTS_FORMAT, "config": asdict(config), "training": training,
                                  "state_dict": model.state_dict(), "metrics": metrics, "command": command})


def load_classifier(path) -> tuple[BlemishClassifier, dict]:
    from hrcdata.fileio import read_weights_document

    doc = read_weights_document(path, WEIGHTS_FORMAT, "blemish classifier weights", "hrcdata detector train-blemish")
    try:
        config = BlemishConfig(**doc["config"])
        model = BlemishNet(config)
        model.load_state_dict(doc["state_dict"])
    except (KeyError, TypeError, RuntimeError, BadInputError) as err:
        raise BadInputError(f"{path}: weights do not fit the classifier ({' '.join(str(err).split())[:200]})") from None
    return BlemishClassifier(model, config), {k: doc.get(k) for k in ("training", "metrics", "command")}
