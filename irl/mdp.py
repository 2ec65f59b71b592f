"""A finite MDP with a linear reward: the object every tabular learner works on.

``TabularMDP`` holds the transition tensor T[s, a, s'], the reward features
Φ[s, a, k], the discount γ and the start distribution, and checks them on
construction (shapes, finite numbers, stochastic rows), so a learner never sees a
malformed model. ``load_npz`` reads the custom ``.npz`` format of DESIGN.md
("Custom tabular MDPs"): ``T``, ``features``, ``gamma``, ``start`` and optionally
``true_weights``, ``state_names``, ``action_names``, ``feature_names``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.fileio import atomic_output_file

# Rows of T and the start distribution must sum to 1 within this tolerance.
STOCHASTIC_TOL = 1e-6


@dataclass(frozen=True)
class TabularMDP:
    """T [S, A, S], features [S, A, K], gamma in [0, 1), start [S]; reward R = Φ·θ."""

    T: np.ndarray
    features: np.ndarray
    gamma: float
    start: np.ndarray
    true_weights: np.ndarray | None = None
    state_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None
    name: str = "custom"
    feature_names: tuple[str, ...] | None = None

    def __post_init__(self):
        where = f"MDP {self.name!r}"
        T = _finite_array(self.T, "T", where)
        phi = _finite_array(self.features, "features", where)
        start = _finite_array(self.start, "start", where)
        if T.ndim != 3 or T.shape[0] != T.shape[2] or T.shape[0] == 0 or T.shape[1] == 0:
            raise BadInputError(f"{where}: T has shape {T.shape}, expected [S, A, S]")
        S, A, _ = T.shape
        if phi.ndim != 3 or phi.shape[:2] != (S, A) or phi.shape[2] == 0:
            raise BadInputError(f"{where}: features have shape {phi.shape}, expected [S, A, K] = [{S}, {A}, K]")
        if start.shape != (S,):
            raise BadInputError(f"{where}: start has shape {start.shape}, expected [{S}]")
        if (T < 0).any():
            raise BadInputError(f"{where}: T has negative probabilities")
        row_sums = T.sum(axis=2)
        bad = np.argwhere(np.abs(row_sums - 1.0) > STOCHASTIC_TOL)
        if bad.size:
            s, a = bad[0]
            raise BadInputError(f"{where}: {len(bad)} rows of T do not sum to 1 (first: s={s}, a={a}, "
                                f"sum {row_sums[s, a]:.6g}); T[s, a, :] must be a distribution over next states")
        if (start < 0).any() or abs(start.sum() - 1.0) > STOCHASTIC_TOL:
            raise BadInputError(f"{where}: start must be a distribution over the {S} states (sums to {start.sum():.6g})")
        gamma = float(self.gamma)
        if not 0.0 <= gamma < 1.0:
            raise BadInputError(f"{where}: gamma {gamma} outside [0, 1)")
        K = phi.shape[2]
        weights = None
        if self.true_weights is not None:
            weights = _finite_array(self.true_weights, "true_weights", where)
            if weights.shape != (K,):
                raise BadInputError(f"{where}: true_weights have shape {weights.shape}, expected [{K}]")
        for attr, n, what in (("state_names", S, "states"), ("action_names", A, "actions"),
                              ("feature_names", K, "features")):
            names = getattr(self, attr)
            if names is not None:
                names = tuple(str(x) for x in names)
                if len(names) != n:
                    raise BadInputError(f"{where}: {len(names)} {attr}, expected {n} (one per {what[:-1]})")
                object.__setattr__(self, attr, names)
        for attr, value in (("T", T), ("features", phi), ("start", start), ("true_weights", weights)):
            if value is not None:
                value = value.copy()
                value.setflags(write=False)
            object.__setattr__(self, attr, value)
        object.__setattr__(self, "gamma", gamma)

    @property
    def n_states(self) -> int:
        return self.T.shape[0]

    @property
    def n_actions(self) -> int:
        return self.T.shape[1]

    @property
    def n_features(self) -> int:
        return self.features.shape[2]

    def reward(self, weights: np.ndarray) -> np.ndarray:
        """R[s, a] = Φ[s, a, :]·θ."""
        return self.features @ np.asarray(weights, dtype=np.float64)

    def state_name(self, s: int) -> str:
        return self.state_names[s] if self.state_names else str(s)

    def action_name(self, a: int) -> str:
        return self.action_names[a] if self.action_names else str(a)

    def save_npz(self, path: str | os.PathLike) -> Path:
        """Write the custom ``.npz`` format (atomically: temporary name, then rename)."""
        path = Path(path)
        arrays = {"T": self.T, "features": self.features, "gamma": np.float64(self.gamma), "start": self.start}
        if self.true_weights is not None:
            arrays["true_weights"] = self.true_weights
        if self.state_names is not None:
            arrays["state_names"] = np.array(self.state_names)
        if self.action_names is not None:
            arrays["action_names"] = np.array(self.action_names)
        if self.feature_names is not None:
            arrays["feature_names"] = np.array(self.feature_names)
        with atomic_output_file(path, "wb") as f:
            np.savez(f, **arrays)
        return path


def _finite_array(value, what: str, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInputError(f"{where}: {what} is not numeric") from None
    if not np.isfinite(arr).all():
        raise BadInputError(f"{where}: {what} has NaN or infinite entries")
    return arr


def load_npz(path: str | os.PathLike) -> TabularMDP:
    """Read a custom MDP ``.npz`` (DESIGN.md); bad input raises BadInputError (one line)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except FileNotFoundError:
        raise BadInputError(f"{path}: no such MDP file") from None
    except (OSError, ValueError) as err:
        raise BadInputError(f"{path}: not a readable .npz MDP ({err})") from None
    missing = [k for k in ("T", "features", "gamma", "start") if k not in data]
    if missing:
        raise BadInputError(f"{path}: MDP file lacks {', '.join(missing)} (needs T, features, gamma, start)")
    try:
        gamma = float(np.asarray(data["gamma"]).reshape(()))
    except (TypeError, ValueError):
        raise BadInputError(f"{path}: gamma must be one number") from None
    names = {k: tuple(str(x) for x in data[k].tolist()) for k in ("state_names", "action_names", "feature_names")
             if k in data}
    try:
        return TabularMDP(T=data["T"], features=data["features"], gamma=gamma, start=data["start"],
                          true_weights=data.get("true_weights"), name=path.name, **names)
    except BadInputError as err:
        raise BadInputError(f"{path}: {err}") from None
