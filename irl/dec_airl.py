"""Dec-AIRL (thesis chapter 6.1, Algorithm 2 of appendix C) and its centralised baseline.

Discriminator, on the global state s = (s_robot, s_human) and joint action
a = (a_robot, a_human), with networks g(s, a) and h(s) (two hidden layers of 128 ReLU
units each; the thesis's 6.2.2):

    f(s, a, s') = g(s, a) + γ·h(s') − h(s)
    D(s, a, s') = exp(f) / (exp(f) + Π_i π_i(a_i | x_i)),  logit D = f − Σ_i log π_i(a_i | x_i)

trained by binary cross-entropy to tell expert joint pairs (label 1) from the
current policies' (label 0). There are no terminal states (episodes are truncated),
so h(s') is never masked. The common reward handed to the generator is
log D − log(1 − D) = f − Σ_i log π_i (the entropy-regularised reward, Eq. 2.20).

Generator: Dec-PPO (``dec_ppo``): one actor per agent on its local state, a
centralised critic on the global state.

An iteration (Algorithm 2, lines 3–10): roll the policies out for ``n_envs × n_steps``
joint steps, from start states drawn from the demonstrations' first steps; take
``disc_updates`` Adam steps on the discriminator, each on ``disc_batch_size`` expert
and as many policy pairs drawn at random; recompute the reward of every rollout step
with the updated discriminator; run the PPO update on it.

The discriminator/generator update ratio is ``disc_updates`` discriminator steps
(each on 128 + 128 pairs) per generator iteration (one rollout of 2048 joint steps and
10 PPO epochs). The public code used 10. Swept on 25k pairs over 3 seeds
(BENCHMARKS.md, "Dec-AIRL"): 0–3 never reached LBA 0.9 in 60 iterations (the reward
stays near the untrained discriminator's); 10 needed 28 iterations, 20 needed 16, 30
needed 13 and 50 needed 11. At 30 all runs ended at LBA 1. 50 and 100 cost more time
per iteration, and one run at 50 ended at 0.967. Default: 30.

The conditioning mechanism (``AIRLDiscriminator(n_cond=)``, a batch's ``cond``,
``present`` and ``not_done``) makes this learner oDec-AIRL for open teams
(``odec_airl``): it subclasses ``DecAIRL`` and supplies the team's codes, data, rollouts
and scores; Dec-AIRL is the case without them.

``CentralAIRL`` is the same learner with actors on the global state: the
MMDP / MA-AIRL view the thesis compares against (every agent's policy conditions on
both agents' onion, eef and prediction, as in the public code's MMDP env, and not on
the interaction factor of a Dec-MDP local state; during execution the robot sees the
human's part only through its sensors).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_team_env as E
from hrcdata.irl.dec_ppo import DecPPO, DecPPOConfig, mlp
from hrcdata.irl.team_data import TeamDemonstrations
from hrcdata.irl.team_training import TeamLearner, load_modules_state, modules_state


@dataclass(frozen=True)
class AIRLConfig:
    """Dec-AIRL / centralised AIRL / oDec-AIRL hyperparameters (thesis 6.2.1–6.2.2 defaults)."""

    iterations: int = 100  # generator iterations of 2048 joint steps each
    seed: int = 0
    disc_learning_rate: float = 3e-4
    disc_hidden: tuple[int, ...] = (128, 128)
    disc_batch_size: int = 128
    disc_updates: int = 30  # discriminator minibatch steps per generator iteration (tuned; module docstring)
    ppo: DecPPOConfig = field(default_factory=DecPPOConfig)

    def __post_init__(self):
        object.__setattr__(self, "disc_hidden", tuple(int(h) for h in self.disc_hidden))
        if isinstance(self.ppo, dict):
            object.__setattr__(self, "ppo", DecPPOConfig(**self.ppo))
        if min(self.iterations, self.disc_batch_size) < 1 or self.disc_updates < 0:
            raise ValueError("iterations and disc_batch_size must be positive, disc_updates non-negative")


class AIRLDiscriminator(nn.Module):
    """f(s, a, s') = g(s, a) + γ·h(s') − h(s) on one-hot codes of global states and joint actions.

    The conditioning mechanism (open teams, ``odec_airl``): with ``n_cond`` > 0, g and h
    also take a conditioning code (the team id c at s, and c' at s'), f(c, s, a, c', s') =
    g(c, s, a) + γ·(1 − done)·h(c', s') − h(c, s); ``not_done`` masks h(c', s') at terminal
    successors. Without them (the sorting team) it is the plain f above."""

    def __init__(self, hidden: tuple[int, ...], gamma: float, n_state: int = 2 * E.LOCAL_FEATURES,
                 n_action: int = 2 * E.N_ACTIONS, n_cond: int = 0):
        super().__init__()
        self.g = mlp(n_state + n_action + n_cond, hidden, 1, activation=nn.ReLU)
        self.h = mlp(n_state + n_cond, hidden, 1, activation=nn.ReLU)
        self.gamma = float(gamma)

    def forward(self, state: torch.Tensor, action: torch.Tensor, next_state: torch.Tensor,
                cond: torch.Tensor | None = None, next_cond: torch.Tensor | None = None,
                not_done: torch.Tensor | None = None) -> torch.Tensor:
        if cond is None:
            g_in, h_in, h_next_in = torch.cat([state, action], dim=1), state, next_state
        else:
            g_in = torch.cat([state, action, cond], dim=1)
            h_in, h_next_in = torch.cat([state, cond], dim=1), torch.cat([next_state, next_cond], dim=1)
        h_next = self.h(h_next_in).squeeze(-1)
        if not_done is not None:
            h_next = h_next * not_done
        return self.g(g_in).squeeze(-1) + self.gamma * h_next - self.h(h_in).squeeze(-1)


class DecAIRL(TeamLearner):
    """Decentralised AIRL (module docstring). ``fit(demos)``; then ``policies_``
    [2, 96, 6], ``metrics_`` (LBA per agent), ``history_``, ``n_iter_``, ``fit_time_``."""

    name = "dec-airl"
    actor_input = "local"
    config_class = AIRLConfig

    def _setup(self, demos: TeamDemonstrations) -> None:
        cfg = self.config
        init, env_seed, rng_seed = np.random.SeedSequence(cfg.seed).spawn(3)
        init_seed = int(init.generate_state(1)[0])
        self.ppo_ = DecPPO(cfg.ppo, self.actor_input, seed=init_seed, device=self.device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(init_seed + 1)
            self.discriminator_ = AIRLDiscriminator(cfg.disc_hidden, cfg.ppo.gamma).to(self.device)
        self.disc_optimizer_ = torch.optim.Adam(self.discriminator_.parameters(), lr=cfg.disc_learning_rate)
        starts = demos.starts if len(demos.starts) else None
        self.env_ = E.SortingTeamBatchEnv(cfg.ppo.n_envs, env_seed, starts=starts)
        self.env_.reset()
        self.rng_ = np.random.default_rng(rng_seed)
        usable = demos.has_next
        if not usable.any():
            raise BadInputError("no expert pair has a seen successor step; AIRL's f(s, a, s') needs one")
        dev = self.device
        self._expert = {k: torch.as_tensor(v[usable], device=dev) for k, v in
                        (("state", demos.states), ("action", demos.actions), ("next", demos.next_states))}

    # ------------------------------------------------------------------ discriminator
    # A batch of joint pairs is a dict of tensors: "state", "action", "next" (and, with the
    # conditioning mechanism, "cond", "next_cond", "present", "not_done"; ``odec_airl``).
    def _codes(self, batch: dict) -> dict:
        """The discriminator's inputs for a batch of joint pairs."""
        codes = self.ppo_.codes
        return {"state": codes.joint(batch["state"]), "action": codes.joint_action(batch["action"]),
                "next_state": codes.joint(batch["next"])}

    def _f(self, batch: dict) -> torch.Tensor:
        return self.discriminator_(**self._codes(batch))

    def _joint_log_prob(self, batch: dict) -> torch.Tensor:
        """log Π_i π_i(a_i | x_i[, c]) over the agents present (all of them without a mask)."""
        state, action, cond, present = batch["state"], batch["action"], batch.get("cond"), batch.get("present")
        total = 0
        for i in range(len(self.ppo_.codes.agents)):
            lp = self.ppo_.log_probs(state, i, cond).gather(1, action[:, i:i + 1]).squeeze(1)
            total = total + (lp if present is None else torch.where(present[:, i], lp, torch.zeros_like(lp)))
        return total

    def _discriminator_steps(self, policy: dict, log_prob: torch.Tensor) -> dict:
        cfg, dev = self.config, self.device
        n_pol, n_exp = len(policy["state"]), len(self._expert["state"])
        stats = {"disc_loss": 0.0, "disc_expert_accuracy": 0.0, "disc_policy_accuracy": 0.0}
        for _ in range(cfg.disc_updates):
            ip = torch.as_tensor(self.rng_.integers(n_pol, size=cfg.disc_batch_size), device=dev)
            ie = torch.as_tensor(self.rng_.integers(n_exp, size=cfg.disc_batch_size), device=dev)
            expert = {k: v[ie] for k, v in self._expert.items()}
            with torch.no_grad():
                expert_log_prob = self._joint_log_prob(expert)
            logit_e = self._f(expert) - expert_log_prob
            logit_p = self._f({k: v[ip] for k, v in policy.items()}) - log_prob[ip]
            loss = (F.binary_cross_entropy_with_logits(logit_e, torch.ones_like(logit_e))
                    + F.binary_cross_entropy_with_logits(logit_p, torch.zeros_like(logit_p)))
            self.disc_optimizer_.zero_grad()
            loss.backward()
            self.disc_optimizer_.step()
            stats["disc_loss"] += float(loss.detach()) / cfg.disc_updates
            stats["disc_expert_accuracy"] += float((logit_e > 0).float().mean()) / cfg.disc_updates
            stats["disc_policy_accuracy"] += float((logit_p < 0).float().mean()) / cfg.disc_updates
        return stats

    # ------------------------------------------------------------------ one iteration
    def _rollout_pairs(self, rollout) -> dict:
        """A rollout's joint pairs as a batch (tensors [T·n, ...])."""
        dev = self.device
        return {"state": torch.as_tensor(rollout.flat("states"), device=dev),
                "action": torch.as_tensor(rollout.flat("actions"), device=dev),
                "next": torch.as_tensor(rollout.flat("next_states"), device=dev)}

    def _collect(self):
        return self.ppo_.collect(self.env_, self.rng_)

    def _episode_stats(self, rollout) -> dict:
        return rollout.episode_stats()

    def _iteration(self) -> dict:
        rollout = self._collect()
        policy = self._rollout_pairs(rollout)
        # log Π_i π_i of the rollout policies (an absent agent's entry is 0: left out).
        log_prob = torch.as_tensor(rollout.flat("log_probs").sum(axis=1), dtype=torch.float32, device=self.device)
        stats = self._discriminator_steps(policy, log_prob)
        with torch.no_grad():
            reward = (self._f(policy) - log_prob).double().cpu().numpy()
        stats.update(self.ppo_.update(rollout, reward.reshape(rollout.env_reward.shape), self.rng_))
        stats["airl_reward"] = float(reward.mean())
        stats.update({f"episode_{k}": v for k, v in self._episode_stats(rollout).items()})
        return stats

    def policy_tables(self) -> np.ndarray:
        return self.ppo_.policy_tables()

    # ------------------------------------------------------------------ checkpoints
    def _state(self) -> dict:
        env = self.env_.get_state()
        return {"ppo": self.ppo_.state_dict(),
                **modules_state(discriminator=self.discriminator_, disc_optimizer=self.disc_optimizer_),
                "rng": E.rng_state(self.rng_), "env_rng": env["rng"],
                "env_state": torch.as_tensor(env["state"]), "env_t": torch.as_tensor(env["t"])}

    def _load_state(self, state: dict) -> None:
        self.ppo_.load_state_dict(state["ppo"])
        load_modules_state(state, discriminator=self.discriminator_, disc_optimizer=self.disc_optimizer_)
        E.set_rng_state(self.rng_, state["rng"])
        env_state, env_t = state["env_state"].cpu().numpy(), state["env_t"].cpu().numpy()
        if env_state.shape != self.env_.state.shape or env_t.shape != self.env_.t.shape:
            raise ValueError(f"environment state of shape {env_state.shape}, expected {self.env_.state.shape}")
        self.env_.set_state({"state": env_state, "t": env_t, "rng": state["env_rng"]})


class CentralAIRL(DecAIRL):
    """Centralised AIRL baseline: the same learner with actors on the MMDP global state."""

    name = "central-airl"
    actor_input = "global"
