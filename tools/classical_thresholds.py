"""The colour statistics behind the classical detector's thresholds (detectors/classical.py).

    .venv/bin/python tools/classical_thresholds.py RECORDING.mcap [--every 3]

Per class, the 1st, 5th, 50th, 95th and 99th percentiles of OpenCV hue, saturation and
value of the pixels inside the inner 70 % ellipse of each auto-labelled box (not
ignored), and for blue things (hue 95-135, S >= 80, V >= 30) that are not the glove -
the bins, shirts - the same; the glove's S and V bounds are set between the two. Then the blemish rule's grid:
for every true onion (not ignored) that an onion component of the classical detector
matches at IoU >= 0.5, whether it counts as blemished under each (V ratio, fewest dark
pixels) pair, and the accuracy against the labels; the best pair is printed.
With --components: the median saturation of the skin pixels of each onion component
the detector finds (every --every-th frame), split by whether it matches a true onion
or ghost box (IoU >= 0.3) or none, at the same percentiles (`onion_s_max_median`).
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys

import cv2
import numpy as np

from hrcdata.detectors.base import LABELS
from hrcdata.detectors.classical import ClassicalConfig, ClassicalDetector
from hrcdata.detectors.labels import labelled_frames
from hrcdata.detectors.mot_metrics import iou_matrix

PERCENTILES = (1, 5, 50, 95, 99)
V_RATIOS = (0.25, 0.35, 0.45, 0.55)
MIN_PX = (2, 3, 4, 6, 8)


def _blemish_grid(lf, detectors: dict, grid: dict) -> None:
    """Count, per (V ratio, fewest dark pixels), right blemish calls of matched onions."""
    true = [(b, LABELS[c]) for b, c, ig in zip(lf.labels.boxes, lf.labels.classes, lf.labels.ignore)
            if not ig and LABELS[c] != "glove"]
    if not true:
        return
    hsv = cv2.cvtColor(lf.color, cv2.COLOR_RGB2HSV)
    any_det = next(iter(detectors.values()))
    onion_mask, _ = any_det._masks(hsv)
    c = any_det.config
    blobs = any_det._blobs(onion_mask, lf.depth_m, (c.onion_size_lo_m, c.onion_size_hi_m), c.onion_area_px)
    if not blobs:
        return
    iou = iou_matrix([b.box for b in blobs], [b for b, _ in true])
    for i, blob in enumerate(blobs):
        j = int(np.argmax(iou[i]))
        if iou[i, j] < 0.5:
            continue
        blemished = true[j][1] == "onion_blemished"
        for r, det in detectors.items():
            dark = det.dark_pixels(hsv[..., 2], blob)
            for n in MIN_PX:
                grid[(r, n)][0] += int((dark >= n) == blemished)
                grid[(r, n)][1] += 1


def _component_saturation(lf, finder: ClassicalDetector, out: dict) -> None:
    """The median skin saturation of each onion component, matched to a true onion box or not."""
    c = finder.config
    dets = [d for d in finder.detect(lf.color, lf.depth_m) if d.label.startswith("onion")]
    if not dets:
        return
    hsv = cv2.cvtColor(lf.color, cv2.COLOR_RGB2HSV)
    true = np.array([b for b, cls in zip(lf.labels.boxes, lf.labels.classes) if LABELS[cls] != "glove"]).reshape(-1, 4)
    iou = iou_matrix(np.array([d.box for d in dets]), true) if len(true) else np.zeros((len(dets), 0))
    for d, row in zip(dets, iou):
        u0, v0, u1, v1 = (int(round(x)) for x in d.box)
        h, s = hsv[v0:v1 + 1, u0:u1 + 1, 0].ravel(), hsv[v0:v1 + 1, u0:u1 + 1, 1].ravel()
        skin = ((h <= c.onion_hue_max) | (h >= c.onion_hue_wrap)) & (s >= c.onion_s_min)
        if skin.any():
            out["matched" if row.size and row.max() >= 0.3 else "unmatched"].append(float(np.median(s[skin])))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording")
    parser.add_argument("--every", type=int, default=3)
    parser.add_argument("--components", action="store_true")
    args = parser.parse_args()
    inside = {k: [] for k in range(len(LABELS))}
    other_blue = []
    grid = {(r, n): [0, 0] for r in V_RATIOS for n in MIN_PX}   # (right, total)
    component_s = {"matched": [], "unmatched": []}
    finder = ClassicalDetector(ClassicalConfig(onion_s_max_median=255))
    detectors = {r: ClassicalDetector(ClassicalConfig(blemish_v_ratio=r, blemish_min_px=1, blemish_min_share=0.0))
                 for r in V_RATIOS}
    for lf in labelled_frames(args.recording, every=args.every):
        _blemish_grid(lf, detectors, grid)
        if args.components:
            _component_saturation(lf, finder, component_s)
        hsv = cv2.cvtColor(lf.color, cv2.COLOR_RGB2HSV)
        h, w = hsv.shape[:2]
        glove_area = np.zeros((h, w), bool)
        for (u0, v0, u1, v1), cls, ignore in zip(lf.labels.boxes, lf.labels.classes, lf.labels.ignore):
            mask = np.zeros((h, w), np.uint8)
            centre = (int(0.5 * (u0 + u1)), int(0.5 * (v0 + v1)))
            axes = (max(int(0.35 * (u1 - u0)), 1), max(int(0.35 * (v1 - v0)), 1))
            cv2.ellipse(mask, centre, axes, 0, 0, 360, 1, -1)
            if LABELS[cls] == "glove":
                glove_area[max(int(v0), 0):int(v1) + 1, max(int(u0), 0):int(u1) + 1] = True
            if not ignore:
                inside[int(cls)].append(hsv[mask > 0])
        blue = cv2.inRange(hsv, np.array((95, 80, 30)), np.array((135, 255, 255))) > 0
        other_blue.append(hsv[blue & ~glove_area])

    def summary(pixels: list) -> dict:
        px = np.concatenate(pixels) if pixels else np.zeros((0, 3), np.uint8)
        if not len(px):
            return {"pixels": 0}
        return {"pixels": int(len(px)), **{ch: np.percentile(px[:, i], PERCENTILES).round(1).tolist()
                                           for i, ch in enumerate("hsv")}}

    accuracy = {f"{r}/{n}": round(right / total, 4) for (r, n), (right, total) in grid.items() if total}
    out = {"recording": args.recording, "percentiles": list(PERCENTILES),
           **{LABELS[k]: summary(v) for k, v in inside.items()}, "blue_not_glove": summary(other_blue),
           "blemish_accuracy_by_v_ratio_and_min_px": accuracy,
           "best": max(accuracy, key=accuracy.get) if accuracy else None}
    if args.components:
        out["component_median_s"] = {k: {"components": len(v), "percentiles": np.percentile(v, PERCENTILES).round(1).tolist()}
                                     for k, v in component_s.items() if v}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
