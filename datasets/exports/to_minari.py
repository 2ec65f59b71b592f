"""Minari datasets (Farama's offline-RL format, the successor of D4RL), written by Minari.

``write_minari(ds, out, ...)`` makes ``out`` a Minari datasets root (what
``MINARI_DATASETS_PATH`` names) holding one dataset per agent,
``hrcdata/<domain>/<agent>-v0``, or the joint team's, ``hrcdata/<domain>/team-v0``.
Per step: the observation (the local state as ``MultiDiscrete`` of the state factors, or
``Discrete`` of the flat index), the action (``Discrete``), the reward, the
termination and truncation (``episodes``' rules), and in ``infos`` (aligned with the
observations, as Minari stores the reset's info first) ``occluded``, ``absent``,
``confidence``, ``stamp_ns`` and ``t`` (-1 for the state after the last step). The
team's observations and actions are ``Dict`` spaces by agent, its infos hold a dict by
agent for each key and ``decides``, its reward is the agents' sum. The metadata key
``hrcdata`` holds ``episodes.export_metadata``.

    MINARI_DATASETS_PATH=OUT python -c "import minari; print(minari.load_dataset('hrcdata/sorting-team/human-v0'))"
"""

from __future__ import annotations

import contextlib
import os
import warnings
from pathlib import Path
from typing import Iterator

import numpy as np

from hrcdata.datasets.exports import episodes as E
from hrcdata.datasets.trajectories import DatasetMeta, TrajectoryDataset

NAMESPACE = "hrcdata"
DATA_FORMAT = "hdf5"  # Minari's default storage: infos nested by agent come back as dicts of arrays
VERSION = 0


def dataset_id(meta: DatasetMeta, name: str) -> str:
    return f"{NAMESPACE}/{meta.domain}/{name}-v{VERSION}"


@contextlib.contextmanager
def datasets_root(path: Path) -> Iterator[None]:
    """Minari reads its root from the environment at each call: point it at ``path``
    for the block, and put back what was there."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def spaces_of(meta: DatasetMeta, encoding: str):
    from gymnasium import spaces

    described = E.space_description(meta, encoding)["observation"]
    observation = (spaces.Discrete(described["n"]) if described["type"] == "Discrete"
                   else spaces.MultiDiscrete(np.array(described["nvec"], dtype=np.int64)))
    return observation, spaces.Discrete(meta.n_actions + 1)


def _final(values: np.ndarray, last) -> np.ndarray:
    return np.concatenate([values, np.asarray([last], dtype=values.dtype)])


def _observations(meta: DatasetMeta, ep: E.AgentEpisode, encoding: str) -> np.ndarray:
    # The state after the last step is never seen: the not-seen value.
    return E.encode_states(meta, np.append(ep.state, -1), encoding)


def _infos(ep: E.AgentEpisode, team: bool) -> dict[str, list]:
    # Lists, not arrays (Minari's arrow storage needs them; hdf5 takes either). One
    # entry per observation: the last is the state after the last step.
    infos = {"occluded": _final(ep.occluded, False).tolist(), "absent": _final(ep.absent, False).tolist(),
             "confidence": _final(ep.confidence, 0.0).tolist(), "stamp_ns": _final(ep.stamp_ns, -1).tolist(),
             "t": _final(ep.t, -1).tolist()}
    if team:
        infos["decides"] = _final(ep.decides, False).tolist()
    return infos


def _ends(n: int) -> tuple[list[bool], list[bool]]:
    return [False] * n, [False] * (n - 1) + [True]


def agent_buffers(meta: DatasetMeta, episodes: list[E.AgentEpisode], encoding: str) -> list:
    from minari.data_collector import EpisodeBuffer

    buffers = []
    for k, ep in enumerate(episodes):
        terminations, truncations = _ends(len(ep))
        buffers.append(EpisodeBuffer(id=k, observations=_observations(meta, ep, encoding),
                                     actions=E.encode_actions(meta, ep.action), rewards=ep.reward.tolist(),
                                     terminations=terminations, truncations=truncations, infos=_infos(ep, False)))
    return buffers


def team_buffers(meta: DatasetMeta, episodes: list[dict[str, E.AgentEpisode]], encoding: str) -> list:
    from minari.data_collector import EpisodeBuffer

    buffers = []
    for k, by_agent in enumerate(episodes):
        n = len(next(iter(by_agent.values())))
        per_agent = {a: _infos(ep, True) for a, ep in by_agent.items()}
        infos = {key: {a: per_agent[a][key] for a in by_agent} for key in next(iter(per_agent.values()))}
        terminations, truncations = _ends(n)
        buffers.append(EpisodeBuffer(
            id=k, observations={a: _observations(meta, ep, encoding) for a, ep in by_agent.items()},
            actions={a: E.encode_actions(meta, ep.action) for a, ep in by_agent.items()},
            rewards=np.sum([ep.reward for ep in by_agent.values()], axis=0).tolist(),
            terminations=terminations, truncations=truncations, infos=infos))
    return buffers


def write_minari(ds: TrajectoryDataset, root: Path, *, agent: str | None, rewards: E.Rewards, encoding: str,
                 source: str, join_by_stamp: E.JoinByStamp | None = None) -> list[dict]:
    """Write the Minari dataset(s) under ``root`` (a new, empty folder); returns per
    dataset its id and counts."""
    import minari
    from gymnasium import spaces

    meta = ds.meta
    observation, action = spaces_of(meta, encoding)
    jobs = []
    if agent == E.TEAM:
        team = E.team_episodes(ds, rewards, join_by_stamp)
        flat = [ep for by_agent in team for ep in by_agent.values()]
        jobs.append((E.TEAM, meta.agents, team_buffers(meta, team, encoding),
                     spaces.Dict({a: observation for a in meta.agents}),
                     spaces.Dict({a: action for a in meta.agents}),
                     {**E.counts_of(flat), "steps": int(sum(len(next(iter(t.values()))) for t in team)),
                      "agent_steps": len(flat) and int(sum(len(e) for e in flat))}))
    else:
        for name in E.agents_to_export(ds, agent):
            episodes = E.agent_episodes(ds, name, rewards)
            jobs.append((name, (name,), agent_buffers(meta, episodes, encoding), observation, action,
                         E.counts_of(episodes)))
    written = []
    with datasets_root(root), warnings.catch_warnings():
        # Minari warns that no env, eval env, email or code link is given: there is no env.
        warnings.simplefilter("ignore", UserWarning)
        for name, agents, buffers, obs_space, act_space, counts in jobs:
            ident = dataset_id(meta, name)
            doc = E.export_metadata(ds, agents, rewards, fmt="minari", encoding=encoding, team=name == E.TEAM,
                                    source=source, counts=counts)
            dataset = minari.create_dataset_from_buffers(
                ident, buffers, observation_space=obs_space, action_space=act_space, algorithm_name="hrcdata",
                author="hrcdata export", data_format=DATA_FORMAT, description=_description(meta, name, rewards),
                requirements=["minari>=0.5,<0.6"])
            dataset.storage.update_metadata({"hrcdata": doc})
            written.append({"id": ident, **counts})
    return written


def _description(meta: DatasetMeta, name: str, rewards: E.Rewards) -> str:
    who = "the joint team (" + ", ".join(meta.agents) + ")" if name == E.TEAM else f"agent {name!r}"
    return (f"hrcdata trajectories of {who} in domain {meta.domain!r}, observed as perceived (occluded and noisy "
            f"steps included). Rewards: {rewards.source}. {E.NOT_SEEN_RULE[0].upper()}{E.NOT_SEEN_RULE[1:]}. "
            f"Metadata key 'hrcdata': factors, actions, counts, observation model, provenance.")
