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

The open teams (``OPEN_TEAMS``, an ``OpenTeam`` each: ``firefighting-open`` and
``assembly-open``), their demonstrations (``OpenTeamDemonstrations``) and their LBA
(``open_team_lba``) are ``hrcdata.irl.open_teams``. The learner takes the team from its
demonstrations' domain: its local states' factor sizes (the one-hot codes), its batch
env, its terminal rule and its expert's support for LBA; nothing else differs.
"""

from __future__ import annotations

import numpy as np
import torch

from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_team_env as E
from hrcdata.irl.dec_airl import AIRLConfig, AIRLDiscriminator, DecAIRL
from hrcdata.irl.dec_ppo import DecPPO, Rollout, sample_rows
from hrcdata.irl.open_teams import (DOMAIN, OpenTeam, OpenTeamCodes, OpenTeamDemonstrations, feasible_teams, open_team,
                                    open_team_lba, team_code, team_members)
from hrcdata.irl.team_training import load_modules_state, modules_state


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
