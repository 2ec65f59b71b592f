"""Helpers for the simulator's tests (no tests here): an independent overlap oracle.

Two convex point sets are apart iff a plane separates them: a linear program on the
vertices (scipy's HiGHS), independent of PyBullet's GJK that the simulator uses.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog


def separable(A: np.ndarray, B: np.ndarray) -> bool:
    """Whether a plane w·x = c separates the point sets A and B (strictly, with margin)."""
    # w·a - c <= -1 for a in A, -(w·b - c) <= -1 for b in B.
    A_ub = np.vstack([np.c_[A, -np.ones(len(A))], np.c_[-B, np.ones(len(B))]])
    result = linprog(np.zeros(4), A_ub=A_ub, b_ub=-np.ones(len(A_ub)), bounds=[(None, None)] * 4, method="highs")
    return result.status == 0


def shrunk(points: np.ndarray, by: float) -> np.ndarray:
    """The points moved `by` metres towards their centroid (by < 0 grows them)."""
    centre = points.mean(axis=0)
    d = points - centre
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return centre + d * (1 - by / n)
