"""Joint demonstrations of the sorting team: expert datasets out, joint pairs in.

``expert_team_dataset(episodes, seed, noise, occlusion)`` runs the scripted expert team
(``hrcdata.tasks.sorting.expert_policy``) in the Dec-MDP (``sorting_team_env``) and
returns a ``TrajectoryDataset`` of domain ``sorting-team`` with agents ``robot`` and
``human``: one row per (episode, t, agent), the flat local state index, the true
(s, a) in ``gt_state`` / ``gt_action``. Each agent is seen by its own camera, so
occlusion masks and observation noise are drawn per agent, with the dataset layer's
functions (``occlusion_mask``, ``corrupt``) and the domain's observation model (a
known prediction seen flipped with probability ``noise``). Random draws come from
three streams spawned from ``seed`` (trajectories, occlusion, noise): datasets that
differ only in noise or occlusion share the same expert episodes.

``TeamDemonstrations.from_dataset(ds)`` turns a ``sorting-team`` dataset into what the
team learners train on: joint pairs (s, a) = ((s_robot, s_human), (a_robot, a_human))
at each (episode, t) where both agents were seen, the successor joint state where step
t + 1 was seen too (AIRL's f(s, a, s') needs it), and the joint first steps of the
episodes (the training environment starts there, so the learner's state distribution
can match the expert's). Observations are taken as they are (noisy ones included);
steps where either agent is occluded are left out and counted in ``counts``
(``occluded_pairs``), which the training commands print. A dataset extracted from
recordings counts each agent's own decisions (provenance ``step_alignment``
"per-agent"): its agents' steps are joined in time first (``joint_steps_by_stamp``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_team_env as E

DOMAIN = "sorting-team"


def expert_team_dataset(episodes: int, seed: int = 0, noise: float = 0.0, occlusion: float = 0.0,
                        occlusion_mode: str = "random", start: str = "uniform",
                        max_steps: int = E.MAX_STEPS) -> TrajectoryDataset:
    """Expert joint trajectories of the sorting team (module docstring)."""
    from hrcdata import __version__
    from hrcdata.datasets.degrade import corrupt, occlusion_mask
    from hrcdata.irl.domains import get_domain

    if episodes < 1 or max_steps < 1:
        raise BadInputError(f"need at least one episode of at least one step, got {episodes} × {max_steps}")
    if not 0.0 <= noise <= 1.0:
        raise BadInputError(f"noise must be in [0, 1], got {noise}")
    if occlusion_mode == "cover":
        raise BadInputError("occlusion mode 'cover' needs cover states, which sorting-team does not define; "
                            "use random or block")
    domain = get_domain(DOMAIN)
    trajectory_rng, occlusion_rng, noise_rng = (np.random.default_rng(s)
                                                for s in np.random.SeedSequence(seed).spawn(3))
    env = E.SortingTeamBatchEnv(episodes, trajectory_rng, start=start, max_steps=max_steps)
    states = np.empty((max_steps, episodes, 2), dtype=np.int64)
    actions = np.empty_like(states)
    joint = env.reset()
    for t in range(max_steps):
        states[t], actions[t] = joint, E.expert_actions(joint)
        joint = env.step(actions[t])["state"]
    O = domain.observation_model(noise) if noise > 0 else None
    per_agent = {}
    for i, agent in enumerate(E.AGENTS):
        s, a = states[:, :, i].T, actions[:, :, i].T  # [episodes, t]
        hidden = occlusion_mask(episodes, max_steps, occlusion, occlusion_mode, occlusion_rng)
        obs_s, obs_a = corrupt(s, a, O, E.N_ACTIONS, noise_rng)
        obs_s[hidden], obs_a[hidden] = -1, -1
        per_agent[agent] = TrajectoryDataset.from_arrays(
            domain.dataset_meta(), [{"obs_state": obs_s[k], "obs_action": obs_a[k], "gt_state": s[k],
                                     "gt_action": a[k]} for k in range(episodes)], agent=agent)
    steps = pd.concat([per_agent[a].steps for a in E.AGENTS], ignore_index=True)
    steps = steps.sort_values(["episode", "t", "agent"], kind="stable").reset_index(drop=True)
    provenance = {"generator": "hrcdata.irl.team_data.expert_team_dataset", "package_version": __version__,
                  "domain": DOMAIN, "expert": "hrcdata.tasks.sorting.expert_policy", "episodes": episodes,
                  "max_steps": max_steps, "start": start, "noise": noise, "occlusion": occlusion,
                  "occlusion_mode": occlusion_mode, "seed": seed,
                  "occluded_share": float(steps["occluded"].mean())}
    return TrajectoryDataset(domain.dataset_meta(provenance), steps, O)


@dataclass(frozen=True)
class TeamDemonstrations:
    """Joint expert pairs for the team learners (module docstring). Arrays are int64:
    ``states`` / ``actions`` [n, 2] (robot, human); ``next_states`` [n, 2], -1 where the
    successor was not seen; ``starts`` [m, 2], the episodes' seen joint first steps."""

    states: np.ndarray
    actions: np.ndarray
    next_states: np.ndarray
    starts: np.ndarray
    counts: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("states", "actions", "next_states", "starts"):
            arr = np.asarray(getattr(self, name), dtype=np.int64).reshape(-1, 2)
            object.__setattr__(self, name, arr)
        n = len(self.states)
        if n == 0:
            raise BadInputError("no joint expert pairs: every step has an occluded agent")
        if len(self.actions) != n or len(self.next_states) != n:
            raise ValueError("states, actions and next_states differ in length")
        if ((self.states < 0) | (self.states >= E.N_STATES)).any() or \
                ((self.actions < 0) | (self.actions >= E.N_ACTIONS)).any():
            raise BadInputError(f"joint pairs must have local states in [0, {E.N_STATES}) and actions in "
                                f"[0, {E.N_ACTIONS})")
        if ((self.next_states < -1) | (self.next_states >= E.N_STATES)).any():
            raise BadInputError(f"successor states must be -1 (unseen) or in [0, {E.N_STATES})")

    def __len__(self) -> int:
        return len(self.states)

    @property
    def has_next(self) -> np.ndarray:
        return (self.next_states >= 0).all(axis=1)

    def fingerprint(self) -> str:
        """sha256 of the pairs: a checkpoint is only resumed on the data it was trained on."""
        h = hashlib.sha256()
        for arr in (self.states, self.actions, self.next_states, self.starts):
            h.update(np.ascontiguousarray(arr, dtype="<i8").tobytes())
            h.update(b"|")
        return h.hexdigest()

    @classmethod
    def from_dataset(cls, ds: TrajectoryDataset, where: str = "dataset") -> "TeamDemonstrations":
        meta = ds.meta
        if meta.domain != DOMAIN:
            raise BadInputError(f"{where}: domain {meta.domain!r}; the team learners need a {DOMAIN!r} dataset "
                                f"(`hrcdata expert sorting-team` writes one)")
        missing = [a for a in E.AGENTS if a not in meta.agents]
        if missing:
            raise BadInputError(f"{where}: agent {' and '.join(map(repr, missing))} missing (agents: "
                                f"{', '.join(meta.agents)}); the team learners need both robot and human")
        if meta.n_states != E.N_STATES or meta.n_actions != E.N_ACTIONS:
            raise BadInputError(f"{where}: {meta.n_states} states × {meta.n_actions} actions, expected "
                                f"{E.N_STATES} × {E.N_ACTIONS} for {DOMAIN}")
        steps = ds.steps
        present = {a: steps[steps["agent"] == a] for a in E.AGENTS}
        for agent, rows in present.items():
            if rows.empty:
                raise BadInputError(f"{where}: no steps for agent {agent!r}; the team learners need both agents")
            if rows.duplicated(["episode", "t"]).any():
                raise BadInputError(f"{where}: agent {agent!r} has repeated (episode, t) rows")
        aligned_by_stamp = meta.provenance.get("step_alignment") == "per-agent"
        if aligned_by_stamp:
            present = joint_steps_by_stamp(present, where)
        cols = ["episode", "t", "obs_state", "obs_action"] + (["next_state"] if aligned_by_stamp else [])
        joint = present["robot"][cols].merge(present["human"][cols], on=["episode", "t"], how="outer",
                                             suffixes=("_r", "_h"))
        unpaired = int(joint[["obs_state_r", "obs_state_h"]].isna().any(axis=1).sum())
        joint = joint.dropna().astype(np.int64).sort_values(["episode", "t"]).reset_index(drop=True)
        seen = ((joint[["obs_state_r", "obs_state_h", "obs_action_r", "obs_action_h"]] >= 0).all(axis=1)).to_numpy()
        s = joint[["obs_state_r", "obs_state_h"]].to_numpy()
        a = joint[["obs_action_r", "obs_action_h"]].to_numpy()
        ep, t = joint["episode"].to_numpy(), joint["t"].to_numpy()
        # Successor: the next row of the same episode at t + 1, if both agents were seen there.
        nxt = np.full_like(s, -1)
        follows = np.zeros(len(joint), dtype=bool)
        if aligned_by_stamp:
            # Each agent's next own decision state (joint_steps_by_stamp), so every
            # agent's transition is one the Dec-MDP can make.
            nxt = joint[["next_state_r", "next_state_h"]].to_numpy()
            follows = (nxt >= 0).all(axis=1)
        else:
            follows[:-1] = (ep[1:] == ep[:-1]) & (t[1:] == t[:-1] + 1) & seen[1:]
            nxt[follows] = s[np.flatnonzero(follows) + 1]
        first_t = joint.groupby("episode")["t"].transform("min").to_numpy()
        first = (t == first_t) & seen
        counts = {"joint_steps": int(len(joint)), "unpaired_steps": unpaired,
                  "occluded_pairs": int((~seen).sum()), "pairs": int(seen.sum()),
                  "pairs_with_successor": int((seen & follows).sum()), "episodes": int(len(np.unique(ep))),
                  "starts": int(first.sum()), "joined_by_stamp": aligned_by_stamp}
        return cls(states=s[seen], actions=a[seen], next_states=nxt[seen], starts=s[first], counts=counts)


def joint_steps_by_stamp(per_agent: dict, where: str = "dataset") -> dict:
    """Joint steps of a dataset whose agents count their own decisions (provenance
    `step_alignment` "per-agent", as `hrcdata extract` writes: the cell's agents decide
    asynchronously). Per episode, every step stamp of either agent starts a joint step,
    in which each agent is in its latest step up to that stamp (an as-of join on
    `stamp_ns`); stamps before an agent's first step are left out. Returns per agent
    the rows re-numbered so that `t` is the joint step, which the (episode, t) join
    then pairs, with `next_state`: the state of the agent's next own step (-1 after its
    last or when that one is occluded), its successor in every joint step the current
    step spans. An agent's occluded step stays occluded in every joint step it spans."""
    for agent, rows in per_agent.items():
        if (rows["stamp_ns"] < 0).any():
            raise BadInputError(f"{where}: step_alignment is per-agent but agent {agent!r} has steps without "
                                f"stamp_ns; cannot join the agents' steps in time")
    out = {agent: [] for agent in per_agent}
    episodes = sorted(set().union(*(set(r["episode"]) for r in per_agent.values())))
    for episode in episodes:
        rows = {a: r[r["episode"] == episode].sort_values("stamp_ns") for a, r in per_agent.items()}
        if any(r.empty for r in rows.values()):
            continue
        stamps = np.unique(np.concatenate([r["stamp_ns"].to_numpy() for r in rows.values()]))
        start = max(int(r["stamp_ns"].iloc[0]) for r in rows.values())
        timeline = pd.DataFrame({"stamp_ns": stamps[stamps >= start].astype(np.int64)})
        timeline["t"] = np.arange(len(timeline), dtype=np.int64)
        for agent, r in rows.items():
            r = r.assign(next_state=np.append(r["obs_state"].to_numpy()[1:], -1))
            joined = pd.merge_asof(timeline, r.drop(columns=["t"]), on="stamp_ns", direction="backward")
            joined["episode"] = episode
            out[agent].append(joined)
    return {agent: pd.concat(frames, ignore_index=True) if frames else per_agent[agent].iloc[:0]
            for agent, frames in out.items()}


def open_team_steps(roll: dict, agents, occlusion: float, occlusion_mode: str, rng) -> pd.DataFrame:
    """The steps table of an open team's expert rollouts (`roll`: per episode k its
    `length`, `team` [k, t] and per agent i `local` / `action` [k, t, i], a local state
    -1 where the agent is outside the team): an absent agent's rows are absent (state and
    action -1, truth null, not occluded), and `occlusion` of each agent's present steps
    is hidden (`datasets.degrade.occlusion_mask`, `occlusion_mode`, drawn from `rng`)."""
    from hrcdata.datasets.degrade import occlusion_mask

    frames = []
    for k in range(len(roll["length"])):
        n = int(roll["length"][k])
        for i, agent in enumerate(agents):
            s, a = roll["local"][k, :n, i], roll["action"][k, :n, i]
            absent = s < 0
            obs_s, obs_a = s.copy(), a.copy()
            present = np.flatnonzero(~absent)
            if occlusion > 0 and present.size:
                hidden = present[occlusion_mask(1, present.size, occlusion, occlusion_mode, rng)[0]]
                obs_s[hidden], obs_a[hidden] = -1, -1
            occluded = (obs_s < 0) & ~absent
            frames.append(pd.DataFrame({
                "episode": np.full(n, k, dtype=np.int64), "t": np.arange(n, dtype=np.int64), "agent": agent,
                "obs_state": obs_s, "obs_action": obs_a, "occluded": occluded,
                "gt_state": pd.array(np.where(absent, None, s), dtype="Int64"),
                "gt_action": pd.array(np.where(absent, None, a), dtype="Int64"),
                "stamp_ns": np.full(n, -1, dtype=np.int64), "confidence": np.where(occluded, 0.0, 1.0),
                "team": roll["team"][k, :n].astype(np.int64), "absent": absent}))
    steps = pd.concat(frames, ignore_index=True)
    return steps.sort_values(["episode", "t", "agent"], kind="stable").reset_index(drop=True)
