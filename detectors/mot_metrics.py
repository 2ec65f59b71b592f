"""CLEAR-MOT and identity metrics of tracks against ground truth, by py-motmetrics.

py-motmetrics 1.4's own `iou_matrix` fails on numpy 2 (`np.asfarray`), so the
distance matrix (1 - IoU, NaN where IoU is below the threshold: cannot pair) is made
here and handed to its `MOTAccumulator`; the metrics are its `compute`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

METRICS = ("mota", "motp", "idf1", "idp", "idr", "num_switches", "num_false_positives", "num_misses",
           "num_objects", "num_unique_objects", "mostly_tracked", "num_fragmentations")


def iou_matrix(a, b) -> np.ndarray:
    """[len(a), len(b)] IoU of (u0, v0, u1, v1) boxes."""
    a, b = np.asarray(a, float).reshape(-1, 4), np.asarray(b, float).reshape(-1, 4)
    lo = np.maximum(a[:, None, :2], b[None, :, :2])
    hi = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=2)
    area = lambda x: np.prod(x[:, 2:] - x[:, :2], axis=1)  # noqa: E731
    union = area(a)[:, None] + area(b)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


@dataclass(frozen=True)
class FrameTracks:
    """One frame: ground-truth ids and boxes, and the tracker's ids and boxes."""

    gt_ids: Sequence[int]
    gt_boxes: np.ndarray
    track_ids: Sequence[int]
    track_boxes: np.ndarray


def evaluate_tracking(frames: Iterable[FrameTracks], iou_threshold: float = 0.5) -> dict[str, float]:
    """MOTA, MOTP (1 - IoU), IDF1, ID switches, ... over a sequence of frames."""
    import motmetrics as mm

    acc = mm.MOTAccumulator(auto_id=True)
    for frame in frames:
        distances = 1.0 - iou_matrix(frame.gt_boxes, frame.track_boxes)
        distances[distances > 1.0 - iou_threshold] = np.nan
        acc.update(list(frame.gt_ids), list(frame.track_ids), distances)
    summary = mm.metrics.create().compute(acc, metrics=list(METRICS), name="all")
    return {m: float(summary[m].iloc[0]) for m in METRICS}
