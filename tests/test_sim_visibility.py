"""Segmentation labels and per-label pixel counts and boxes, against a plain numpy count."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.sim.visibility import LabelTable, label_stats


def test_label_table_maps_bodies_and_links():
    table = LabelTable(10)
    table.set(3, 5)                 # every link of body 3
    table.set(4, 6, links=[-1])     # only the base of body 4
    table.set(4, 7, links=[0, 2])
    seg = np.array([[-1, 3, 3 + (2 << 24), 4], [4 + (1 << 24), 4 + (3 << 24), 4 + (2 << 24), 9]], np.int32)
    assert table.labels(seg).tolist() == [[0, 5, 5, 6], [7, 7, 0, 0]]
    with pytest.raises(ValueError):
        table.set(10, 1)
    with pytest.raises(ValueError):
        LabelTable(300)


def test_label_stats_match_a_brute_force_count():
    rng = np.random.default_rng(0)
    labels = np.zeros((37, 53), np.uint8)
    for k in range(1, 9):
        r, c = rng.integers(0, 30, 2)
        labels[r:r + rng.integers(1, 8), c:c + rng.integers(1, 20)] = k
    labels[5, 50] = 3  # a stray pixel far from the rest of label 3
    counts, boxes = label_stats(labels, 12)
    for k in range(12):
        v, u = np.nonzero(labels == k)
        assert counts[k] == len(u)
        if k and len(u):
            assert boxes[k].tolist() == [u.min(), v.min(), u.max(), v.max()]
        elif k:
            assert boxes[k].tolist() == [-1, -1, -1, -1]
    counts, boxes = label_stats(np.zeros((4, 5), np.uint8), 3)
    assert counts.tolist() == [20, 0, 0] and (boxes == -1).all()
