"""Two detectors' boxes fused into one answer (weighted box fusion).

The classical detector and the learned one fail differently (BENCHMARKS.md,
"Detection"): the classical one merges touching onions and an onion held in a hand with
the hand; CenterNet boxes partly hidden onions loosely and misses some gloves. Weighted
box fusion (Solovyev et al. 2021) keeps what either finds and ranks what both find
first: the detections of all detectors are clustered per class group (onions, of either
class, together: the blemish classifier decides their class afterwards; gloves), greedily
by score with IoU >= `iou`; a cluster's box is the score-weighted mean of its boxes, its
score the sum of each detector's best score in it divided by the number of detectors
(a box only one detector found keeps half its score: agreement ranks first), its label
the best member's. That score is also what perception gates tracking on: gating on the
most confident member instead let both detectors' false positives through (held-out
tracking IDF1 0.748 against 0.791; BENCHMARKS.md). Over a whole track it tells more:
a track whose boxes one detector alone found most of the time (mean score under
`min_track_presence`, 0.55, just over the 0.5 a lone detector's surest box gets) is
dropped by perception (`Detector.min_track_presence`; development tracking IDF1 0.897
-> 0.908 on seed 300 and 0.895 -> 0.907 on seed 904, BENCHMARKS.md).
"""

from __future__ import annotations

import numpy as np

from hrcdata.detectors.base import Detection, Detector, label_group
from hrcdata.detectors.mot_metrics import iou_matrix


def fuse(per_detector: list[list[Detection]], iou: float = 0.55) -> list[Detection]:
    """Weighted box fusion of each detector's detections of one frame (module docstring)."""
    n = len(per_detector)
    items = sorted(((d, k) for k, dets in enumerate(per_detector) for d in dets), key=lambda x: -x[0].score)
    clusters: list[dict] = []
    for det, source in items:
        group = label_group(det.label)
        same = [c for c in clusters if c["group"] == group]
        overlaps = iou_matrix([det.box], [c["box"] for c in same])[0] if same else np.zeros(0)
        best = None
        if len(overlaps) and overlaps.max() >= iou:  # the best overlap; among equals the latest cluster
            best = same[len(overlaps) - 1 - int(np.argmax(overlaps[::-1]))]
        if best is None:
            clusters.append({"group": group, "members": [(det, source)], "box": det.box})
            continue
        best["members"].append((det, source))
        w = np.array([m.score for m, _ in best["members"]])
        boxes = np.array([m.box for m, _ in best["members"]])
        best["box"] = tuple((w[:, None] * boxes).sum(0) / max(w.sum(), 1e-9))
    out = []
    for c in clusters:
        top: dict[int, float] = {}
        for m, source in c["members"]:
            top[source] = max(top.get(source, 0.0), m.score)
        lead = c["members"][0][0]
        out.append(Detection(c["box"], float(sum(top.values()) / n), lead.label, lead.embedding))
    return sorted(out, key=lambda d: -d.score)


class FusedDetector:
    """Several detectors on the same frame, their boxes fused (`fuse`)."""

    def __init__(self, detectors: list[Detector], iou: float = 0.55, min_track_presence: float = 0.55):
        if len(detectors) < 2:
            raise ValueError("fusion needs at least two detectors")
        self.detectors, self.iou = list(detectors), iou
        self.min_track_presence = min_track_presence
        self.name = "fused(" + ",".join(d.name for d in detectors) + ")"

    def detect(self, color: np.ndarray, depth_m: np.ndarray | None = None) -> list[Detection]:
        return fuse([d.detect(color, depth_m) for d in self.detectors], self.iou)
