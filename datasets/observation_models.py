"""Observation models P(o | s, a) of trajectory datasets: checks and simple builders.

A model is an [S·A, S·A] matrix: row = true (s, a), column = observed (s, a), rows sum
to 1; the (s, a) index is ``s * A + a`` (DESIGN.md, "Trajectory datasets").
"""

from __future__ import annotations

import numpy as np

from hrcdata.errors import BadInputError

# Rows of an observation model must sum to 1 within this tolerance.
_ROW_SUM_TOL = 1e-6


def validate_observation_model(model: np.ndarray, n_states: int, n_actions: int, where: str = "") -> np.ndarray:
    """Check shape [S·A, S·A], finite non-negative entries and rows summing to 1."""
    model = np.asarray(model, dtype=np.float64)
    n = n_states * n_actions
    at = f" in {where}" if where else ""
    if model.shape != (n, n):
        raise BadInputError(f"observation model{at} has shape {model.shape}, expected ({n}, {n}) = [S·A, S·A]")
    if not np.isfinite(model).all() or (model < 0).any():
        raise BadInputError(f"observation model{at} has negative or non-finite entries")
    bad = np.flatnonzero(np.abs(model.sum(axis=1) - 1.0) > _ROW_SUM_TOL)
    if bad.size:
        raise BadInputError(
            f"observation model{at}: {bad.size} rows do not sum to 1 (first: row {bad[0]}, "
            f"sum {model[bad[0]].sum():.6g}); rows are true (s, a), columns observed (s, a)"
        )
    return model


def state_noise_model(n_states: int, n_actions: int, confusions: dict[int, dict[int, float]]) -> np.ndarray:
    """Observation model that only confuses states: true (s, a) is seen as (s', a) with
    probability confusions[s][s'] (the rest of the mass stays on (s, a)); actions are seen as done."""
    S, A = n_states, n_actions
    O = np.eye(S * A)
    for s, row in confusions.items():
        for s_seen, p in row.items():
            for a in range(A):
                O[s * A + a, s * A + a] -= p
                O[s * A + a, s_seen * A + a] += p
    if (O < -1e-12).any():
        raise ValueError("confusion probabilities of a state exceed 1")
    return np.clip(O, 0.0, 1.0)
