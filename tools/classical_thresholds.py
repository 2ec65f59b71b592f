"""The colour statistics behind the classical detector's thresholds (detectors/classical.py).

    .venv/bin/python tools/classical_thresholds.py RECORDING.mcap [--every 3]

Per class, the 1st, 5th, 50th, 95th and 99th percentiles of OpenCV hue, saturation and
value of the pixels inside the inner 70 % ellipse of each auto-labelled box (not
ignored), and for blue things (hue 95-135, S >= 80, V >= 30) that are not the glove -
the bins, shirts - the same; the glove's S and V bounds are set between the two.
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys

import cv2
import numpy as np

from hrcdata.detectors.base import LABELS
from hrcdata.detectors.labels import labelled_frames

PERCENTILES = (1, 5, 50, 95, 99)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording")
    parser.add_argument("--every", type=int, default=3)
    args = parser.parse_args()
    inside = {k: [] for k in range(len(LABELS))}
    other_blue = []
    for lf in labelled_frames(args.recording, every=args.every):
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

    out = {"recording": args.recording, "percentiles": list(PERCENTILES),
           **{LABELS[k]: summary(v) for k, v in inside.items()}, "blue_not_glove": summary(other_blue)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
