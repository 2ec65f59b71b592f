"""What each camera sees, from its segmentation: per labelled part, pixels and 2D box.

PyBullet's segmentation (with ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX) holds
body uid + ((link + 1) << 24) per pixel, -1 for nothing. A `LabelTable` maps every
(body, link) of interest to a small integer label (uint8, 0 = anything else), so
one table lookup turns a segmentation into a label image that can be warped with
the lens distortion like the colour image, and one pass over it (`label_stats`)
counts the pixels and finds the box of every label at once.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

MAX_BODIES = 256  # the fast lookup below reads the uid from the low byte


class LabelTable:
    """(body uid, link) -> a value (uint8 label by default); unlisted pairs (and the
    background) give 0. Several tables can share one `index` of a segmentation."""

    def __init__(self, n_bodies: int, dtype=np.uint8):
        if n_bodies > MAX_BODIES:
            raise ValueError(f"LabelTable holds at most {MAX_BODIES} bodies, got {n_bodies}")
        # Index uid + 256·(link + 1) (both < 256): a 16-bit index; the background (-1,
        # all bits set) wraps to 0xFFFE, which stays 0.
        self._table = np.zeros(1 << 16, dtype=dtype)
        self.n_bodies = n_bodies

    def set(self, uid: int, label: int, links=None) -> None:
        """Label body `uid`: all its links (None), or only those listed (-1 = the base)."""
        if not 0 <= uid < self.n_bodies:
            raise ValueError(f"body {uid} outside the table's {self.n_bodies} bodies")
        if links is None:
            self._table[uid:255 * 256:256] = label
        else:
            for link in links:
                self._table[uid + 256 * (link + 1)] = label

    @property
    def any(self) -> bool:
        return bool(self._table.any())

    @staticmethod
    def index(segmentation: np.ndarray) -> np.ndarray:
        """The 16-bit lookup index of a segmentation image (int32, uid + ((link + 1) << 24))."""
        seg = np.ascontiguousarray(segmentation, dtype=np.int32)
        halves = seg.view(np.uint16).reshape(*seg.shape, 2)
        # Little-endian: the low half is the uid, the high half (link + 1) << 8.
        return halves[..., 0] + halves[..., 1] if _LITTLE_ENDIAN else halves[..., 1] + halves[..., 0]

    def lookup(self, index: np.ndarray) -> np.ndarray:
        return np.take(self._table, index)  # ~2x faster than fancy indexing

    def labels(self, segmentation: np.ndarray) -> np.ndarray:
        """The table's image of a segmentation image."""
        return self.lookup(self.index(segmentation))


_LITTLE_ENDIAN = np.little_endian


@functools.lru_cache(maxsize=8)
def _pixel_coordinates(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of every pixel of an h x w image, in raster order (int64)."""
    return np.repeat(np.arange(h, dtype=np.int64), w), np.tile(np.arange(w, dtype=np.int64), h)


def label_stats(labels: np.ndarray, n_labels: int) -> tuple[np.ndarray, np.ndarray]:
    """(pixel count [n_labels], box [n_labels, 4] as u0, v0, u1, v1 inclusive, -1 where
    the label has no pixel) of a uint8 label image; label 0 is not boxed."""
    h, w = labels.shape
    # OpenCV's histogram counts a uint8 image ~10x faster than np.bincount.
    hist = cv2.calcHist([np.ascontiguousarray(labels)], [0], None, [256], [0, 256]).ravel()
    counts = np.rint(hist[:n_labels]).astype(np.int64)
    flat = labels.ravel()
    where = np.flatnonzero(flat)
    lab = flat[where].astype(np.int64)
    boxes = np.full((n_labels, 4), -1, dtype=np.int64)
    if len(where) == 0:
        return counts, boxes
    # Which rows and columns hold each label: bincounts over label·H + row and label·W + col;
    # then the first and last of each, for all labels at once.
    row_of, col_of = _pixel_coordinates(h, w)
    row, col = row_of[where], col_of[where]  # a gather: ~25x cheaper than divmod
    rows = np.bincount(lab * h + row, minlength=n_labels * h)[:n_labels * h].reshape(n_labels, h) > 0
    cols = np.bincount(lab * w + col, minlength=n_labels * w)[:n_labels * w].reshape(n_labels, w) > 0
    present = counts > 0
    present[0] = False
    boxes[present, 0] = cols[present].argmax(axis=1)
    boxes[present, 1] = rows[present].argmax(axis=1)
    boxes[present, 2] = w - 1 - cols[present, ::-1].argmax(axis=1)
    boxes[present, 3] = h - 1 - rows[present, ::-1].argmax(axis=1)
    return counts, boxes
