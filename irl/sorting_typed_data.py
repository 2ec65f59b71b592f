"""Typed sorting datasets: expert datasets out, episodes in (``sorting_typed``, thesis ch. 8).

``expert_typed_dataset(episodes, seed, occlusion)`` runs the scripted expert team
(``sorting_typed.expert_rollouts``: the robot acting on its exact Eq. 8.1 belief) and
returns a ``TrajectoryDataset`` of domain ``sorting-typed``, format version 3: one row per
(episode, t, agent) with the typed local state, the action, the truth in ``gt_state`` /
``gt_action``, the agent's own type name in ``type`` and its signal in ``gesture``
(``ThumbsUp``, ``ThumbsDown``, ``SpeedUp``, ``SlowDown``; ``none`` on any other action;
null where the step is occluded: what a camera did not see is unknown). Each agent's
occlusion mask is drawn independently. Two seed streams (episodes, occlusion) are spawned
from ``seed``.

``TypedEpisodes.from_dataset(ds)`` reads one back as what the belief module and
TB-Dec-AIRL train on: per episode and agent, the observed states and actions ([E, T, 2],
−1 where unseen) and the type index (−1 where unknown). A dataset of another domain, of
format version 1 or 2 (no type and gesture columns), with type names that are not the
domain's, or whose agents' episodes differ in length, is refused in one line. A dataset
extracted from typed recordings (``hrcdata extract --typed``: provenance
``step_alignment`` "per-agent", each agent counting its own decisions) is joined in time
first, as the team learners join one (``team_data.joint_steps_by_stamp``: every step
stamp of either agent starts a joint step, each agent in its latest step); its episodes
then differ in length, and the shorter ones are padded with unseen steps (−1: no state,
action or type) to the longest.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from hrcdata.datasets.trajectories import FORMAT_TYPED, TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_typed as T

DOMAIN = T.NAME


def gesture_names(actions: np.ndarray) -> np.ndarray:
    """The ``gesture`` column's value of each action index (``none`` for a task action)."""
    names = np.array(["none"] * T.N_TASK_ACTIONS + list(T.ACTIONS[T.N_TASK_ACTIONS:]), dtype=object)
    return names[np.asarray(actions, dtype=np.int64)]


def expert_typed_dataset(episodes: int, seed: int = 0, occlusion: float = 0.0, occlusion_mode: str = "random",
                         max_steps: int = T.MAX_STEPS) -> TrajectoryDataset:
    """Expert joint trajectories of the typed sorting team (module docstring)."""
    from hrcdata import __version__
    from hrcdata.datasets.degrade import occlusion_mask
    from hrcdata.irl.domains import get_domain

    if occlusion_mode == "cover":
        raise BadInputError("occlusion mode 'cover' needs cover states, which sorting-typed does not define; "
                            "use random or block")
    episode_seed, occlusion_seed = np.random.SeedSequence(seed).spawn(2)
    roll = T.expert_rollouts(episodes, np.random.default_rng(episode_seed), max_steps)
    occlusion_rng = np.random.default_rng(occlusion_seed)
    domain = get_domain(DOMAIN)
    frames = []
    for i, agent in enumerate(T.AGENTS):
        s, a = roll["states"][:, :, i], roll["actions"][:, :, i]
        hidden = occlusion_mask(episodes, max_steps, occlusion, occlusion_mode, occlusion_rng)
        types = np.array(T.TYPES[agent], dtype=object)[T.decode(s)[1]]
        frames.append(pd.DataFrame({
            "episode": np.repeat(np.arange(episodes), max_steps), "t": np.tile(np.arange(max_steps), episodes),
            "agent": agent, "obs_state": np.where(hidden, -1, s).ravel(), "obs_action": np.where(hidden, -1, a).ravel(),
            "occluded": hidden.ravel(), "gt_state": s.ravel(), "gt_action": a.ravel(), "stamp_ns": -1,
            "confidence": np.where(hidden, 0.0, 1.0).ravel(), "team": 3, "absent": False,
            "type": pd.array(np.where(hidden, None, types).ravel(), dtype="string"),
            "gesture": pd.array(np.where(hidden, None, gesture_names(a)).ravel(), dtype="string")}))
    steps = pd.concat(frames, ignore_index=True).sort_values(["episode", "t", "agent"], kind="stable")
    placed = roll["placed"].sum(axis=1)
    provenance = {"generator": "hrcdata.irl.sorting_typed_data.expert_typed_dataset", "package_version": __version__,
                  "domain": DOMAIN, "expert": "hrcdata.irl.sorting_typed.expert_actions", "episodes": episodes,
                  "max_steps": max_steps, "occlusion": occlusion, "occlusion_mode": occlusion_mode, "seed": seed,
                  "mean_placed": float(placed.mean()),
                  "mean_return": float((roll["correct"] - roll["wrong"]).sum(axis=1).mean()),
                  "human_fatigued_share": float((T.decode(roll["states"][:, :, 1])[1] == 1).mean())}
    return TrajectoryDataset(domain.dataset_meta(provenance), steps.reset_index(drop=True))


@dataclass(frozen=True)
class TypedEpisodes:
    """Episodes of a typed sorting dataset, int64 arrays [E, T, 2] (robot, human): observed
    ``states`` and ``actions`` (−1 unseen) and ``types`` (the agent's own type index, −1
    unknown)."""

    states: np.ndarray
    actions: np.ndarray
    types: np.ndarray
    counts: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.states)

    @property
    def seen(self) -> np.ndarray:
        """[E, T] both agents' state and action seen."""
        return ((self.states >= 0) & (self.actions >= 0)).all(axis=2)

    def fingerprint(self) -> str:
        h = hashlib.sha256()
        for arr in (self.states, self.actions, self.types):
            h.update(np.ascontiguousarray(arr, dtype="<i8").tobytes())
            h.update(b"|")
        return h.hexdigest()

    def subset(self, episodes) -> "TypedEpisodes":
        idx = np.asarray(episodes, dtype=np.int64)
        return TypedEpisodes(self.states[idx], self.actions[idx], self.types[idx], dict(self.counts))

    @classmethod
    def read(cls, path) -> "TypedEpisodes":
        return cls.from_dataset(TrajectoryDataset.read(path), where=str(path))

    @classmethod
    def from_dataset(cls, ds: TrajectoryDataset, where: str = "dataset", need_types: bool = True) -> "TypedEpisodes":
        meta = ds.meta
        if meta.domain != DOMAIN:
            raise BadInputError(f"{where}: domain {meta.domain!r}; the typed learners need a {DOMAIN!r} dataset "
                                f"(`hrcdata expert sorting-typed` writes one)")
        if tuple(meta.agents) != T.AGENTS:
            raise BadInputError(f"{where}: agents {', '.join(meta.agents)}; {DOMAIN} has robot and human")
        if meta.n_states != T.N_STATES or tuple(meta.action_names) != T.ACTIONS:
            raise BadInputError(f"{where}: {meta.n_states} states, actions {', '.join(meta.action_names)}; expected "
                                f"{T.N_STATES} states and {', '.join(T.ACTIONS)}")
        if not ds.has_types:
            raise BadInputError(f"{where}: no type and gesture columns (a format version 1 or 2 dataset); the "
                                f"typed learners need {FORMAT_TYPED!r}: write it with `hrcdata expert sorting-typed`")
        steps = ds.steps
        per_agent = meta.provenance.get("step_alignment") == "per-agent"
        if per_agent:  # extracted: join the agents' own decisions in time (module docstring)
            from hrcdata.irl.team_data import joint_steps_by_stamp

            joined = joint_steps_by_stamp({a: steps[steps["agent"] == a] for a in T.AGENTS}, where)
            steps = pd.concat([joined[a].assign(agent=a) for a in T.AGENTS], ignore_index=True)
        steps = steps.sort_values(["episode", "t", "agent"], kind="stable")
        lengths = steps.groupby(["episode", "agent"])["t"].count().unstack("agent")
        if list(lengths.columns) != sorted(T.AGENTS) or lengths.isna().any().any() or \
                (lengths[T.AGENTS[0]] != lengths[T.AGENTS[1]]).any() or \
                (not per_agent and lengths.stack().nunique() != 1):
            raise BadInputError(f"{where}: every episode needs both agents for the same number of steps")
        E, L = len(lengths), int(lengths.to_numpy().max())
        n = lengths[T.AGENTS[0]].to_numpy(np.int64)
        # Row k of an agent's rows, in (episode, t) order, lands at (its episode, its t-th step).
        row_ep = np.repeat(np.arange(E), n)
        row_t = np.concatenate([np.arange(k) for k in n])
        out = {k: np.full((E, L, 2), -1, dtype=np.int64) for k in ("states", "actions", "types")}
        for i, agent in enumerate(T.AGENTS):
            rows = steps[steps["agent"] == agent]
            out["states"][row_ep, row_t, i] = rows["obs_state"].to_numpy(np.int64)
            out["actions"][row_ep, row_t, i] = rows["obs_action"].to_numpy(np.int64)
            names = rows["type"].astype(object).where(rows["type"].notna(), None).to_numpy()
            known = np.array([n is not None for n in names])
            unknown = sorted({str(n) for n in names[known]} - set(T.TYPES[agent]))
            if unknown:
                raise BadInputError(f"{where}: agent {agent!r} has type names {unknown}; {DOMAIN}'s are "
                                    f"{', '.join(T.TYPES[agent])}")
            index = {name: k for k, name in enumerate(T.TYPES[agent])}
            out["types"][row_ep, row_t, i] = np.array([index[v] if v is not None else -1 for v in names], np.int64)
            gestures = rows["gesture"]
            if need_types and (gestures.isna() & (rows["obs_action"] >= 0)).any():
                raise BadInputError(f"{where}: agent {agent!r} has seen steps without a gesture; the typed learners "
                                    f"need the gesture column filled where the action was seen")
        if need_types and (out["types"] < 0).all():
            raise BadInputError(f"{where}: no step has a known type; the belief module trains on the true types")
        seen = ((out["states"] >= 0) & (out["actions"] >= 0)).all(axis=2)
        counts = {"episodes": E, "steps": L, "joined_by_stamp": per_agent, "seen_joint_steps": int(seen.sum()),
                  "known_types": int((out["types"] >= 0).sum())}
        return cls(out["states"], out["actions"], out["types"], counts)
