"""Controlled degradation of trajectories: occlusion masks and observation noise.

Dataset operations that extraction, `hrcdata degrade` and the synthetic experiments
share. An occlusion mask hides steps (obs = -1); `corrupt` draws each visible step's
observed (s, a) from an observation model's row of the true (s, a).

Occlusion modes (`occlusion_mask`); k = min(floor(fraction·L + 0.5), L − 1) steps of a
trajectory of length L are hidden (round half up, not Python's banker's `round`; at
least one step stays visible):
- `random`: k steps chosen uniformly at random;
- `block`: one contiguous block of k steps at a uniformly random position;
- `cover`: state-dependent occlusion. Only steps whose TRUE state lies in the given
  cover states can be hidden; min(k, number of such steps) of them are chosen
  uniformly at random, so a trajectory that spends fewer than k steps under cover is
  hidden there only and its realised fraction falls short.
One random draw per trajectory whatever k is, so masks at different fractions drawn
from equal streams are nested.
"""

from __future__ import annotations

import numpy as np

from hrcdata.errors import BadInputError

OCCLUSION_MODES = ("random", "block", "cover")


def sample_rows(probs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One categorical draw per row of probs [N, K] (inverse CDF)."""
    cdf = np.cumsum(probs, axis=1)
    u = rng.random(len(probs)) * cdf[:, -1]
    return np.minimum((cdf < u[:, None]).sum(axis=1), probs.shape[1] - 1)


def hidden_count(fraction: float, length: int) -> int:
    """Steps to hide in a trajectory: floor(fraction·length + 0.5), at most length − 1."""
    return min(int(np.floor(fraction * length + 0.5)), length - 1)


def occlusion_mask(n: int, length: int, fraction: float, mode: str, rng: np.random.Generator,
                   states: np.ndarray | None = None, cover_states=None) -> np.ndarray:
    """[n, length] bool, True = hidden, by the module's rules (``states`` [n, length] and
    ``cover_states`` are needed by mode ``cover``)."""
    if not 0.0 <= fraction < 1.0:
        raise BadInputError(f"occlusion must be in [0, 1), got {fraction}")
    if mode not in OCCLUSION_MODES:
        raise BadInputError(f"occlusion mode must be one of {', '.join(OCCLUSION_MODES)}, got {mode!r}")
    if mode == "cover" and (states is None or cover_states is None):
        raise BadInputError("occlusion mode 'cover' needs the true states and the domain's cover states")
    k = hidden_count(fraction, length)
    mask = np.zeros((n, length), dtype=bool)
    for i in range(n):
        # One draw per trajectory whatever k is, so masks at different fractions are nested.
        if mode == "random":
            mask[i, rng.permutation(length)[:k]] = True
        elif mode == "block":
            u = rng.random()
            first = min(int(u * (length - k + 1)), length - k)
            mask[i, first:first + k] = True
        else:
            order = rng.permutation(length)
            under_cover = order[np.isin(states[i, order], cover_states)]
            mask[i, under_cover[:k]] = True
    return mask


def corrupt(states: np.ndarray, actions: np.ndarray, observation_model: np.ndarray | None, n_actions: int,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Observed (s, a) drawn from O[true (s, a), ·]; identity when no model."""
    if observation_model is None:
        return states.copy(), actions.copy()
    true_sa = (states * n_actions + actions).ravel()
    seen = sample_rows(observation_model[true_sa], rng).reshape(states.shape)
    return seen // n_actions, seen % n_actions
