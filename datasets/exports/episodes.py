"""What every export writes, whatever its library: episodes as arrays, the spaces, the
rewards and the metadata.

- An export holds one agent's episodes (one trajectory per episode), or the joint team
  (``TEAM``): per joint step each agent's state and action. A dataset whose agents count
  their own decisions (provenance ``step_alignment`` "per-agent", as ``hrcdata extract``
  writes) is joined in time by the ``join_by_stamp`` function the caller passes
  (``hrcdata.irl.team_data.joint_steps_by_stamp``); the others are joined on (episode, t).
- Not seen: the learners' libraries take every value from a space that starts at 0, so
  an unseen value (occluded, absent, or the state after an episode's last step, which no
  recording shows) is the value one past the domain's last: ``n_states`` for a flat state,
  the factor's size for a factor, ``n_actions`` for an action. The per-step flags
  (``occluded``, ``absent``) say which; the metadata's ``not_seen`` repeats the rule.
- Rewards: R(s, a) on the observed state and action, from tables the caller passes (the
  domain's true weights, ``Rewards``); 0 where the state or the action is not seen, and
  everywhere when the domain has no true reward (``Rewards.source`` says why, and the
  metadata carries it). In a joint step an agent's reward counts once, at the joint step
  where its own step starts (``decides``).
- Episode ends: the domains have no terminal states and a recording (or an expert
  episode) stops by time, so an episode is truncated at its last step, never terminated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from hrcdata.datasets.trajectories import FORMAT, DatasetMeta, TrajectoryDataset
from hrcdata.errors import BadInputError

TEAM = "team"
STATE_ENCODINGS = ("factors", "index")
NOT_SEEN_RULE = ("a value not seen (occluded, absent, or the state after the episode's last step) is the value one "
                 "past the domain's last: n_states for the flat state, the factor's size for a factor, n_actions "
                 "for an action; the per-step flags occluded and absent say which")
EPISODE_ENDS = ("truncated at each episode's last step (the recording or the expert episode stopped by time), "
                "never terminated (the domains have no terminal states)")

JoinByStamp = Callable[[dict, str], dict]


@dataclass(frozen=True)
class Rewards:
    """R[S, A] per agent (the domain's true reward), or None with the reason in ``source``."""

    tables: Mapping[str, np.ndarray] | None
    source: str

    @property
    def known(self) -> bool:
        return self.tables is not None

    def of(self, agent: str, states: np.ndarray, actions: np.ndarray, meta: DatasetMeta) -> np.ndarray:
        """Rewards of observed (s, a) pairs (-1 = not seen gives 0)."""
        out = np.zeros(len(states), dtype=np.float64)
        if self.tables is None:
            return out
        table = np.asarray(self.tables[agent], dtype=np.float64)
        if table.shape != (meta.n_states, meta.n_actions):
            raise ValueError(f"reward table of {agent!r} has shape {table.shape}, expected "
                             f"[{meta.n_states}, {meta.n_actions}]")
        seen = (states >= 0) & (actions >= 0)
        out[seen] = table[states[seen], actions[seen]]
        return out


@dataclass(frozen=True)
class AgentEpisode:
    """One agent's episode, hrcdata's values (-1 = not seen); ``decides`` marks the
    steps where the agent's own step starts (every step, outside a joint-by-stamp team)."""

    episode: int
    agent: str
    t: np.ndarray
    state: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    occluded: np.ndarray
    absent: np.ndarray
    confidence: np.ndarray
    stamp_ns: np.ndarray
    decides: np.ndarray

    def __post_init__(self):
        n = len(self.t)
        lengths = {name: len(getattr(self, name)) for name in ("state", "action", "reward", "occluded", "absent",
                                                                 "confidence", "stamp_ns", "decides")}
        if any(v != n for v in lengths.values()) or n == 0:
            raise ValueError(f"episode {self.episode} of {self.agent!r}: columns of lengths {lengths}, t {n}")

    def __len__(self) -> int:
        return len(self.t)


def check_agent(meta: DatasetMeta, agent: str | None) -> tuple[str, ...]:
    """The agents an export holds: ``agent``, every agent (None), or the team's."""
    if agent is None or agent == TEAM:
        return meta.agents
    if agent not in meta.agents:
        raise BadInputError(f"--agent {agent!r}: the dataset has agents {', '.join(meta.agents)} "
                            f"(or --agent {TEAM} for the joint team)")
    return (agent,)


def agents_to_export(ds: TrajectoryDataset, agent: str | None) -> tuple[str, ...]:
    """``check_agent``'s agents that have steps: a named agent without any is refused,
    the default (each agent) leaves such agents out."""
    present = set(ds.steps["agent"])
    agents = check_agent(ds.meta, agent)
    if agent not in (None, TEAM) and agent not in present:
        raise BadInputError(f"--agent {agent!r}: the dataset has no steps of that agent; nothing to export")
    return tuple(a for a in agents if a in present)


def agent_episodes(ds: TrajectoryDataset, agent: str, rewards: Rewards) -> list[AgentEpisode]:
    rows = ds.steps[ds.steps["agent"] == agent].sort_values(["episode", "t"])
    return [_episode_of(int(episode), agent, ep, rewards, ds.meta, np.ones(len(ep), bool))
            for episode, ep in rows.groupby("episode", sort=True)]


def team_episodes(ds: TrajectoryDataset, rewards: Rewards,
                  join_by_stamp: JoinByStamp | None = None) -> list[dict[str, AgentEpisode]]:
    """Per episode, every agent's episode on the joint steps (equal lengths)."""
    per_agent = {a: ds.steps[ds.steps["agent"] == a] for a in ds.meta.agents}
    if ds.meta.provenance.get("step_alignment") == "per-agent":
        if join_by_stamp is None:
            raise ValueError("a per-agent dataset's team export needs join_by_stamp")
        joined = join_by_stamp(per_agent, "dataset")
        for agent, rows in joined.items():
            own = rows["stamp_ns"].to_numpy()
            # The as-of join repeats an agent's step over the joint steps it spans; it
            # starts (decides) where the joint step's stamp is the step's own stamp.
            joined[agent] = rows.assign(decides=_own_stamps(per_agent[agent], rows, own))
    else:
        joined = {a: r.assign(decides=True) for a, r in per_agent.items()}
    out = []
    episodes = sorted(set.intersection(*(set(r["episode"]) for r in joined.values())))
    for episode in episodes:
        frames = {a: r[r["episode"] == episode].sort_values("t") for a, r in joined.items()}
        common = sorted(set.intersection(*(set(f["t"]) for f in frames.values())))
        if not common:
            continue
        episode_agents = {}
        for agent, f in frames.items():
            f = f[f["t"].isin(common)]
            episode_agents[agent] = _episode_of(int(episode), agent, f, rewards, ds.meta,
                                                f["decides"].to_numpy(bool))
        out.append(episode_agents)
    return out


def _own_stamps(own_rows: pd.DataFrame, joined: pd.DataFrame, joint_stamps: np.ndarray) -> np.ndarray:
    """Whether each joint step's stamp is one of the agent's own step stamps in that episode."""
    keys = set(zip(own_rows["episode"].to_numpy().tolist(), own_rows["stamp_ns"].to_numpy().tolist()))
    return np.array([(e, s) in keys for e, s in zip(joined["episode"].to_numpy().tolist(), joint_stamps.tolist())],
                    dtype=bool)


def _episode_of(episode: int, agent: str, rows: pd.DataFrame, rewards: Rewards, meta: DatasetMeta,
                decides: np.ndarray) -> AgentEpisode:
    state = rows["obs_state"].to_numpy(np.int64)
    action = rows["obs_action"].to_numpy(np.int64)
    reward = np.where(decides, rewards.of(agent, state, action, meta), 0.0)
    return AgentEpisode(episode=episode, agent=agent, t=rows["t"].to_numpy(np.int64), state=state, action=action,
                        reward=reward, occluded=rows["occluded"].to_numpy(bool), absent=rows["absent"].to_numpy(bool),
                        confidence=rows["confidence"].to_numpy(np.float64),
                        stamp_ns=rows["stamp_ns"].to_numpy(np.int64), decides=decides)


# ----------------------------------------------------------------------------- encodings
def encode_states(meta: DatasetMeta, states: np.ndarray, encoding: str) -> np.ndarray:
    """hrcdata's flat states (-1 not seen) in the export's values: [n] flat indices or
    [n, factors] factor values, the not-seen value one past each range."""
    states = np.asarray(states, dtype=np.int64)
    seen = states >= 0
    if encoding == "index":
        return np.where(seen, states, meta.n_states)
    sizes = np.array(meta.factor_sizes, dtype=np.int64)
    radix = np.concatenate([[1], np.cumprod(sizes)[:-1]])
    values = (np.where(seen, states, 0)[:, None] // radix[None, :]) % sizes[None, :]
    return np.where(seen[:, None], values, sizes[None, :])


def encode_actions(meta: DatasetMeta, actions: np.ndarray) -> np.ndarray:
    actions = np.asarray(actions, dtype=np.int64)
    return np.where(actions >= 0, actions, meta.n_actions)


def space_description(meta: DatasetMeta, encoding: str) -> dict[str, Any]:
    """The observation and action spaces of one agent, in gymnasium's words (the not-seen
    value included), for readers to rebuild them."""
    if encoding == "index":
        observation = {"type": "Discrete", "n": meta.n_states + 1}
    else:
        observation = {"type": "MultiDiscrete", "nvec": [size + 1 for size in meta.factor_sizes],
                       "factors": [f.name for f in meta.state_factors]}
    return {"observation": observation, "action": {"type": "Discrete", "n": meta.n_actions + 1}}


# ----------------------------------------------------------------------------- metadata
def export_metadata(ds: TrajectoryDataset, agents: tuple[str, ...], rewards: Rewards, *, fmt: str, encoding: str,
                    team: bool, source: str, counts: Mapping[str, int]) -> dict[str, Any]:
    """What an export says about itself: the source dataset's metadata (domain, factors,
    actions, provenance), the counts exported, the rules above and the observation
    model(s) (row = true (s, a), column = observed, index s * A + a)."""
    from hrcdata import __version__

    meta = ds.meta
    models = None
    if ds.observation_models is not None:
        models = {a: ds.observation_model_for(a).tolist() for a in agents if ds.observation_model_for(a) is not None}
    return {
        "exported_by": f"hrcdata {__version__}",
        "export_format": fmt,
        "source": {"path": source, "format": FORMAT},
        "domain": meta.domain,
        "mdp_path": meta.mdp_path,
        "agents": list(agents),
        "team": team,
        "state_encoding": encoding,
        "state_factors": [{"name": f.name, "values": list(f.values)} for f in meta.state_factors],
        "action_names": list(meta.action_names),
        "spaces": space_description(meta, encoding),
        "not_seen": NOT_SEEN_RULE,
        "episode_ends": EPISODE_ENDS,
        "rewards": {"known": rewards.known, "source": rewards.source,
                    "rule": "R(observed s, observed a); 0 where either is not seen"
                            + ("; in a joint step an agent's reward counts where its own step starts" if team else "")},
        "counts": dict(counts),
        "observation_model": None if not models else {"index": "s * A + a", "rows": "true (s, a)",
                                                      "columns": "observed (s, a)", "by_agent": models},
        "provenance": dict(meta.provenance),
    }


def counts_of(episodes: list[AgentEpisode]) -> dict[str, int]:
    """Counts of exported agent episodes (a team's: summed over its agents)."""
    return {"episodes": len({e.episode for e in episodes}), "steps": int(sum(len(e) for e in episodes)),
            "occluded_steps": int(sum(e.occluded.sum() for e in episodes)),
            "absent_steps": int(sum(e.absent.sum() for e in episodes))}
