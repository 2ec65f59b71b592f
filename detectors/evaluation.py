"""Detection quality against auto-labels: COCO AP@0.5 per class, blemish accuracy, confusion.

AP is pycocotools' COCOeval (the reference implementation; NOTES.md: faster-coco-eval
agrees with it on numpy 2) at one IoU threshold, 0.5, up to 100 detections a frame.
Boxes marked `ignore` in the labels (too few visible pixels) go in as COCO crowd
regions: a detection on one is neither a hit nor a false positive. mAP is the mean of
the per-class APs over the classes present in the ground truth.

Blemish accuracy is about onions that were found: each true onion (not ignored) is
matched to at most one onion detection of either onion class, greedily by score, at
IoU >= 0.5; the 2 x 2 confusion counts [true good, true blemished] x [detected good,
detected blemished] over the matches, and accuracy is its trace over its sum.
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from hrcdata.detectors.base import LABELS, ONION_LABELS, Detection, Detector
from hrcdata.detectors.labels import FrameLabels, LabelledFrame
from hrcdata.detectors.mot_metrics import iou_matrix

IOU_THRESHOLD = 0.5


@dataclass
class DetectionTally:
    """Detections and labels of the frames seen so far (`add`), scored by `result`."""

    images: list = field(default_factory=list)
    annotations: list = field(default_factory=list)
    detections: list = field(default_factory=list)
    confusion: np.ndarray = field(default_factory=lambda: np.zeros((2, 2), np.int64))
    onions_true: int = 0
    detect_seconds: float = 0.0

    def add(self, labels: FrameLabels, detections: list[Detection], width: int, height: int) -> None:
        image_id = len(self.images) + 1
        self.images.append({"id": image_id, "width": int(width), "height": int(height)})
        for box, cls, ignore in zip(labels.boxes, labels.classes, labels.ignore):
            u0, v0, u1, v1 = (float(c) for c in box)
            self.annotations.append({"id": len(self.annotations) + 1, "image_id": image_id, "category_id": int(cls) + 1,
                                     "bbox": [u0, v0, u1 - u0, v1 - v0], "area": (u1 - u0) * (v1 - v0),
                                     "iscrowd": int(bool(ignore))})
        for d in detections:
            u0, v0, u1, v1 = d.box
            self.detections.append({"image_id": image_id, "category_id": LABELS.index(d.label) + 1,
                                    "bbox": [u0, v0, u1 - u0, v1 - v0], "score": float(d.score)})
        self._tally_onions(labels, detections)

    def _tally_onions(self, labels: FrameLabels, detections: list[Detection]) -> None:
        onion_classes = [LABELS.index(n) for n in ONION_LABELS]
        true = [(b, int(c)) for b, c, ig in zip(labels.boxes, labels.classes, labels.ignore)
                if not ig and int(c) in onion_classes]
        self.onions_true += len(true)
        found = sorted((d for d in detections if d.label in ONION_LABELS), key=lambda d: -d.score)
        if not true or not found:
            return
        iou = iou_matrix([d.box for d in found], [b for b, _ in true])
        taken = np.zeros(len(true), bool)
        for i, d in enumerate(found):
            candidates = np.where(~taken & (iou[i] >= IOU_THRESHOLD))[0]
            if not len(candidates):
                continue
            j = candidates[np.argmax(iou[i, candidates])]
            taken[j] = True
            self.confusion[onion_classes.index(true[j][1]), ONION_LABELS.index(d.label)] += 1

    def result(self) -> dict:
        ap = coco_ap50(self.images, self.annotations, self.detections)
        present = [v for v in ap.values() if v == v]
        matched = int(self.confusion.sum())
        return {
            "frames": len(self.images),
            "ap50": ap,
            "map50": float(np.mean(present)) if present else float("nan"),
            "blemish_accuracy": float(np.trace(self.confusion) / matched) if matched else float("nan"),
            "onion_recall_at_iou50": matched / self.onions_true if self.onions_true else float("nan"),
            "confusion": {"rows_true": list(ONION_LABELS), "columns_detected": list(ONION_LABELS),
                          "counts": self.confusion.tolist()},
            "true_boxes": {name: int(sum(1 for a in self.annotations if a["category_id"] == k + 1 and not a["iscrowd"]))
                           for k, name in enumerate(LABELS)},
            "detect_ms_per_frame": 1e3 * self.detect_seconds / max(1, len(self.images)),
        }


def coco_ap50(images: list, annotations: list, detections: list) -> dict[str, float]:
    """AP@0.5 per class name (NaN for a class without ground truth) by pycocotools."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    present = {a["category_id"] for a in annotations if not a["iscrowd"]}
    out = {name: float("nan") for name in LABELS}
    if not images or not present:
        return out
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints its progress
        gt = COCO()
        gt.dataset = {"images": images, "annotations": annotations,
                      "categories": [{"id": k + 1, "name": n} for k, n in enumerate(LABELS)]}
        gt.createIndex()
        if detections:
            dt = gt.loadRes([dict(d) for d in detections])
        else:
            dt = COCO()
            dt.dataset = {"images": images, "annotations": [], "categories": gt.dataset["categories"]}
            dt.createIndex()
        ev = COCOeval(gt, dt, iouType="bbox")
        ev.params.iouThrs = np.array([IOU_THRESHOLD])
        ev.params.maxDets = [100]
        ev.params.areaRng = [[0, 1e10]]
        ev.params.areaRngLbl = ["all"]
        ev.evaluate()
        ev.accumulate()
    precision = ev.eval["precision"]  # [iou, recall, class, area, maxdets]
    for k, name in enumerate(LABELS):
        if k + 1 not in present:
            continue
        p = precision[0, :, k, 0, 0]
        out[name] = float(np.mean(np.where(p > -1, p, 0.0)))
    return out


def tally_detections(detector: Detector, frames: Iterable[LabelledFrame], tally: DetectionTally) -> DetectionTally:
    """Run `detector` on every frame, adding its detections, labels and time to `tally`."""
    for frame in frames:
        t0 = time.perf_counter()
        dets = detector.detect(frame.color, frame.depth_m)
        tally.detect_seconds += time.perf_counter() - t0
        tally.add(frame.labels, dets, frame.color.shape[1], frame.color.shape[0])
    return tally


def evaluate_detector(detector: Detector, frames: Iterable[LabelledFrame]) -> dict:
    """Run `detector` on every frame and score it (module docstring)."""
    return tally_detections(detector, frames, DetectionTally()).result()


def format_result(name: str, result: dict) -> str:
    """A few lines for people: AP per class, mAP, blemish accuracy, confusion."""
    ap = ", ".join(f"{k} {v:.3f}" for k, v in result["ap50"].items())
    (gg, gb), (bg, bb) = result["confusion"]["counts"]
    return (f"{name}: AP@0.5 {ap}; mAP@0.5 {result['map50']:.3f} over {result['frames']} frames\n"
            f"  blemish accuracy {result['blemish_accuracy']:.3f} of {gg + gb + bg + bb} matched onions "
            f"(recall {result['onion_recall_at_iou50']:.3f}); confusion true good -> good {gg}, blemished {gb}; "
            f"true blemished -> good {bg}, blemished {bb}")
