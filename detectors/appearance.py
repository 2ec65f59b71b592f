"""Appearance embeddings of detected boxes, for re-identification after occlusion.

`colour_embedding` is a hue-saturation-value histogram of the pixels inside the
box's inscribed ellipse (the object, not the belt in the box's corners), square-
rooted and L2-normalised, so the dot product of two embeddings is the Bhattacharyya
coefficient of their histograms and 1 - dot is a cosine distance in [0, 1].
Measured on the sorting cell (tools/bench_tracking.py): onions differ in skin
colour and brightness, gloves and hands are far from both.
"""

from __future__ import annotations

import cv2
import numpy as np

# Hue is where onions (yellow-brown to red) and gloves differ most; value the least
# (lighting changes it), so it gets the fewest bins.
HSV_BINS = (12, 4, 3)
EMBEDDING_SIZE = int(np.prod(HSV_BINS))


def colour_embedding(image_rgb: np.ndarray, box) -> np.ndarray | None:
    """[EMBEDDING_SIZE] float32 unit vector, or None when the box holds no pixel."""
    h, w = image_rgb.shape[:2]
    u0, v0, u1, v1 = (float(c) for c in box)
    c0, r0 = max(int(np.floor(u0)), 0), max(int(np.floor(v0)), 0)
    c1, r1 = min(int(np.ceil(u1)), w), min(int(np.ceil(v1)), h)
    if c1 - c0 < 2 or r1 - r0 < 2:
        return None
    crop = np.ascontiguousarray(image_rgb[r0:r1, c0:c1])
    mask = np.zeros(crop.shape[:2], np.uint8)
    centre = (int(round(0.5 * (u0 + u1))) - c0, int(round(0.5 * (v0 + v1))) - r0)
    axes = (max(int(0.5 * (u1 - u0)), 1), max(int(0.5 * (v1 - v0)), 1))
    cv2.ellipse(mask, centre, axes, 0, 0, 360, 255, -1)
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1, 2], mask, list(HSV_BINS), [0, 180, 0, 256, 0, 256]).ravel()
    total = hist.sum()
    if total <= 0:
        return None
    root = np.sqrt(hist / total).astype(np.float32)
    return root / np.linalg.norm(root)


def cosine_distance(a: np.ndarray, gallery: np.ndarray) -> float:
    """Smallest 1 - a·g over a gallery [K, D] of unit embeddings."""
    return float(1.0 - np.max(gallery @ a))
