"""Offline linking of track fragments (detectors.tracklets) on scripted cases with a
known answer."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.detectors.tracklets import StitchConfig, stitch_tracks

FPS = 10


def _rows(track_id, start_s, end_s, centre0, velocity, size=12.0, group=False, embedding=None):
    """One fragment's rows: a box of `size` px moving at `velocity` px/s, seen from
    start_s to end_s (centre0 is its centre at t = 0)."""
    t = np.arange(round(start_s * FPS), round(end_s * FPS) + 1) / FPS
    c = np.asarray(centre0, float) + np.outer(t, velocity)
    boxes = np.column_stack([c - size / 2, c + size / 2])
    return t, [track_id] * len(t), boxes, [group] * len(t), [embedding] * len(t)


def _stitch(fragments, config=StitchConfig()):
    t, ids, boxes, groups, embs = (np.concatenate([f[k] for f in fragments]) if k != 4
                                   else [e for f in fragments for e in f[4]] for k in range(5))
    out = stitch_tracks(t, ids, boxes, groups, embs, config)
    return {int(i): int(o) for i, o in zip(ids, out)}


def test_a_hidden_object_is_linked_across_its_gap():
    # One onion at 20 px/s, hidden from 2 s to 3.5 s: two fragments, one object.
    mapping = _stitch([_rows(1, 0, 2, (50, 100), (20, 0)), _rows(7, 3.5, 6, (50, 100), (20, 0))])
    assert mapping == {1: 1, 7: 1}


def test_motion_on_both_sides_picks_the_right_successor():
    """Two look-alike onions in lanes 20 px apart, both hidden at once (an arm across
    the belt); their fragments continue their own lanes, not each other's."""
    a, b = (40, 100), (40, 120)
    mapping = _stitch([_rows(1, 0, 2, a, (20, 0)), _rows(2, 0, 2, b, (20, 0)),
                       _rows(3, 3, 5, b, (20, 0)), _rows(4, 3, 5, a, (20, 0))])
    assert mapping == {1: 1, 2: 2, 3: 2, 4: 1}


def test_what_cannot_be_the_same_object_stays_apart():
    # Too far for the gap, overlapping in time, another label group, a gap too long,
    # another colour.
    red, blue = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    cases = [
        [_rows(1, 0, 2, (50, 100), (20, 0)), _rows(2, 2.5, 4, (250, 100), (20, 0))],
        [_rows(1, 0, 2, (50, 100), (20, 0)), _rows(2, 1.5, 4, (50, 100), (20, 0))],
        [_rows(1, 0, 2, (50, 100), (20, 0)), _rows(2, 2.5, 4, (50, 100), (20, 0), group=True)],
        [_rows(1, 0, 1, (50, 100), (0, 0)), _rows(2, 1.5 + StitchConfig().max_gap_s, 9, (50, 100), (0, 0))],
        [_rows(1, 0, 2, (50, 100), (20, 0), embedding=red), _rows(2, 2.5, 4, (50, 100), (20, 0), embedding=blue)],
    ]
    for fragments in cases:
        assert _stitch(fragments) == {1: 1, 2: 2}


def test_chains_take_their_first_id():
    mapping = _stitch([_rows(5, 0, 1, (50, 100), (20, 0)), _rows(3, 1.5, 2.5, (50, 100), (20, 0)),
                       _rows(9, 3, 4, (50, 100), (20, 0))])
    assert mapping == {5: 5, 3: 5, 9: 5}


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        StitchConfig(max_gap_s=0)
    with pytest.raises(ValueError):
        StitchConfig(appearance_weight=2)


def test_many_objects_each_linked_to_itself():
    """Two hundred onions in lanes, each hidden once at its own time: every one of the
    400 fragments finds its own continuation (the candidate links are gathered by time
    and assigned per connected group)."""
    fragments = []
    for k in range(200):
        start, lane = 2.0 * k, (40 + 30 * (k % 5), 100 + 40 * (k % 7))   # lanes 40 px apart
        velocity = (15, 0)
        centre0 = np.asarray(lane) - np.asarray(velocity) * start
        fragments += [_rows(2 * k + 1, start, start + 1.5, centre0, velocity),
                      _rows(2 * k + 2, start + 2.5, start + 4, centre0, velocity)]
    mapping = _stitch(fragments)
    assert mapping == {i: i if i % 2 else i - 1 for i in range(1, 401)}
