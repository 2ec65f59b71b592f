"""Dec-PPO: decentralised actors, a centralised critic (thesis 6.1.1, MAPPO-style CTDE).

One actor per agent maps its input to a softmax over its six actions. Its input
(``actor_input``):
- ``"local"`` (Dec-PPO): the agent's own local state, interaction factor included;
- ``"global"``: the MMDP state the thesis's centralised baselines (MA-AIRL) condition
  on: both agents' onion, eef and prediction, without the interaction factors (the
  public code's MMDP env, HuRoSorting, has none: there they are a function of the
  global state, and during execution the robot must infer them from what it sees of
  the human);
- ``"global_with_interaction"``: both local states whole (an ablation).
One critic maps the global state (both local states whole) to a value. A state is
fed as the one-hot codes of its factors (13 numbers per local state,
``sorting_team_env.ONEHOT``; 11 without the interaction factor), so nearby states
share weights.

An iteration: ``collect`` rolls the current policies out in a ``SortingTeamBatchEnv``
(``n_envs`` × ``n_steps`` joint steps); the caller supplies the rewards (the AIRL
discriminator's, or the environment's); ``update`` computes advantages by GAE (thesis
3.1.2) and runs ``update_epochs`` epochs of minibatch Adam on

    Σ_i [ −min(ρ_i·Â, clip(ρ_i, 1 ± ε)·Â) − σ·H(π_i) ] + c_v·(V(s) − R̂)²,

with ρ_i = π_i(a_i | x_i) / π_i_old(a_i | x_i), the advantage Â shared by the agents
(one common reward, one centralised critic) and normalised per minibatch, and each
network's gradient clipped to ``max_grad_norm``.

GAE with truncated episodes: δ_t = r_t + γ·V(s'_t) − V(s_t) bootstraps from the true
successor s'_t even where the episode was cut at its step limit (there are no
terminal states), and Â_t = δ_t + γλ·(1 − truncated_t)·Â_{t+1}.

The conditioning mechanism (open teams, thesis 7.2; ``odec_airl``): ``DecPPO(...,
codes=, n_cond=k)`` takes another team's input codes (``StateCodes``' members) and
appends a conditioning code of k numbers (the team id) to every actor's and the
critic's input; a ``Rollout`` then carries ``cond`` / ``next_cond``, the agent-present
mask ``present`` and ``terminated``. A team whose actors each read only their own part of
the conditioning (TB-Dec-AIRL, ``tb_dec_airl``: actor i its belief b_i, the critic the
joint belief) gives its codes ``actor_cond(cond, agent)`` and ``actor_cond_width``; without
them every actor reads the whole code. An absent agent's rows are left out of its
surrogate and entropy (means over the rows where it is present), an agent absent from a
whole minibatch adds no term (its actor gets no gradient), and a terminal successor
is not bootstrapped (δ_t = r_t − V(s_t), and Â stops there). Without them (the sorting
team: no conditioning, every agent present, no terminal states) the update is the one
above, number for number.

The policies are fixed during a rollout and the state space is small, so a rollout
samples from the policies' probability tables in numpy; every random draw comes from
the numpy generator passed in (network initialisation from ``seed``), which makes a
run reproducible and resumable from a checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from hrcdata.irl import sorting_team_env as E
from hrcdata.tasks import sorting as S

ACTOR_INPUTS = E.ACTOR_INPUTS
_NO_INTERACTION = E.LOCAL_FEATURES - len(S.INTERACTIONS)  # one-hot columns before the interaction factor


@dataclass(frozen=True)
class DecPPOConfig:
    """Dec-PPO hyperparameters; defaults from the thesis (6.2.1) and its public code."""

    learning_rate: float = 3e-4
    gamma: float = 0.95
    gae_lambda: float = 0.95
    n_envs: int = 16
    n_steps: int = 128  # per environment: 2048 joint steps per rollout, the public code's
    batch_size: int = 128
    update_epochs: int = 10
    clip_coef: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    actor_hidden: tuple[int, ...] = (64, 64)
    critic_hidden: tuple[int, ...] = (64, 64)

    def __post_init__(self):
        object.__setattr__(self, "actor_hidden", tuple(int(h) for h in self.actor_hidden))
        object.__setattr__(self, "critic_hidden", tuple(int(h) for h in self.critic_hidden))
        if min(self.n_envs, self.n_steps, self.batch_size, self.update_epochs) < 1:
            raise ValueError("n_envs, n_steps, batch_size and update_epochs must be positive")
        if not (0 < self.gamma <= 1 and 0 <= self.gae_lambda <= 1 and self.learning_rate > 0):
            raise ValueError("need 0 < gamma <= 1, 0 <= gae_lambda <= 1 and a positive learning rate")


def mlp(n_in: int, hidden: tuple[int, ...], n_out: int, activation=nn.Tanh, out_gain: float = 1.0) -> nn.Sequential:
    """Fully connected network, orthogonal initialisation (hidden gain √2, output ``out_gain``)."""
    layers, width = [], n_in
    for h in hidden:
        layer = nn.Linear(width, h)
        nn.init.orthogonal_(layer.weight, np.sqrt(2.0))
        nn.init.zeros_(layer.bias)
        layers += [layer, activation()]
        width = h
    out = nn.Linear(width, n_out)
    nn.init.orthogonal_(out.weight, out_gain)
    nn.init.zeros_(out.bias)
    return nn.Sequential(*layers, out)


class StateCodes:
    """One-hot factor codes of local and global states as torch tensors on a device: the
    sorting team's. Another team (``open_teams.OpenTeamCodes``) supplies an object with the
    same members (``agents``, ``n_actions``, ``critic_width``, ``input_width``,
    ``actor_input``, ``joint``, ``joint_action``)."""

    agents = E.AGENTS
    n_actions = E.N_ACTIONS
    critic_width = 2 * E.LOCAL_FEATURES

    def __init__(self, device: torch.device):
        self.local = torch.as_tensor(E.ONEHOT, device=device)
        grid = np.stack(np.meshgrid(np.arange(E.N_STATES), np.arange(E.N_STATES), indexing="ij"), -1).reshape(-1, 2)
        self.all_joint = torch.as_tensor(grid, device=device)  # [96·96, 2], index r·96 + h
        self.device = device

    def joint(self, joint: torch.Tensor) -> torch.Tensor:
        """[n, 2] local indices -> [n, 26] global codes (robot's, then human's)."""
        return torch.cat([self.local[joint[:, 0]], self.local[joint[:, 1]]], dim=1)

    def actor_input(self, joint: torch.Tensor, agent: int, actor_input: str) -> torch.Tensor:
        if actor_input == "local":
            return self.local[joint[:, agent]]
        if actor_input == "global":
            return torch.cat([self.local[joint[:, 0], :_NO_INTERACTION], self.local[joint[:, 1], :_NO_INTERACTION]], 1)
        return self.joint(joint)

    def joint_action(self, action: torch.Tensor) -> torch.Tensor:
        """[n, 2] actions -> [n, 12] one-hot codes (robot's, then human's)."""
        return torch.cat([nn.functional.one_hot(action[:, i], E.N_ACTIONS) for i in range(2)], 1).float()

    @staticmethod
    def input_width(actor_input: str) -> int:
        return {"local": E.LOCAL_FEATURES, "global": 2 * _NO_INTERACTION,
                "global_with_interaction": 2 * E.LOCAL_FEATURES}[actor_input]


@dataclass
class Rollout:
    """One rollout, arrays [T, n, ...] (T = n_steps, n = n_envs)."""

    states: np.ndarray       # [T, n, 2] joint local states
    actions: np.ndarray      # [T, n, 2]
    log_probs: np.ndarray    # [T, n, 2] log π_i(a_i | x_i) of the rollout policies
    next_states: np.ndarray  # [T, n, 2] true successors (also at truncation)
    truncated: np.ndarray    # [T, n] episode cut after this step
    env_reward: np.ndarray   # [T, n] the evaluation reward
    adverse: np.ndarray | None = None      # [T, n] (sorting team)
    correct: np.ndarray | None = None      # [T, n] (sorting team)
    wrong: np.ndarray | None = None        # [T, n] (sorting team)
    # The conditioning mechanism (open teams, ``odec_airl``); None = no extra input, every
    # agent present, no terminal states (the sorting team).
    cond: np.ndarray | None = None         # [T, n, k] extra input of actors and critic (the team id's code)
    next_cond: np.ndarray | None = None    # [T, n, k] the successor's
    present: np.ndarray | None = None      # [T, n, N] agent present (absent: its terms left out)
    terminated: np.ndarray | None = None   # [T, n] the successor is terminal (no bootstrap)

    def flat(self, name: str) -> np.ndarray:
        arr = getattr(self, name)
        return arr.reshape(arr.shape[0] * arr.shape[1], *arr.shape[2:])

    def episode_stats(self, max_steps: int = E.MAX_STEPS) -> dict:
        """Per-episode rates (per ``max_steps`` steps) of the evaluation reward, adverse
        interactions, correct and wrong placements over the rollout."""
        scale = max_steps / self.env_reward.size
        return {"return": float(self.env_reward.sum() * scale), "adverse": float(self.adverse.sum() * scale),
                "correct": float(self.correct.sum() * scale), "wrong": float(self.wrong.sum() * scale)}


def masked_mean(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Mean of x over the rows where ``mask`` holds (no mask: all rows)."""
    if mask is None:
        return x.mean()
    m = mask.to(x.dtype)
    return (x * m).sum() / m.sum()


def sample_rows(probs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One categorical draw per row of probs [n, k] (inverse CDF)."""
    cdf = np.cumsum(probs, axis=1)
    u = rng.random(len(probs)) * cdf[:, -1]
    return np.minimum((cdf < u[:, None]).sum(axis=1), probs.shape[1] - 1)


class DecPPO:
    """Actors and critic for the two agents, their optimiser, and the PPO update."""

    def __init__(self, config: DecPPOConfig = DecPPOConfig(), actor_input: str = "local", seed: int = 0,
                 device: str | torch.device = "cpu", codes=None, n_cond: int = 0):
        if actor_input not in ACTOR_INPUTS:
            raise ValueError(f"actor_input must be one of {ACTOR_INPUTS}, got {actor_input!r}")
        self.config, self.actor_input, self.device = config, actor_input, torch.device(device)
        self.codes = StateCodes(self.device) if codes is None else codes
        self.n_cond = int(n_cond)  # width of the conditioning input appended to actors' and critic's inputs
        n_in = self.codes.input_width(actor_input) + getattr(self.codes, "actor_cond_width", self.n_cond)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.actors = nn.ModuleList([mlp(n_in, config.actor_hidden, self.codes.n_actions, out_gain=0.01)
                                         for _ in self.codes.agents]).to(self.device)
            self.critic = mlp(self.codes.critic_width + self.n_cond, config.critic_hidden, 1,
                              out_gain=1.0).to(self.device)
        params = [*self.actors.parameters(), *self.critic.parameters()]
        self.optimizer = torch.optim.Adam(params, lr=config.learning_rate, eps=1e-5)

    # ------------------------------------------------------------------ policies
    @staticmethod
    def _with(x: torch.Tensor, cond: torch.Tensor | None) -> torch.Tensor:
        """An input with the conditioning appended (none: the input itself)."""
        return x if cond is None else torch.cat([x, cond], dim=1)

    def logits(self, joint: torch.Tensor, agent: int, cond: torch.Tensor | None = None) -> torch.Tensor:
        """Action logits [n, 6] of ``agent`` for joint states [n, 2] (and conditioning [n, k])."""
        if cond is not None and hasattr(self.codes, "actor_cond"):
            cond = self.codes.actor_cond(cond, agent)  # the agent's own part of the conditioning
        return self.actors[agent](self._with(self.codes.actor_input(joint, agent, self.actor_input), cond))

    def log_probs(self, joint: torch.Tensor, agent: int, cond: torch.Tensor | None = None) -> torch.Tensor:
        """log π_agent(· | x[, c]) [n, 6] for joint states [n, 2]."""
        return torch.log_softmax(self.logits(joint, agent, cond), dim=-1)

    def value(self, joint: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        """V(s[, c]) [n] of the centralised critic."""
        return self.critic(self._with(self.codes.joint(joint), cond)).squeeze(-1)

    @torch.no_grad()
    def policy_tables(self) -> np.ndarray:
        """π_i for every input: [2, 96, 6] (local actors) or [2, 96, 96, 6] (global, [robot
        state, human state]); the softmax in float64, so rows sum to 1 to rounding."""
        if self.actor_input == "local":
            states = torch.arange(E.N_STATES, device=self.device)
            joint, shape = torch.stack([states, states], dim=1), (E.N_STATES, E.N_ACTIONS)
        else:
            joint, shape = self.codes.all_joint, (E.N_STATES, E.N_STATES, E.N_ACTIONS)
        return np.stack([torch.softmax(self.logits(joint, i).double(), -1).cpu().numpy().reshape(shape)
                         for i in range(2)])

    @torch.no_grad()
    def value_table(self) -> np.ndarray:
        """V [96, 96] over joint states (robot, human)."""
        v = self.critic(self.codes.joint(self.codes.all_joint)).squeeze(-1)
        return v.double().cpu().numpy().reshape(E.N_STATES, E.N_STATES)

    @staticmethod
    def table_rows(tables: np.ndarray, joint: np.ndarray, agent: int) -> np.ndarray:
        """Rows of a policy table (local [96, 6] or global [96, 96, 6]) for joint states [n, 2]."""
        table = tables[agent]
        return table[joint[:, agent]] if table.ndim == 2 else table[joint[:, 0], joint[:, 1]]

    # ------------------------------------------------------------------ rollout
    def collect(self, env: E.SortingTeamBatchEnv, rng: np.random.Generator) -> Rollout:
        T, n = self.config.n_steps, env.n_envs
        tables = self.policy_tables()
        buf = {k: np.zeros((T, n, 2), dtype=np.int64) for k in ("states", "actions", "next_states")}
        buf["log_probs"] = np.zeros((T, n, 2))
        for k in ("truncated", "adverse"):
            buf[k] = np.zeros((T, n), dtype=bool)
        for k in ("env_reward", "correct", "wrong"):
            buf[k] = np.zeros((T, n))
        joint = env.state.copy()
        for t in range(T):
            buf["states"][t] = joint
            for i in range(2):
                p = self.table_rows(tables, joint, i)
                a = sample_rows(p, rng)
                buf["actions"][t, :, i] = a
                buf["log_probs"][t, :, i] = np.log(np.maximum(p[np.arange(n), a], 1e-30))
            out = env.step(buf["actions"][t])
            buf["next_states"][t] = out["next_state"]
            buf["truncated"][t], buf["adverse"][t] = out["truncated"], out["adverse"]
            buf["env_reward"][t], buf["correct"][t], buf["wrong"][t] = out["reward"], out["correct"], out["wrong"]
            joint = out["state"]
        return Rollout(**buf)

    # ------------------------------------------------------------------ update
    def advantages(self, rollout: Rollout, rewards: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GAE advantages and value targets [T, n] (module docstring)."""
        g, lam = self.config.gamma, self.config.gae_lambda
        if rollout.cond is None:  # the sorting team: the critic tabulated over its 96 × 96 joint states
            V = self.value_table()
            v = V[rollout.states[..., 0], rollout.states[..., 1]]
            v_next = V[rollout.next_states[..., 0], rollout.next_states[..., 1]]
        else:
            with torch.no_grad():
                shape = rollout.env_reward.shape
                v, v_next = (self.value(torch.as_tensor(rollout.flat(s), device=self.device),
                                        torch.as_tensor(rollout.flat(c), dtype=torch.float32, device=self.device)
                                        ).double().cpu().numpy().reshape(shape)
                             for s, c in (("states", "cond"), ("next_states", "next_cond")))
        cut = rollout.truncated
        if rollout.terminated is None:
            delta = rewards + g * v_next - v
        else:  # a terminal successor has no value; the episode ends there
            delta = rewards + g * np.where(rollout.terminated, 0.0, v_next) - v
            cut = cut | rollout.terminated
        adv = np.zeros_like(delta)
        running = np.zeros(delta.shape[1])
        for t in range(delta.shape[0] - 1, -1, -1):
            running = delta[t] + g * lam * (~cut[t]) * running
            adv[t] = running
        return adv, adv + v

    def update(self, rollout: Rollout, rewards: np.ndarray, rng: np.random.Generator) -> dict:
        """PPO epochs on one rollout with the given rewards [T, n]; returns loss metrics."""
        cfg = self.config
        adv, ret = self.advantages(rollout, rewards)
        dev = self.device
        states = torch.as_tensor(rollout.flat("states"), device=dev)
        actions = torch.as_tensor(rollout.flat("actions"), device=dev)
        old_logp = torch.as_tensor(rollout.flat("log_probs"), dtype=torch.float32, device=dev)
        adv_t = torch.as_tensor(adv.reshape(-1), dtype=torch.float32, device=dev)
        ret_t = torch.as_tensor(ret.reshape(-1), dtype=torch.float32, device=dev)
        cond = None if rollout.cond is None else torch.as_tensor(rollout.flat("cond"), dtype=torch.float32, device=dev)
        present = None if rollout.present is None else torch.as_tensor(rollout.flat("present"), device=dev)
        agents = self.codes.agents
        n = len(states)
        sums = {"policy_loss": 0.0, "value_loss": 0.0, **{f"entropy_{agent}": 0.0 for agent in agents},
                "approx_kl": 0.0, "clip_fraction": 0.0}
        steps = 0
        for _ in range(cfg.update_epochs):
            order = torch.as_tensor(rng.permutation(n), device=dev)
            for lo in range(0, n, cfg.batch_size):
                mb = order[lo:lo + cfg.batch_size]
                a = adv_t[mb]
                a = (a - a.mean()) / (a.std(unbiased=False) + 1e-8) if len(mb) > 1 else a
                loss = torch.zeros((), device=dev)
                c = None if cond is None else cond[mb]
                for i, agent in enumerate(agents):
                    # An absent agent's rows are left out of its terms (masked mean); an agent
                    # absent from the whole minibatch adds no term, so its actor gets no gradient.
                    m = None if present is None else present[mb, i]
                    if m is not None and not bool(m.any()):
                        continue
                    logp_all = self.log_probs(states[mb], i, c)
                    logp = logp_all.gather(1, actions[mb, i:i + 1]).squeeze(1)
                    log_ratio = logp - old_logp[mb, i]
                    ratio = log_ratio.exp()
                    pg = masked_mean(torch.max(-a * ratio, -a * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)), m)
                    entropy = masked_mean(-(logp_all.exp() * logp_all).sum(1), m)
                    loss = loss + pg - cfg.ent_coef * entropy
                    with torch.no_grad():
                        sums["policy_loss"] += float(pg)
                        sums[f"entropy_{agent}"] += float(entropy)
                        sums["approx_kl"] += float(masked_mean((ratio - 1) - log_ratio, m)) / len(agents)
                        sums["clip_fraction"] += float(masked_mean(((ratio - 1).abs() > cfg.clip_coef).float(),
                                                                   m)) / len(agents)
                v = self.value(states[mb], c)
                v_loss = 0.5 * ((v - ret_t[mb]) ** 2).mean()
                loss = loss + cfg.vf_coef * v_loss
                sums["value_loss"] += float(v_loss.detach())
                self.optimizer.zero_grad()
                loss.backward()
                for net in (*self.actors, self.critic):
                    nn.utils.clip_grad_norm_(net.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                steps += 1
        return {k: v / steps for k, v in sums.items()}

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {"actors": self.actors.state_dict(), "critic": self.critic.state_dict(),
                "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.actors.load_state_dict(state["actors"])
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
