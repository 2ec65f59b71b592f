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


# ----------------------------------------------------------------------------- datasets
SOURCES = ("auto", "gt", "obs")


def degrade_dataset(dataset, *, occlusion: float = 0.0, occlusion_mode: str = "random",
                    noise_model=None, source: str = "auto", seed: int = 0, provenance: dict | None = None):
    """A copy of `dataset` with more occlusion and noise, for controlled experiments.

    source "gt" degrades the ground truth (every step must have it), "obs" the
    observations (steps already hidden stay hidden); "auto" takes "gt" when every
    step has ground truth. Per agent and episode, a share `occlusion` of the steps is
    hidden (`occlusion_mask`, modes random and block) and each visible step's observed
    (s, a) is drawn from `noise_model` (one [S·A, S·A] model, or {agent: model}; None
    adds no noise). The copy's observation model is the one its observations went
    through: `noise_model` from the ground truth, or the dataset's model followed by
    `noise_model` from the observations. Random streams: one per (agent, episode),
    spawned from `seed`, so the same seed gives the same bytes."""
    import pandas as pd

    from hrcdata.datasets.trajectories import TrajectoryDataset

    if source not in SOURCES:
        raise BadInputError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
    if occlusion_mode not in ("random", "block"):
        raise BadInputError(f"occlusion mode must be random or block for a dataset, got {occlusion_mode!r}")
    steps = dataset.steps.sort_values(["agent", "episode", "t"]).reset_index(drop=True)
    # An agent outside an open team (absent) has nothing to hide or corrupt: its rows stay as they are.
    absent = steps["absent"].to_numpy(bool) if "absent" in steps else np.zeros(len(steps), bool)
    present = steps[~absent]
    has_gt = present["gt_state"].notna().all() and present["gt_action"].notna().all()
    if source == "auto":
        source = "gt" if has_gt else "obs"
    if source == "gt" and not has_gt:
        missing = int((present["gt_state"].isna() | present["gt_action"].isna()).sum())
        raise BadInputError(f"{missing} steps have no ground truth to degrade; use source 'obs' (--from obs)")
    A = dataset.meta.n_actions
    models = noise_model if isinstance(noise_model, dict) else {agent: noise_model for agent in dataset.meta.agents}
    groups = list(present.groupby(["agent", "episode"], sort=True))
    streams = np.random.SeedSequence(seed).spawn(max(1, len(groups)))
    out_s, out_a = steps["obs_state"].to_numpy().copy(), steps["obs_action"].to_numpy().copy()
    confidence = steps["confidence"].to_numpy().copy()
    for ((agent, _), rows), stream in zip(groups, streams):
        idx = rows.index.to_numpy()
        rng = np.random.default_rng(stream)
        if source == "gt":
            s, a = rows["gt_state"].to_numpy(np.int64), rows["gt_action"].to_numpy(np.int64)
        else:
            s, a = rows["obs_state"].to_numpy(np.int64), rows["obs_action"].to_numpy(np.int64)
        hidden = occlusion_mask(1, len(idx), occlusion, occlusion_mode, rng)[0] | (s < 0) | (a < 0)
        model = models.get(agent)
        seen_s, seen_a = s.copy(), a.copy()
        visible = ~hidden
        if model is not None and visible.any():
            seen_s[visible], seen_a[visible] = corrupt(s[visible], a[visible], model, A, rng)
        seen_s[hidden], seen_a[hidden] = -1, -1
        out_s[idx], out_a[idx] = seen_s, seen_a
        confidence[idx] = np.where(hidden, 0.0, confidence[idx])
    new = steps.copy()
    new["obs_state"], new["obs_action"], new["occluded"], new["confidence"] = out_s, out_a, (out_s < 0) & ~absent, confidence
    new_models, composed = {}, {}
    for agent in dataset.meta.agents:
        added, before = models.get(agent), dataset.observation_model_for(agent)
        if source == "gt" or before is None:
            new_models[agent] = added
        elif added is None:
            new_models[agent] = before
        else:  # seen through the dataset's model, then through the added noise
            key = (id(before), id(added))
            new_models[agent] = composed.setdefault(key, before @ added)
    values = list(new_models.values())
    if all(v is None for v in values):
        model_arg = None
    elif all(v is values[0] for v in values):
        model_arg = values[0]
    else:
        model_arg = {agent: v for agent, v in new_models.items() if v is not None}
    meta = dataset.meta
    record = {"occlusion": occlusion, "occlusion_mode": occlusion_mode, "source": source, "seed": seed,
              "noise": "none" if noise_model is None else "model", **(provenance or {})}
    from dataclasses import replace
    meta = replace(meta, provenance={**dict(meta.provenance), "degraded": [*meta.provenance.get("degraded", []), record]})
    return TrajectoryDataset(meta, pd.DataFrame(new), model_arg)
