"""oDec-AIRL: Dec-AIRL for open teams (thesis 7.2, Algorithm 3 of appendix D), on the
open urban firefighting team (``firefighting_open``, thesis 7.3.1).

It is ``dec_airl.DecAIRL`` with the conditioning mechanism of ``dec_ppo`` and
``dec_airl`` switched on, not a copy: the same discriminator, actors, critic, PPO
update and training harness, given

- a conditioning input, the team id c (the bitmask of the agents present) as a one-hot
  code of 2^N numbers, appended to the inputs of the discriminator's g and h, of every
  actor and of the critic:

      f(c, s, a, c', s') = g(c, s, a) + γ·(1 − done)·h(c', s') − h(c, s)
      logit D = f − Σ_{i ∈ c} log π_i(a_i | c, s_i)

  (``done``: the successor is terminal, every fire out; the sorting team has none);
- an agent-present mask: an absent agent has no local state and takes no action. Its
  terms are left out: of the policy product in D (and in the reward f − Σ log π_i), of
  the PPO loss (its clipped surrogate and entropy are means over the rows where it is
  present; absent from a whole minibatch, its actor gets no gradient), and its blocks of
  the joint state and joint action codes that D and the critic read are zero (its
  absence is said by c, not by a made-up state).

Dec-AIRL on the sorting team is the special case with no conditioning, every agent
present and no terminal states (``tests/test_irl_odec_airl.py`` holds the two equal).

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
from hrcdata.irl import sorting_team_env as E
from hrcdata.irl.dec_airl import AIRLConfig, AIRLDiscriminator, DecAIRL
from hrcdata.irl.dec_ppo import DecPPO, Rollout, sample_rows
from hrcdata.irl.team_training import load_modules_state, modules_state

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


# ---------------------------------------------------------------------------- the learner
@torch.no_grad()
def actor_tables(ppo: DecPPO, team: OpenTeam, max_agents: int) -> np.ndarray:
    """[N, 2^N, S, A] the actors' action probabilities over every (team id, local state)
    (NaN where the agent is not in the team or the team cannot occur)."""
    N, S = max_agents, team.n_states
    tables = np.full((N, 1 << N, S, team.n_actions), np.nan)
    states = torch.arange(S, device=ppo.device)
    joint = states[:, None].expand(S, N)
    for c_id in feasible_teams(N):
        c = torch.as_tensor(team_code(np.full(S, c_id), N), device=ppo.device)
        for i in team_members(c_id, N):
            tables[i, c_id] = torch.softmax(ppo.logits(joint, i, c).double(), -1).cpu().numpy()
    return tables


def model_policy_tables(model_dir, doc: dict) -> np.ndarray:
    """The full policy [N, 2^N, S, A] of an open-team model folder (``team_model.
    write_open_team_model``) from its checkpoint's actors: every (team id, local state),
    those the demonstrations never visited too. ``doc``: its model.json. Bad folders are
    one line."""
    from pathlib import Path

    path = Path(model_dir) / str(doc.get("checkpoint") or "checkpoint.pt")
    team = open_team(str(doc.get("domain")))
    try:
        config = AIRLConfig(**doc["config"])
        N = len(doc["agents"])
    except (KeyError, TypeError, ValueError) as err:
        raise BadInputError(f"{Path(model_dir) / 'model.json'}: no usable config and agents ({err})") from None
    if not path.is_file():
        raise BadInputError(f"{path}: missing; the full policy comes from the checkpoint's actors (train again)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)["state"]["ppo"]
        ppo = DecPPO(config.ppo, "local", device="cpu", codes=OpenTeamCodes(N, torch.device("cpu"), team),
                     n_cond=1 << N)
        ppo.load_state_dict(state)
    except Exception as err:  # a damaged zip, another learner's state: several exception types
        raise BadInputError(f"{path}: unreadable actors ({type(err).__name__}: "
                            f"{str(err).splitlines()[0] if str(err) else ''})") from None
    return actor_tables(ppo, team, N)


class ODecAIRL(DecAIRL):
    """oDec-AIRL (module docstring). ``fit(OpenTeamDemonstrations)``; then ``policies_``
    [N, 2^N, 7560, 6] (NaN where the agent is not in the team or the team cannot occur),
    ``metrics_`` (LBA per agent), ``history_``, ``n_iter_``, ``fit_time_``."""

    name = "odec-airl"
    domain = DOMAIN
    actor_input = "local"
    config_class = AIRLConfig

    @staticmethod
    def read_demonstrations(path) -> OpenTeamDemonstrations:
        return OpenTeamDemonstrations.read(path)

    def _setup(self, demos: OpenTeamDemonstrations) -> None:
        if not isinstance(demos, OpenTeamDemonstrations):
            raise BadInputError(f"odec-airl trains on {DOMAIN} demonstrations (OpenTeamDemonstrations), "
                                f"got {type(demos).__name__}")
        cfg, dev = self.config, self.device
        N = self.max_agents_ = demos.max_agents
        self.team_ = team = open_team(demos.domain)
        self.domain = team.name
        init, env_seed, rng_seed = np.random.SeedSequence(cfg.seed).spawn(3)
        init_seed = int(init.generate_state(1)[0])
        codes = OpenTeamCodes(N, dev, team)
        self.ppo_ = DecPPO(cfg.ppo, "local", seed=init_seed, device=dev, codes=codes, n_cond=1 << N)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(init_seed + 1)
            self.discriminator_ = AIRLDiscriminator(cfg.disc_hidden, cfg.ppo.gamma, n_state=codes.critic_width,
                                                    n_action=N * team.n_actions, n_cond=1 << N).to(dev)
        self.disc_optimizer_ = torch.optim.Adam(self.discriminator_.parameters(), lr=cfg.disc_learning_rate)
        self.env_ = self._make_env(cfg.ppo.n_envs, N, env_seed)
        self.env_.reset()
        self.rng_ = np.random.default_rng(rng_seed)
        usable = demos.has_next
        if not usable.any():
            raise BadInputError("no expert pair has a seen successor step; AIRL's f(s, a, s') needs one")
        nxt = np.where(demos.terminal[:, None], -1, demos.next_states)[usable]
        nxt_team = np.where(demos.terminal, 0, demos.next_team)[usable]
        self._expert = self._batch(demos.states[usable], demos.actions[usable], demos.team[usable], nxt, nxt_team,
                                   demos.terminal[usable])

    def _make_env(self, n_envs: int, max_agents: int, seed):
        """The batch env the rollouts run in (the open team's; ``odec_experiments``'
        closed-team baselines override it)."""
        return self.team_.make_env(n_envs, max_agents, seed)

    def _batch(self, states, actions, team, next_states, next_team, terminal) -> dict:
        dev, N = self.device, self.max_agents_
        return {"state": torch.as_tensor(states, device=dev),
                "action": torch.as_tensor(np.maximum(actions, 0), device=dev),
                "next": torch.as_tensor(next_states, device=dev),
                "cond": torch.as_tensor(team_code(team, N), device=dev),
                "next_cond": torch.as_tensor(team_code(np.maximum(next_team, 0), N), device=dev),
                "present": torch.as_tensor(states >= 0, device=dev),
                "not_done": torch.as_tensor(~np.asarray(terminal, dtype=bool), dtype=torch.float32, device=dev)}

    # ------------------------------------------------------------------ discriminator inputs
    def _codes(self, batch: dict) -> dict:
        codes = self.ppo_.codes
        return {"state": codes.joint(batch["state"]), "action": codes.joint_action(batch["action"], batch["present"]),
                "next_state": codes.joint(batch["next"]), "cond": batch["cond"], "next_cond": batch["next_cond"],
                "not_done": batch["not_done"]}

    # ------------------------------------------------------------------ rollouts
    @torch.no_grad()
    def _collect(self) -> Rollout:
        T, n, N, env = self.config.ppo.n_steps, self.env_.n_envs, self.max_agents_, self.env_
        buf = {k: np.zeros((T, n, N), dtype=np.int64) for k in ("states", "actions", "next_states")}
        buf["log_probs"] = np.zeros((T, n, N))
        buf["present"] = np.zeros((T, n, N), dtype=bool)
        buf["cond"] = np.zeros((T, n, 1 << N), dtype=np.float32)
        buf["next_cond"] = np.zeros_like(buf["cond"])
        for k in ("truncated", "terminated"):
            buf[k] = np.zeros((T, n), dtype=bool)
        buf["env_reward"] = np.zeros((T, n))
        local, team = env.local, env.team
        for t in range(T):
            present = local >= 0
            cond = team_code(team, N)
            buf["states"][t], buf["present"][t], buf["cond"][t] = local, present, cond
            x = torch.as_tensor(local, device=self.device)
            c = torch.as_tensor(cond, device=self.device)
            for i in range(N):
                p = torch.softmax(self.ppo_.logits(x, i, c).double(), -1).cpu().numpy()
                a = sample_rows(p, self.rng_)
                buf["actions"][t, :, i] = np.where(present[:, i], a, 0)
                buf["log_probs"][t, :, i] = np.where(present[:, i], np.log(np.maximum(p[np.arange(n), a], 1e-30)), 0.0)
            out = env.step(buf["actions"][t])
            buf["next_states"][t] = out["next_local"]
            buf["next_cond"][t] = team_code(out["next_team"], N)
            buf["truncated"][t], buf["terminated"][t] = out["truncated"], out["terminated"]
            buf["env_reward"][t] = out["reward"]
            local, team = out["local"], out["team"]
        return Rollout(**buf)

    def _rollout_pairs(self, rollout: Rollout) -> dict:
        dev = self.device
        return {"state": torch.as_tensor(rollout.flat("states"), device=dev),
                "action": torch.as_tensor(rollout.flat("actions"), device=dev),
                "next": torch.as_tensor(rollout.flat("next_states"), device=dev),
                "cond": torch.as_tensor(rollout.flat("cond"), device=dev),
                "next_cond": torch.as_tensor(rollout.flat("next_cond"), device=dev),
                "present": torch.as_tensor(rollout.flat("present"), device=dev),
                "not_done": torch.as_tensor(~rollout.flat("terminated"), dtype=torch.float32, device=dev)}

    def _episode_stats(self, rollout: Rollout) -> dict:
        """Per finished episode: the evaluation return, length and agents present."""
        ends = max(int(rollout.terminated.sum() + rollout.truncated.sum()), 1)
        return {"return": float(rollout.env_reward.sum() / ends), "length": float(rollout.env_reward.size / ends),
                "agents": float(rollout.present.sum(axis=2).mean()),
                "finished": float(rollout.terminated.sum() / ends)}

    # ------------------------------------------------------------------ policies and scores
    def policy_tables(self) -> np.ndarray:
        return actor_tables(self.ppo_, self.team_, self.max_agents_)

    def score(self, tables: np.ndarray) -> dict:
        return open_team_lba(tables, self.max_agents_, domain=self.team_.name)

    # ------------------------------------------------------------------ checkpoints
    def _state(self) -> dict:
        return {"ppo": self.ppo_.state_dict(),
                **modules_state(discriminator=self.discriminator_, disc_optimizer=self.disc_optimizer_),
                "rng": E.rng_state(self.rng_), "env_rng": E.rng_state(self.env_.rng),
                **self.team_.env_state(self.env_)}

    def _load_state(self, state: dict) -> None:
        self.ppo_.load_state_dict(state["ppo"])
        load_modules_state(state, discriminator=self.discriminator_, disc_optimizer=self.disc_optimizer_)
        E.set_rng_state(self.rng_, state["rng"])
        self.team_.load_env_state(self.env_, state)
        E.set_rng_state(self.env_.rng, state["env_rng"])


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
