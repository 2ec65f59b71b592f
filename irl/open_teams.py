"""The open teams oDec-AIRL learns (thesis 7.2, 7.3): what the learner needs of each
open-team domain, their demonstrations and their LBA (``odec_airl`` holds the learner).

Open teams (``OPEN_TEAMS``, an ``OpenTeam`` each): ``firefighting-open`` and
``assembly-open`` (``assembly_open.ASSEMBLY_TEAM``: the table-assembly team of thesis
7.3.2, ``hrcdata.tasks.assembly``). The learner takes the team from its
demonstrations' domain: its local states' factor sizes (the one-hot codes), its batch
env, its terminal rule and its expert's support for LBA; nothing else differs.

Data: ``OpenTeamDemonstrations.from_dataset`` reads a ``firefighting-open`` dataset of
format version 2 (``hrcdata expert firefighting-open``): joint pairs at the steps where
every present agent was seen, with the team id, the successor joint step (and its team
id) where it was seen too, and at an episode's last step the terminal successor: the
dataset holds no row for the state with every fire out, so a last step whose joint
action puts the last fire out (the domain's rules, ``firefighting_open_env.batch_step``)
is a pair with a terminal successor, whose h(c', s') is masked.

LBA (``open_team_lba``): per agent, the share of the (team id, local state) pairs the
expert team reaches with the agent present where the learned policy's first most
probable action is the expert's. The expert is deterministic given its start cell, so
the states it reaches from the nine start cells (``expert_support``) are every state a
held-out expert episode can contain; each pair counts once (``lba``), or weighted by
how often the expert team is there (``lba_occupancy``).
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from torch import nn

from hrcdata.errors import BadInputError
from hrcdata.irl import firefighting_open as F
from hrcdata.irl import firefighting_open_env as FE

DOMAIN = F.NAME
DATASET_FORMAT = "hrcdata.trajectories/2"


@dataclass(frozen=True)
class OpenTeam:
    """What oDec-AIRL needs of an open-team domain (module docstring): its agents and the
    team sizes its datasets may have, its local states' factor sizes (first fastest), its
    action names, ``make_env(n_envs, max_agents, seed)`` (a batch env with ``local``,
    ``team``, ``n_envs``, ``rng`` and ``step``), ``env_state(env)`` / ``load_env_state(env,
    state)`` (checkpoints: tensors and generator states), ``terminal(states, actions)``
    (whether a dataset's last joint pair ends the episode), ``expert_table(max_agents)``
    [2^N, N, S] and ``expert_support(max_agents)`` (triples, weights), and the command
    that writes its datasets."""

    name: str
    all_agents: tuple[str, ...]
    team_sizes: tuple[int, ...]
    factor_sizes: tuple[int, ...]
    action_names: tuple[str, ...]
    make_env: Callable
    env_state: Callable
    load_env_state: Callable
    terminal: Callable
    expert_table: Callable
    expert_support: Callable
    writes_datasets: str

    @property
    def n_states(self) -> int:
        return int(np.prod(self.factor_sizes))

    @property
    def n_actions(self) -> int:
        return len(self.action_names)

    @property
    def local_features(self) -> int:
        return int(sum(self.factor_sizes))

    def agents(self, max_agents: int) -> tuple[str, ...]:
        return self.all_agents[:max_agents]

    def local_onehot(self) -> np.ndarray:
        """[S + 1, Σ sizes] one-hot factor codes of the local states; the last row (index
        -1: an absent agent) is zero."""
        n_states = self.n_states
        table = np.zeros((n_states + 1, self.local_features), dtype=np.float32)
        s = np.arange(n_states)
        offset, radix = 0, 1
        for size in self.factor_sizes:
            table[s, offset + (s // radix) % size] = 1.0
            offset += size
            radix *= size
        return table


def feasible_teams(max_agents: int) -> tuple[int, ...]:
    """The team ids an open team can have: agents enter in order (1, 3[, 7]); in the
    assembly team the robot is always in and the human comes and goes (1, 3)."""
    return tuple((1 << k) - 1 for k in range(1, max_agents + 1))


def team_members(team: int, max_agents: int) -> tuple[int, ...]:
    return tuple(i for i in range(max_agents) if team >> i & 1)


def team_code(team: np.ndarray, max_agents: int) -> np.ndarray:
    """[n, 2^N] one-hot codes of team ids [n] (the conditioning input)."""
    team = np.asarray(team, dtype=np.int64)
    out = np.zeros((len(team), 1 << max_agents), dtype=np.float32)
    out[np.arange(len(team)), team] = 1.0
    return out


class OpenTeamCodes:
    """The open team's input codes (``dec_ppo.StateCodes``' members): an agent's local
    state as the one-hot codes of its factors, zero while it is absent (state -1)."""

    def __init__(self, max_agents: int, device: torch.device, team: "OpenTeam | None" = None):
        team = open_team(DOMAIN) if team is None else team
        self.agents = team.agents(max_agents)
        self.max_agents = max_agents
        self.n_actions = team.n_actions
        self.local = torch.as_tensor(team.local_onehot(), device=device)
        self.local_features = team.local_features
        self.critic_width = max_agents * team.local_features
        self.device = device

    def input_width(self, actor_input: str) -> int:
        if actor_input != "local":
            raise ValueError("open-team actors condition on the agent's local state and the team id only")
        return self.local_features

    def actor_input(self, joint: torch.Tensor, agent: int, actor_input: str) -> torch.Tensor:
        return self.local[joint[:, agent]]

    def joint(self, joint: torch.Tensor) -> torch.Tensor:
        """[n, N] local states (-1 absent) -> [n, 33·N], an absent agent's block zero."""
        return torch.cat([self.local[joint[:, i]] for i in range(self.max_agents)], dim=1)

    def joint_action(self, action: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        """[n, N] actions -> [n, A·N] one-hot codes, an absent agent's block zero."""
        hot = nn.functional.one_hot(action.clamp(min=0), self.n_actions).float() * present[..., None].float()
        return hot.reshape(len(action), -1)


# ---------------------------------------------------------------------------- data
@dataclass(frozen=True)
class OpenTeamDemonstrations:
    """Joint expert pairs of an open team (module docstring). int64 arrays: ``states`` /
    ``actions`` [n, N] (-1: the agent absent), ``team`` [n], ``next_states`` [n, N] and
    ``next_team`` [n] (-1 where the successor was not seen; unused when terminal),
    ``terminal`` [n] bool (the successor is terminal)."""

    states: np.ndarray
    actions: np.ndarray
    team: np.ndarray
    next_states: np.ndarray
    next_team: np.ndarray
    terminal: np.ndarray
    agents: tuple[str, ...]
    counts: dict = field(default_factory=dict)
    domain: str = DOMAIN

    def __len__(self) -> int:
        return len(self.states)

    @property
    def max_agents(self) -> int:
        return len(self.agents)

    @property
    def present(self) -> np.ndarray:
        return self.states >= 0

    @property
    def has_next(self) -> np.ndarray:
        return self.terminal | (self.next_team > 0)

    def fingerprint(self) -> str:
        h = hashlib.sha256()
        for arr in (self.states, self.actions, self.team, self.next_states, self.next_team, self.terminal):
            h.update(np.ascontiguousarray(arr, dtype="<i8").tobytes())
            h.update(b"|")
        return h.hexdigest()

    @classmethod
    def read(cls, path) -> "OpenTeamDemonstrations":
        """From a dataset folder; a version 1 file (no team column) is refused in one line."""
        import json
        from pathlib import Path

        from hrcdata.datasets.trajectories import TrajectoryDataset

        ds = TrajectoryDataset.read(path)
        doc = json.loads((Path(path) / "dataset.json").read_text())
        return cls.from_dataset(ds, where=str(path), format_version=doc.get("format"))

    @classmethod
    def from_dataset(cls, ds, where: str = "dataset", format_version: str | None = DATASET_FORMAT
                     ) -> "OpenTeamDemonstrations":
        meta = ds.meta
        if meta.domain not in OPEN_TEAMS:
            raise BadInputError(f"{where}: domain {meta.domain!r}; odec-airl needs an open-team dataset, one of "
                                f"{', '.join(OPEN_TEAMS)} (`hrcdata expert firefighting-open` or "
                                f"`hrcdata expert assembly-open` writes one)")
        team_domain = open_team(meta.domain)
        verb = team_domain.writes_datasets
        if format_version != DATASET_FORMAT:
            raise BadInputError(f"{where}: format {format_version!r} has no team column; odec-airl needs "
                                f"{DATASET_FORMAT!r} (write it again with `{verb}`)")
        agents = tuple(meta.agents)
        if len(agents) not in team_domain.team_sizes or agents != team_domain.agents(len(agents)):
            unknown = [a for a in agents if a not in team_domain.all_agents]
            what = f"agent {', '.join(map(repr, unknown))} is not one of {meta.domain}'s" if unknown else \
                f"agents {', '.join(agents)} are not {meta.domain}'s agents in order"
            sizes = " or ".join(map(str, team_domain.team_sizes))
            raise BadInputError(f"{where}: {what} ({', '.join(team_domain.all_agents)}, the first {sizes}); "
                                f"write the dataset with `{verb}`")
        if meta.n_states != team_domain.n_states or meta.n_actions != team_domain.n_actions:
            raise BadInputError(f"{where}: {meta.n_states} states × {meta.n_actions} actions, expected "
                                f"{team_domain.n_states} × {team_domain.n_actions} for {meta.domain}")
        steps = ds.steps.sort_values(["episode", "t", "agent"], kind="stable")
        wide = steps.pivot_table(index=["episode", "t"], columns="agent",
                                 values=["obs_state", "obs_action", "team", "absent"], aggfunc="first")
        if wide.isna().any().any():
            raise BadInputError(f"{where}: some joint steps lack a row for an agent; an open-team dataset has "
                                f"one row per (episode, t, agent), absent agents included")
        s = wide["obs_state"][list(agents)].to_numpy(np.int64)
        a = wide["obs_action"][list(agents)].to_numpy(np.int64)
        absent = wide["absent"][list(agents)].to_numpy(bool)
        teams = wide["team"][list(agents)].to_numpy(np.int64)
        team = teams[:, 0]
        ep = wide.index.get_level_values("episode").to_numpy()
        t = wide.index.get_level_values("t").to_numpy()
        seen = ((s >= 0) & (a >= 0) | absent).all(axis=1)
        s, a = np.where(absent, -1, s), np.where(absent, -1, a)
        follows = np.zeros(len(s), dtype=bool)
        follows[:-1] = (ep[1:] == ep[:-1]) & (t[1:] == t[:-1] + 1) & seen[1:]
        nxt = np.full_like(s, -1)
        nxt_team = np.full_like(team, -1)
        nxt[follows], nxt_team[follows] = s[np.flatnonzero(follows) + 1], team[np.flatnonzero(follows) + 1]
        last = np.ones(len(s), dtype=bool)
        last[:-1] = ep[1:] != ep[:-1]
        terminal = last & seen & team_domain.terminal(s, a)
        counts = {"joint_steps": int(len(s)), "occluded_pairs": int((~seen).sum()), "pairs": int(seen.sum()),
                  "pairs_with_successor": int((seen & (follows | terminal)).sum()),
                  "terminal_pairs": int(terminal.sum()), "episodes": int(len(np.unique(ep))),
                  "absent_agent_steps": int(absent[seen].sum())}
        if not seen.any():
            raise BadInputError(f"{where}: no joint expert pairs: every step has an occluded agent")
        return cls(s[seen], a[seen], team[seen], nxt[seen], nxt_team[seen], terminal[seen], agents, counts,
                   meta.domain)


def _puts_out_the_last_fire(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """[n] whether the joint action at joint states [n, N] (-1 absent or unseen) leaves
    every fire out (``firefighting_open_env.batch_step``)."""
    ok = (states >= 0).any(axis=1)
    lead = np.where(ok, states[:, 0], 0).clip(min=0)
    levels = np.stack([(lead // F.RADIX[1 + f]) % F.FACTOR_SIZES[1 + f] for f in range(3)], axis=1)
    cells = np.where(states >= 0, states % F.N_CELLS, -1)
    _, new_levels, *_ = FE.batch_step(cells, levels, np.maximum(actions, 0), states.shape[1])
    return ok & (new_levels.sum(axis=1) == 0)


# ---------------------------------------------------------------------------- LBA
@functools.lru_cache(maxsize=4)
def expert_support(max_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """(triples [k, 3] of (team id, agent, local state), occupancy weights [k]) the expert
    team reaches with the agent present, from each of the nine start cells."""
    counts: dict[tuple[int, int, int], int] = {}
    for cell in range(F.N_CELLS):
        env = FE.FirefightingOpenBatchEnv(1, max_agents, start_cell=cell)
        local, team = env.reset(), env.team
        for _ in range(F.MAX_STEPS):
            for i in np.flatnonzero(local[0] >= 0):
                key = (int(team[0]), int(i), int(local[0, i]))
                counts[key] = counts.get(key, 0) + 1
            out = env.step(FE.expert_actions(local, team, max_agents))
            if out["terminated"][0] or out["truncated"][0]:
                break
            local, team = out["local"], out["team"]
    keys = np.array(sorted(counts), dtype=np.int64)
    w = np.array([counts[tuple(k)] for k in keys], dtype=np.float64)
    return keys, w


def open_team_lba(tables: np.ndarray, max_agents: int, triples: np.ndarray | None = None,
                  weights: np.ndarray | None = None, domain: str = DOMAIN) -> dict:
    """LBA per agent of policy tables [N, 2^N, S, A] on (team, agent, state) triples
    (default: the domain's expert support; module docstring)."""
    team_domain = open_team(domain)
    if triples is None:
        triples, weights = team_domain.expert_support(max_agents)
    weights = np.ones(len(triples)) if weights is None else np.asarray(weights, dtype=np.float64)
    expert = team_domain.expert_table(max_agents)[triples[:, 0], triples[:, 1], triples[:, 2]]
    learned = np.argmax(tables[triples[:, 1], triples[:, 0], triples[:, 2]], axis=1)
    hit = learned == expert
    out = {}
    for i, agent in enumerate(team_domain.agents(max_agents)):
        rows = triples[:, 1] == i
        out[agent] = {"lba": float(hit[rows].mean()) if rows.any() else float("nan"),
                      "lba_occupancy": float(np.average(hit[rows], weights=weights[rows])) if rows.any()
                      else float("nan"), "states": int(rows.sum())}
    return out


def dataset_triples(ds) -> np.ndarray:
    """The unique (team, agent, true local state) triples of a dataset's present rows."""
    steps = ds.steps[~ds.steps["absent"]]
    agent = steps["agent"].map({a: i for i, a in enumerate(ds.meta.agents)}).to_numpy(np.int64)
    trip = np.stack([steps["team"].to_numpy(np.int64), agent, steps["gt_state"].to_numpy(np.int64)], axis=1)
    return np.unique(trip, axis=0)


# ---------------------------------------------------------------------------- the open teams
def _firefighting_env_state(env) -> dict:
    return {"env_cells": torch.as_tensor(env.cells), "env_levels": torch.as_tensor(env.levels),
            "env_t": torch.as_tensor(env.t)}


def _load_firefighting_env_state(env, state: dict) -> None:
    cells, levels, t = (state[k].cpu().numpy().astype(np.int64) for k in ("env_cells", "env_levels", "env_t"))
    if cells.shape != env.cells.shape or levels.shape != env.levels.shape or t.shape != env.t.shape:
        raise ValueError(f"environment state of shape {cells.shape}, expected {env.cells.shape}")
    env.cells, env.levels, env.t = cells.copy(), levels.copy(), t.copy()


FIREFIGHTING_TEAM = OpenTeam(
    name=DOMAIN, all_agents=F.ALL_AGENTS, team_sizes=F.MAX_AGENTS_CHOICES, factor_sizes=F.FACTOR_SIZES,
    action_names=F.ACTIONS, make_env=lambda n, N, seed: FE.FirefightingOpenBatchEnv(n, N, seed=seed),
    env_state=_firefighting_env_state, load_env_state=_load_firefighting_env_state,
    terminal=lambda s, a: _puts_out_the_last_fire(s, a), expert_table=F.expert_table,
    expert_support=lambda N: expert_support(N), writes_datasets="hrcdata expert firefighting-open")
# name -> "module:attribute" of the OpenTeam, or the OpenTeam itself
OPEN_TEAMS: dict = {DOMAIN: FIREFIGHTING_TEAM, "assembly-open": "hrcdata.irl.assembly_open:ASSEMBLY_TEAM"}


def open_team(name: str) -> OpenTeam:
    """The registered open team ``name``; one line naming the choices otherwise."""
    import importlib

    entry = OPEN_TEAMS.get(name)
    if entry is None:
        raise BadInputError(f"no open team {name!r}; registered: {', '.join(OPEN_TEAMS)}")
    if isinstance(entry, str):
        module, attr = entry.split(":")
        entry = OPEN_TEAMS[name] = getattr(importlib.import_module(module), attr)
    return entry
