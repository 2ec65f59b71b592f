"""Training the CenterNet-style detector on auto-labelled recordings, on the CPU.

`collect_frames(recordings, model_config, training_config)` reads every `every`-th
synchronised frame of each camera with its true boxes (`hrcdata.detectors.labels`),
resized to the network's input scale. `train_centernet` fits the network on random
crops of those frames (the network is fully convolutional: it runs on whole images
afterwards), most crops centred near an object so that the few objects of a frame are
seen often, with augmentation:

- lighting and gain: brightness, contrast, colour balance and gamma per crop (the
  cell's lamps switch, its auto-exposure settles, a real camera's white balance drifts);
- sensor noise: Gaussian, of a random strength per crop;
- blur: a Gaussian of sigma 0.5-1.5 px on a share of the crops (focus, motion);
- partial occlusion: random patches of random colour over the crop (hands, arms and
  passers-by hide parts of onions); boxes keep their labels, the patches are smaller
  than an onion;
- horizontal flips.

Losses are CenterNet's: the penalty-reduced focal loss on the heatmaps (Gaussian
targets at each object's centre, zero weight inside boxes marked `ignore` and boxes
the crop cuts to less than half), L1 on size (weight 0.1) and offset at the centre
cells. Seeded: the same seed, recordings and threads give the same weights.

The shipped weights (`detectors/weights/centernet.pt`, 0.2 MB; since 2026-12-24: four
640x480 episodes instead of two, 80 epochs instead of 12, half the crops anywhere in
the frame instead of a fifth, so the background - a brown shelf the earlier weights
took for an onion in every frame - is seen) are reproduced by (seed 0, two torch
threads, 154 s on 2 idle cores; checked: the same tensors twice):

    hrcdata record sorting --episodes 4 --seconds 12 --seed 300 --out train640
    hrcdata record sorting --episodes 2 --seconds 12 --seed 302 --out train302
    hrcdata detector train train640/sorting_300_00{0,1}.mcap train302/sorting_302_00{0,1}.mcap \
        --epochs 80 --object-crops 0.5 --threads 2 --seed 0 --out centernet.pt

(episodes 2 and 3 of seed 300 are the detectors' held-out benchmark, BENCHMARKS.md).
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch.nn import functional as F

from hrcdata.config import Range, check_knobs, knob, positive
from hrcdata.detectors.base import LABELS
from hrcdata.detectors.centernet import STRIDE, CLASS_GROUPS, CenterNet, CenterNetConfig
from hrcdata.detectors.labels import MIN_VISIBLE_PX, labelled_frames
from hrcdata.errors import BadInputError


@dataclass(frozen=True)
class TrainingConfig:
    """Training settings (their defaults are the only ones)."""

    epochs: int = knob(12, "passes over the training frames (one crop of each per pass)", Range(1, 10000, integer=True))
    batch: int = knob(16, "crops per gradient step", Range(1, 1024, integer=True))
    crop_height: int = knob(128, "crop height at the network's input scale", Range(16, 2048, integer=True), unit="px")
    crop_width: int = knob(160, "crop width at the network's input scale", Range(16, 2048, integer=True), unit="px")
    object_crops: float = knob(0.8, "share of crops centred near an object", Range(0.0, 1.0))
    lr: float = knob(3e-3, "AdamW peak learning rate (one-cycle schedule)", positive())
    weight_decay: float = knob(1e-4, "AdamW weight decay", Range(0.0))
    every: int = knob(1, "use every n-th synchronised frame of a recording", Range(1, 1000, integer=True))
    min_visible_px: int = knob(MIN_VISIBLE_PX, "boxes with fewer visible pixels are ignored", Range(0, integer=True),
                               unit="px")
    augment: bool = knob(True, "lighting, noise, blur, occlusion patches and flips while training")
    threads: int = knob(1, "torch CPU threads (on a loaded machine one is ~10x faster than two: OpenMP spins)", Range(1, 256, integer=True))
    seed: int = knob(0, "seed of initialisation, crops and augmentation", Range(0, integer=True))

    def __post_init__(self):
        check_knobs(self)
        if self.crop_height % 16 or self.crop_width % 16:
            raise BadInputError(f"crop sides must be multiples of 16 px (the network's coarsest stride), "
                                f"got {self.crop_width}x{self.crop_height}")


@dataclass
class FrameSet:
    """Frames at the network's input scale and their boxes (pixel-edge coordinates there)."""

    images: list            # [h, w, 3] uint8 each
    boxes: list             # [N, 4] float32 each
    classes: list           # [N] int64 each
    ignore: list            # [N] bool each

    def __len__(self) -> int:
        return len(self.images)


def collect_frames(recordings, model_config: CenterNetConfig, config: TrainingConfig) -> FrameSet:
    """Every `config.every`-th frame of every camera of `recordings`, resized to the
    network's input scale, with its true boxes."""
    import cv2

    out = FrameSet([], [], [], [])
    scale = model_config.input_scale
    for path in recordings:
        n_before = len(out)
        for lf in labelled_frames(path, every=config.every, min_visible_px=config.min_visible_px):
            img = lf.color
            if scale != 1.0:
                h, w = img.shape[:2]
                img = cv2.resize(img, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
            sx, sy = img.shape[1] / lf.color.shape[1], img.shape[0] / lf.color.shape[0]
            boxes = (lf.labels.boxes + 0.5) * np.array([sx, sy, sx, sy], np.float32)
            out.images.append(img)
            out.boxes.append(boxes.astype(np.float32))
            out.classes.append(lf.labels.classes)
            out.ignore.append(lf.labels.ignore)
        if len(out) == n_before:
            raise BadInputError(f"{path}: no camera frame meets its /groundtruth/cameras by stamp")
    return out


def _sigma(w_cells: float, h_cells: float) -> float:
    # CenterNet's radius for IoU 0.7 is ~0.3 of the box's size; sigma = diameter / 6.
    return max(0.5, (0.6 * np.sqrt(max(w_cells, 0.0) * max(h_cells, 0.0)) + 1.0) / 6.0)


def make_targets(boxes: np.ndarray, classes: np.ndarray, ignore: np.ndarray, height: int, width: int):
    """Targets of one crop of height x width (multiples of STRIDE): heat [C, h, w],
    heat weight [C, h, w] (0 = no loss), and per kept object its centre cell index,
    size (cells) and offset; boxes in pixel-edge coordinates of the crop."""
    h, w = height // STRIDE, width // STRIDE
    heat = np.zeros((len(LABELS), h, w), np.float32)
    weight = np.ones_like(heat)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    centres, sizes, offsets = [], [], []
    for box, cls, ign in zip(boxes, classes, ignore):
        u0, v0, u1, v1 = (float(c) / STRIDE for c in box)
        group = next(g for g in CLASS_GROUPS if int(cls) in g)
        if ign:
            r0, r1 = max(int(np.floor(v0)), 0), min(int(np.ceil(v1)), h)
            c0, c1 = max(int(np.floor(u0)), 0), min(int(np.ceil(u1)), w)
            weight[list(group), r0:r1, c0:c1] = 0.0
            continue
        cx, cy = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
        ci, ri = int(np.floor(cx)), int(np.floor(cy))
        if not (0 <= ci < w and 0 <= ri < h):
            continue
        s = _sigma(u1 - u0, v1 - v0)
        g = np.exp(-((xs - ci) ** 2 + (ys - ri) ** 2) / (2 * s * s))
        heat[cls] = np.maximum(heat[cls], g)
        heat[cls, ri, ci] = 1.0
        centres.append(ri * w + ci)
        sizes.append((u1 - u0, v1 - v0))
        offsets.append((cx - ci, cy - ri))
    return heat, weight, np.asarray(centres, np.int64), np.asarray(sizes, np.float32).reshape(-1, 2), \
        np.asarray(offsets, np.float32).reshape(-1, 2)


def random_crop(frames: FrameSet, k: int, config: TrainingConfig, rng: np.random.Generator):
    """(crop [ch, cw, 3] uint8, boxes, classes, ignore) of frame k: near a random
    object with probability `object_crops`, else anywhere; a box cut to less than half
    its area by the crop is ignored."""
    img, boxes = frames.images[k], frames.boxes[k]
    H, W = img.shape[:2]
    ch, cw = config.crop_height, config.crop_width
    keep = ~frames.ignore[k]
    if keep.any() and rng.random() < config.object_crops:
        b = boxes[rng.choice(np.flatnonzero(keep))]
        cx, cy = 0.5 * (b[0] + b[2]) + rng.uniform(-0.35, 0.35) * cw, 0.5 * (b[1] + b[3]) + rng.uniform(-0.35, 0.35) * ch
        x0, y0 = int(round(cx - cw / 2)), int(round(cy - ch / 2))
    else:
        x0, y0 = int(rng.integers(0, max(W - cw, 0) + 1)), int(rng.integers(0, max(H - ch, 0) + 1))
    x0, y0 = int(np.clip(x0, min(0, W - cw), max(W - cw, 0))), int(np.clip(y0, min(0, H - ch), max(H - ch, 0)))
    crop = np.zeros((ch, cw, 3), np.uint8)
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + cw, W), min(y0 + ch, H)
    crop[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = img[sy0:sy1, sx0:sx1]
    shifted = boxes - np.array([x0, y0, x0, y0], np.float32)
    clipped = np.clip(shifted, 0, [cw, ch, cw, ch]).astype(np.float32)
    area = np.prod(np.clip(shifted[:, 2:] - shifted[:, :2], 0, None), axis=1)
    inside = np.prod(np.clip(clipped[:, 2:] - clipped[:, :2], 0, None), axis=1)
    present = inside > 0
    ignore = frames.ignore[k] | (inside < 0.5 * np.maximum(area, 1e-6))
    return crop, clipped[present], frames.classes[k][present], ignore[present]


def augment_crop(crop: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Lighting and gain (one lookup table per channel: contrast, gamma, gain, colour
    balance), blur on 30 % of crops, and 0-3 occlusion patches of one random colour,
    each smaller than 1/8 of the crop's sides, on a uint8 crop [h, w, 3]."""
    import cv2

    levels = np.arange(256, dtype=np.float32) / 255.0
    contrast, gamma, gain = rng.uniform(0.75, 1.25), rng.uniform(0.8, 1.25), rng.uniform(0.55, 1.45)
    base = np.clip((levels - 0.5) * contrast + 0.5, 0, 1) ** gamma * gain
    lut = np.stack([np.clip(base * b, 0, 1) for b in rng.uniform(0.9, 1.1, 3)], axis=1)
    out = cv2.LUT(crop, (lut * 255 + 0.5).astype(np.uint8).reshape(256, 1, 3))
    if rng.random() < 0.3:
        out = cv2.GaussianBlur(out, (0, 0), float(rng.uniform(0.5, 1.5)))
    h, w = out.shape[:2]
    for _ in range(int(rng.integers(0, 4))):
        ph, pw = int(rng.integers(3, max(4, h // 8))), int(rng.integers(3, max(4, w // 8)))
        y0, x0 = int(rng.integers(0, h - ph + 1)), int(rng.integers(0, w - pw + 1))
        out[y0:y0 + ph, x0:x0 + pw] = rng.integers(0, 256, 3, dtype=np.uint8)
    return out


_NOISE_BANK: dict = {}


def add_noise(x: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """Gaussian sensor noise of a random strength per image of a batch in [0, 1]: a
    window at a random place of one fixed field of N(0, 1) noise (drawing fresh noise
    cost as much as a forward pass)."""
    b, c, h, w = x.shape
    bank = _NOISE_BANK.get((c, h, w))
    if bank is None:
        bank = _NOISE_BANK[(c, h, w)] = torch.randn((c, 2 * h, 2 * w), generator=torch.Generator().manual_seed(0))
    out = torch.empty_like(x)
    for i in range(b):
        y0, x0 = int(rng.integers(0, h + 1)), int(rng.integers(0, w + 1))
        torch.add(x[i], bank[:, y0:y0 + h, x0:x0 + w], alpha=float(rng.uniform(0.0, 0.04)), out=out[i])
    return out.clamp_(0, 1)


def make_batch(frames: FrameSet, indices, config: TrainingConfig, rng: np.random.Generator, augmenting: bool):
    """(images [B, 3, H, W], heat, weight, centres, sizes, offsets) with per-object rows
    carrying their crop index in `centres[:, 0]`."""
    imgs, heats, weights, centres, sizes, offsets = [], [], [], [], [], []
    for j, k in enumerate(indices):
        crop, boxes, classes, ignore = random_crop(frames, int(k), config, rng)
        if augmenting:
            crop = augment_crop(crop, rng)
            if rng.random() < 0.5:
                crop = crop[:, ::-1]
                boxes = boxes.copy()
                boxes[:, [0, 2]] = config.crop_width - boxes[:, [2, 0]]
        heat, weight, c, s, o = make_targets(boxes, classes, ignore, config.crop_height, config.crop_width)
        imgs.append(np.ascontiguousarray(crop))
        heats.append(heat)
        weights.append(weight)
        centres.append(np.column_stack([np.full(len(c), j), c]))
        sizes.append(s)
        offsets.append(o)
    x = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).float().div_(255.0)
    if augmenting:
        x = add_noise(x, rng)
    return (x, torch.from_numpy(np.stack(heats)), torch.from_numpy(np.stack(weights)),
            torch.from_numpy(np.concatenate(centres).astype(np.int64)), torch.from_numpy(np.concatenate(sizes)),
            torch.from_numpy(np.concatenate(offsets)))


def centernet_loss(outputs, heat, weight, centres, sizes, offsets) -> tuple[torch.Tensor, dict]:
    """Focal heatmap loss + 0.1 x L1 size + L1 offset, per object."""
    heat_logits, size_map, offset_map = outputs
    p = torch.sigmoid(heat_logits).clamp(1e-4, 1 - 1e-4)
    pos = heat.eq(1.0).float()
    pos_loss = -torch.log(p) * (1 - p) ** 2 * pos
    neg_loss = -torch.log(1 - p) * p ** 2 * (1 - heat) ** 4 * (1 - pos)
    n = max(float(pos.sum()), 1.0)
    focal = ((pos_loss + neg_loss) * weight).sum() / n
    if len(centres):
        b, cell = centres[:, 0], centres[:, 1]
        flat_size = size_map.flatten(2)[b, :, cell]
        flat_offset = offset_map.flatten(2)[b, :, cell]
        size_l1 = F.l1_loss(flat_size, sizes, reduction="sum") / n
        offset_l1 = F.l1_loss(flat_offset, offsets, reduction="sum") / n
    else:
        size_l1 = offset_l1 = heat_logits.sum() * 0.0
    total = focal + 0.1 * size_l1 + offset_l1
    return total, {"focal": float(focal.detach()), "size": float(size_l1.detach()), "offset": float(offset_l1.detach())}


def train_centernet(frames: FrameSet, model_config: CenterNetConfig, config: TrainingConfig,
                    progress: bool = True, log=None) -> tuple[CenterNet, dict]:
    """Fit the network on `frames`; returns it (in eval mode) and the loss history."""
    if not len(frames):
        raise BadInputError("no training frames")
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    model = CenterNet(model_config)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps_per_epoch = int(np.ceil(len(frames) / config.batch))
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=config.lr,
                                                   total_steps=max(1, config.epochs * steps_per_epoch), pct_start=0.15)
    history = []
    t0 = time.perf_counter()
    for epoch in range(config.epochs):
        model.train()
        order = rng.permutation(len(frames))
        total, parts = 0.0, {"focal": 0.0, "size": 0.0, "offset": 0.0}
        for start in range(0, len(order), config.batch):
            batch = make_batch(frames, order[start:start + config.batch], config, rng, config.augment)
            loss, terms = centernet_loss(model(batch[0]), *batch[1:])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            total += float(loss.detach())
            for k in parts:
                parts[k] += terms[k]
        mean = total / steps_per_epoch
        history.append(round(mean, 5))
        if progress:
            terms = ", ".join(f"{k} {v / steps_per_epoch:.3f}" for k, v in parts.items())
            line = f"epoch {epoch + 1}/{config.epochs}: loss {mean:.3f} ({terms}) {time.perf_counter() - t0:.0f}s"
            print(line, file=log or sys.stderr, flush=True)
    model.eval()
    return model, {"loss_per_epoch": history, "train_seconds": round(time.perf_counter() - t0, 1),
                   "train_frames": len(frames), "training_config": asdict(config)}
