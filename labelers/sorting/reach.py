"""Whether an onion is in an agent's reach on the belt: the window the rig's belt speed
and the agent's motion timing make (`regions.in_reach`), with the onions put back on
the belt left out (no hand takes them again)."""

from __future__ import annotations

import numpy as np

from hrcdata.labelers.sorting.task import TASK, regions as task_regions


def cell_reach(agent: str, rig=None):
    """`agent`'s reach window (a `ReachWindow`): the rig's belt speed and motion timing
    (its task_parameters, the task's `parameters`), the task's defaults without a rig."""
    params = TASK.parameters_of(rig) if rig is not None else TASK.parameters()
    return params.reach(agent)


# How far (on the belt, metres) a localised onion may lie from where an onion put back
# on the belt is and still be taken for it (`onions_in_reach`'s `excluded`).
RETURNED_RADIUS_M = 0.06


def reach_frames(frames, agent: str, window=None, excluded=None) -> np.ndarray:
    """[len(frames)] 1 where some camera localised an onion in `agent`'s reach
    (`regions.in_reach`, `window` or the cell's `cell_reach`), 0 where none, -1 in
    frames without `onion_points`; `excluded`: per frame, where the onions no agent
    may choose are ([k, 3] or None; `rules.returned_onions`)."""
    return onions_in_reach([f.onion_points for f in frames], agent, window, excluded)


def onions_in_reach(points_per_frame, agent: str, window=None, excluded=None) -> np.ndarray:
    """`reach_frames` of onion positions ([n, 3] per frame, None: not known). A point
    within RETURNED_RADIUS_M on the belt (x, y) of one of the frame's `excluded` is
    that onion, and does not count: an onion put back on the belt after its inspection
    is sorted, and the cell lets no hand take it again, however long it rides in reach."""
    window = window or cell_reach(agent)
    regions = TASK.regions[agent]
    out = np.full(len(points_per_frame), -1, np.int64)
    for t, points in enumerate(points_per_frame):
        if points is None:
            continue
        points = np.asarray(points, float).reshape(-1, 3)
        gone = None if excluded is None else excluded[t]
        if gone is not None and len(gone) and len(points):
            d = np.linalg.norm(points[:, None, :2] - np.asarray(gone, float)[None, :, :2], axis=2)
            points = points[d.min(axis=1) > RETURNED_RADIUS_M]
        out[t] = int(any(task_regions.in_reach(p, regions, window.belt_speed_m_s, window.reach_s) for p in points))
    return out
