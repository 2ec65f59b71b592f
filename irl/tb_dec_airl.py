"""TB-Dec-AIRL (thesis 8.1.2, Algorithm 4 of appendix E) on the typed sorting team
(``sorting_typed``).

It is ``dec_airl.DecAIRL`` with the conditioning mechanism of ``dec_ppo`` and
``dec_airl`` (the one ``odec_airl`` switched on for the team id), the conditioning being
the agents' beliefs b = (b_robot, b_human), each b_i the belief module's distribution over
the other agent's type (``belief``):

- discriminator on (s, b, a, s', b'): f = g(s, b, a) + γ·h(s', b') − h(s, b),
  logit D = f − Σ_i log π_i(a_i | s_i, b_i); reward log D − log(1 − D) = f − Σ_i log π_i;
- actors π_i(a_i | s_i, b_i): each reads its own local state and its own belief only
  (``TypedCodes.actor_cond``: the agent's part of the conditioning);
- a centralised critic on (s, b).

Algorithm 4: line 1 loads the pretrained belief module B_φ (``hrcdata train belief``);
line 4 passes the expert trajectories through it once (each agent's GRU along the other's
observed actions: the expert belief trajectories b̂^E of Eq. 8.2); line 3 steps the
rollouts with it (each agent's GRU advanced by the other's action every step, reset at an
episode's start); lines 5-11 are Dec-AIRL's iteration, unchanged (``DecAIRL._iteration``).
φ stays fixed while the policies and the discriminator train ("Given fixed belief
parameters (ϕ)", 8.1.2).

Dec-AIRL on the typed team (``TypedDecAIRL``, Table 8.1's baseline, "which has no
belief"): the same learner with an empty conditioning (width 0): actors on s_i, critic on
s, discriminator on (s, a, s'), in the same environment and on the same expert pairs.

Model folder (``write_typed_model``): model.json (actor input ``local+belief``, the belief
model it used and its fingerprint), policy_<agent>.csv with columns ``state``, ``belief``
(b(the other's type 1) at the bin centre, ``BELIEF_BINS`` bins) and one per action: the
table over state and binned belief; checkpoint.pt.

LBA (``typed_lba``): per agent, over the distinct (local state, belief bin) pairs of 100
held-out expert episodes (seed ``LBA_SEED``; beliefs from the belief module, as the
learned policy would have them), the share where the table's first most probable action
is the expert's (its most frequent one there).
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_team_env as E
from hrcdata.irl import sorting_typed as T
from hrcdata.irl.belief import START, BeliefModule
from hrcdata.irl.dec_airl import AIRLConfig, AIRLDiscriminator, DecAIRL
from hrcdata.irl.dec_ppo import DecPPO, Rollout, sample_rows
from hrcdata.irl.sorting_typed_data import TypedEpisodes
from hrcdata.irl.team_training import load_modules_state, modules_state

BELIEF_BINS = 11  # b(type 1) at 0, 0.1, ..., 1
LBA_SEED = 2_147_483_000
LBA_EPISODES = 100


class TypedCodes:
    """Input codes of the typed team (``dec_ppo.StateCodes``' members): a local state as the
    one-hot codes of its six factors (17 numbers), and the per-agent slice of the
    conditioning (``actor_cond``: agent i's belief, ``width`` numbers)."""

    agents = T.AGENTS
    n_actions = T.N_ACTIONS
    critic_width = 2 * T.LOCAL_FEATURES

    def __init__(self, device: torch.device, width: int):
        self.local = torch.as_tensor(T.ONEHOT, device=device)
        self.width = self.actor_cond_width = int(width)
        self.device = device

    def input_width(self, actor_input: str) -> int:
        if actor_input != "local":
            raise ValueError("typed actors condition on the agent's local state and belief only")
        return T.LOCAL_FEATURES

    def actor_input(self, joint: torch.Tensor, agent: int, actor_input: str) -> torch.Tensor:
        return self.local[joint[:, agent]]

    def actor_cond(self, cond: torch.Tensor, agent: int) -> torch.Tensor:
        return cond[:, agent * self.width:(agent + 1) * self.width]

    def joint(self, joint: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.local[joint[:, 0]], self.local[joint[:, 1]]], dim=1)

    def joint_action(self, action: torch.Tensor) -> torch.Tensor:
        return torch.cat([nn.functional.one_hot(action[:, i], T.N_ACTIONS) for i in range(2)], 1).float()


@dataclass(frozen=True)
class TypedDemonstrations:
    """Expert episodes and the belief module that reads them (Algorithm 4's inputs)."""

    episodes: TypedEpisodes
    belief: BeliefModule

    @property
    def counts(self) -> dict:
        seen = self.episodes.seen
        return {**self.episodes.counts, "pairs": int(seen.sum()),
                "pairs_with_successor": int((seen[:, :-1] & seen[:, 1:]).sum()),
                "occluded_pairs": int((~seen).sum())}

    def fingerprint(self) -> str:
        return hashlib.sha256((self.episodes.fingerprint() + self.belief.fingerprint()).encode()).hexdigest()

    def beliefs(self) -> np.ndarray:
        """b̂^E [E, T, 2, 2]: each agent's belief along the other's observed actions (Eq. 8.2)."""
        return np.stack([self.belief.beliefs(self.episodes.actions[:, :, 1 - i], i) for i in range(2)], axis=2)


def belief_bin(b1: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(np.asarray(b1) * (BELIEF_BINS - 1)), 0, BELIEF_BINS - 1).astype(np.int64)


@functools.lru_cache(maxsize=4)
def _lba_rollouts():
    return T.expert_rollouts(LBA_EPISODES, seed=LBA_SEED)


def lba_support(belief: BeliefModule) -> tuple[np.ndarray, np.ndarray]:
    """(pairs [k, 3] of (agent, local state, belief bin), the expert's action there [k]) on
    the held-out expert episodes (module docstring)."""
    roll = _lba_rollouts()
    rows = []
    for i in range(2):
        b = belief.beliefs(roll["actions"][:, :, 1 - i], i)[..., 1]
        rows.append(np.stack([np.full(b.size, i), roll["states"][:, :, i].ravel(), belief_bin(b).ravel(),
                              roll["actions"][:, :, i].ravel()], axis=1))
    rows = np.concatenate(rows)
    keys, inverse = np.unique(rows[:, :3], axis=0, return_inverse=True)
    counts = np.zeros((len(keys), T.N_ACTIONS), dtype=np.int64)
    np.add.at(counts, (inverse.ravel(), rows[:, 3]), 1)
    return keys, counts.argmax(axis=1)


def typed_lba(tables: np.ndarray, support: tuple[np.ndarray, np.ndarray]) -> dict:
    """LBA per agent of tables [2, 384, bins, 10] on ``lba_support``'s pairs."""
    keys, expert = support
    bins = np.minimum(keys[:, 2], tables.shape[2] - 1)
    hit = tables[keys[:, 0], keys[:, 1], bins].argmax(axis=1) == expert
    return {agent: {"lba": float(hit[keys[:, 0] == i].mean()), "states": int((keys[:, 0] == i).sum())}
            for i, agent in enumerate(T.AGENTS)}


class TBDecAIRL(DecAIRL):
    """TB-Dec-AIRL (module docstring). ``fit(TypedDemonstrations)``; then ``policies_``
    [2, 384, 11, 10] (state × belief bin), ``metrics_`` (LBA per agent), ``history_``,
    ``n_iter_``, ``fit_time_``."""

    name = "tb-dec-airl"
    uses_belief = True
    config_class = AIRLConfig

    @property
    def width(self) -> int:
        return 2 if self.uses_belief else 0

    def _setup(self, demos: TypedDemonstrations) -> None:
        if not isinstance(demos, TypedDemonstrations):
            raise BadInputError(f"{self.name} trains on typed demonstrations with a belief module, "
                                f"got {type(demos).__name__}")
        cfg, dev = self.config, self.device
        init, env_seed, rng_seed = np.random.SeedSequence(cfg.seed).spawn(3)
        init_seed = int(init.generate_state(1)[0])
        codes = TypedCodes(dev, self.width)
        self.belief_ = demos.belief
        self.ppo_ = DecPPO(cfg.ppo, "local", seed=init_seed, device=dev, codes=codes, n_cond=2 * self.width)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(init_seed + 1)
            self.discriminator_ = AIRLDiscriminator(cfg.disc_hidden, cfg.ppo.gamma, n_state=codes.critic_width,
                                                    n_action=2 * T.N_ACTIONS, n_cond=2 * self.width).to(dev)
        self.disc_optimizer_ = torch.optim.Adam(self.discriminator_.parameters(), lr=cfg.disc_learning_rate)
        ep = demos.episodes
        seen = ep.seen
        starts = ep.states[:, 0][seen[:, 0]]
        self.env_ = T.SortingTypedBatchEnv(cfg.ppo.n_envs, env_seed, starts=starts if len(starts) else None)
        self.env_.reset()
        self.hidden_ = self.belief_.start(self.env_.n_envs)
        self.cond_ = self._start_beliefs(self.env_.n_envs)
        self.rng_ = np.random.default_rng(rng_seed)
        pair = seen[:, :-1] & seen[:, 1:]
        if not pair.any():
            raise BadInputError("no expert pair has a seen successor step; AIRL's f(s, a, s') needs one")
        b = self._cond_of(demos.beliefs())  # [E, T, 2·width]
        self._expert = {"state": torch.as_tensor(ep.states[:, :-1][pair], device=dev),
                        "action": torch.as_tensor(ep.actions[:, :-1][pair], device=dev),
                        "next": torch.as_tensor(ep.states[:, 1:][pair], device=dev),
                        "cond": torch.as_tensor(b[:, :-1][pair], dtype=torch.float32, device=dev),
                        "next_cond": torch.as_tensor(b[:, 1:][pair], dtype=torch.float32, device=dev)}
        self.support_ = lba_support(self.belief_)

    def _cond_of(self, beliefs: np.ndarray) -> np.ndarray:
        """The conditioning code [..., 2·width] of beliefs [..., 2 agents, 2 types]."""
        return beliefs.reshape(*beliefs.shape[:-2], 4)[..., :2 * self.width].astype(np.float32) \
            if self.uses_belief else np.zeros((*beliefs.shape[:-2], 0), dtype=np.float32)

    def _start_beliefs(self, n: int) -> np.ndarray:
        """[n, 2, 2] both agents' beliefs at an episode's start (after the START token); the
        hidden states in ``hidden_`` become the START token's."""
        out = np.zeros((n, 2, 2))
        for i in range(2):
            self.hidden_[i], out[:, i] = self.belief_.step(self.hidden_[i], np.full(n, START), i)
        return out

    # ------------------------------------------------------------------ discriminator inputs
    def _codes(self, batch: dict) -> dict:
        codes = self.ppo_.codes
        return {"state": codes.joint(batch["state"]), "action": codes.joint_action(batch["action"]),
                "next_state": codes.joint(batch["next"]), "cond": batch["cond"], "next_cond": batch["next_cond"]}

    # ------------------------------------------------------------------ rollouts
    def _advance_beliefs(self, actions: np.ndarray, restart: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both GRUs one step on the other's actions [n, 2]: (the successor's beliefs, the
        beliefs at the next state, reset where an episode restarts)."""
        nxt = np.zeros((len(actions), 2, 2))
        for i in range(2):
            self.hidden_[i], nxt[:, i] = self.belief_.step(self.hidden_[i], actions[:, 1 - i], i)
        current = nxt.copy()
        if restart.any():
            keep = [h.clone() for h in self.hidden_]
            for i in range(2):
                h0 = torch.zeros_like(self.hidden_[i][restart])
                h0, current[restart, i] = self.belief_.step(h0, np.full(int(restart.sum()), START), i)
                keep[i][torch.as_tensor(restart)] = h0
            self.hidden_ = keep
        return nxt, current

    @torch.no_grad()
    def _collect(self) -> Rollout:
        Tn, n, env = self.config.ppo.n_steps, self.env_.n_envs, self.env_
        w = 2 * self.width
        buf = {k: np.zeros((Tn, n, 2), dtype=np.int64) for k in ("states", "actions", "next_states")}
        buf["log_probs"] = np.zeros((Tn, n, 2))
        buf["cond"], buf["next_cond"] = np.zeros((Tn, n, w), np.float32), np.zeros((Tn, n, w), np.float32)
        buf["truncated"], buf["adverse"] = np.zeros((Tn, n), bool), np.zeros((Tn, n), bool)
        for k in ("env_reward", "correct", "wrong"):
            buf[k] = np.zeros((Tn, n))
        joint, beliefs = env.state.copy(), self.cond_
        for t in range(Tn):
            cond = self._cond_of(beliefs)
            buf["states"][t], buf["cond"][t] = joint, cond
            x, c = torch.as_tensor(joint, device=self.device), torch.as_tensor(cond, device=self.device)
            for i in range(2):
                p = torch.softmax(self.ppo_.logits(x, i, c).double(), -1).cpu().numpy()
                a = sample_rows(p, self.rng_)
                buf["actions"][t, :, i] = a
                buf["log_probs"][t, :, i] = np.log(np.maximum(p[np.arange(n), a], 1e-30))
            out = env.step(buf["actions"][t])
            nxt_b, beliefs = self._advance_beliefs(buf["actions"][t], out["truncated"])
            buf["next_states"][t], buf["next_cond"][t] = out["next_state"], self._cond_of(nxt_b)
            buf["truncated"][t], buf["adverse"][t] = out["truncated"], out["adverse"]
            buf["env_reward"][t], buf["correct"][t], buf["wrong"][t] = out["reward"], out["correct"], out["wrong"]
            joint = out["state"]
        self.cond_ = beliefs
        return Rollout(**buf)

    def _rollout_pairs(self, rollout: Rollout) -> dict:
        dev = self.device
        return {"state": torch.as_tensor(rollout.flat("states"), device=dev),
                "action": torch.as_tensor(rollout.flat("actions"), device=dev),
                "next": torch.as_tensor(rollout.flat("next_states"), device=dev),
                "cond": torch.as_tensor(rollout.flat("cond"), device=dev),
                "next_cond": torch.as_tensor(rollout.flat("next_cond"), device=dev)}

    # ------------------------------------------------------------------ policies and scores
    @torch.no_grad()
    def policy_tables(self) -> np.ndarray:
        """π_i over (local state, belief bin): [2, 384, 11, 10] (one bin without a belief)."""
        bins = BELIEF_BINS if self.uses_belief else 1
        s = torch.arange(T.N_STATES, device=self.device).repeat_interleave(bins)
        joint = torch.stack([s, s], dim=1)
        b1 = torch.linspace(0, 1, BELIEF_BINS, device=self.device, dtype=torch.float32).repeat(T.N_STATES)
        belief = torch.stack([1 - b1, b1], dim=1)
        cond = torch.cat([belief, belief], dim=1) if self.uses_belief else torch.zeros(len(s), 0, device=self.device)
        return np.stack([torch.softmax(self.ppo_.logits(joint, i, cond).double(), -1).cpu().numpy()
                         .reshape(T.N_STATES, bins, T.N_ACTIONS) for i in range(2)])

    def score(self, tables: np.ndarray) -> dict:
        return typed_lba(tables, self.support_)

    def act(self, joint: np.ndarray, beliefs: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Joint actions [n, 2] in joint states [n, 2] with beliefs [n, 2, 2]: sampled from
        the actors (``rng``) or their first most probable action (None)."""
        with torch.no_grad():
            x = torch.as_tensor(joint, device=self.device)
            c = torch.as_tensor(self._cond_of(beliefs), device=self.device)
            out = np.zeros((len(joint), 2), dtype=np.int64)
            for i in range(2):
                logits = self.ppo_.logits(x, i, c).double()
                out[:, i] = (logits.argmax(-1).cpu().numpy() if rng is None else
                             sample_rows(torch.softmax(logits, -1).cpu().numpy(), rng))
        return out

    # ------------------------------------------------------------------ checkpoints
    def _state(self) -> dict:
        env = self.env_.get_state()
        return {"ppo": self.ppo_.state_dict(),
                **modules_state(discriminator=self.discriminator_, disc_optimizer=self.disc_optimizer_),
                "rng": E.rng_state(self.rng_), "env_rng": env["rng"], "env_state": torch.as_tensor(env["state"]),
                "env_t": torch.as_tensor(env["t"]), "belief_hidden": torch.stack(self.hidden_),
                "beliefs": torch.as_tensor(self.cond_)}

    def _load_state(self, state: dict) -> None:
        self.ppo_.load_state_dict(state["ppo"])
        load_modules_state(state, discriminator=self.discriminator_, disc_optimizer=self.disc_optimizer_)
        E.set_rng_state(self.rng_, state["rng"])
        self.env_.set_state({"state": state["env_state"].cpu().numpy(), "t": state["env_t"].cpu().numpy(),
                             "rng": state["env_rng"]})
        hidden = state["belief_hidden"].cpu()
        if hidden.shape != torch.stack(self.hidden_).shape:
            raise ValueError(f"belief hidden states of shape {tuple(hidden.shape)}, expected "
                             f"{tuple(torch.stack(self.hidden_).shape)}")
        self.hidden_ = [hidden[i].clone() for i in range(2)]
        self.cond_ = state["beliefs"].cpu().numpy()


class TypedDecAIRL(TBDecAIRL):
    """Dec-AIRL on the typed team: no belief (module docstring)."""

    name = "typed-dec-airl"
    uses_belief = False


# ---------------------------------------------------------------------------- evaluation
def execute(act, belief: BeliefModule | None, episodes: int = 1000, seed: int = 0,
            max_steps: int = T.MAX_STEPS) -> dict:
    """Roll ``act(joint [n, 2], beliefs [n, 2, 2]) -> actions`` out for ``episodes`` episodes
    in parallel, beliefs from ``belief`` (None: the exact Eq. 8.1 filters). Per episode:
    ``sorted`` (onions placed), ``reward`` (the evaluation reward, +1 / −1 per placement),
    ``adverse``."""
    env = T.SortingTypedBatchEnv(episodes, seed, max_steps=max_steps)
    joint = env.reset()
    sorted_, reward, adverse = np.zeros(episodes), np.zeros(episodes), np.zeros(episodes)
    if belief is None:
        preds = [f.reset(episodes) for f in T.FILTERS]
        beliefs = np.stack([T.FILTERS[i].type_belief(preds[i]) for i in range(2)], axis=1)
    else:
        hidden = belief.start(episodes)
        beliefs = np.zeros((episodes, 2, 2))
        for i in range(2):
            hidden[i], beliefs[:, i] = belief.step(hidden[i], np.full(episodes, START), i)
    for _ in range(max_steps):
        actions = act(joint, beliefs)
        out = env.step(actions)
        sorted_ += out["placed"]
        reward += out["correct"] - out["wrong"]
        adverse += out["adverse"]
        if belief is None:
            preds = [T.FILTERS[i].update(preds[i], actions[:, 1 - i]) for i in range(2)]
            beliefs = np.stack([T.FILTERS[i].type_belief(preds[i]) for i in range(2)], axis=1)
        else:
            for i in range(2):
                hidden[i], beliefs[:, i] = belief.step(hidden[i], actions[:, 1 - i], i)
        joint = out["state"]
    return {"sorted": sorted_, "reward": reward, "adverse": adverse}


def expert_act(joint: np.ndarray, beliefs: np.ndarray) -> np.ndarray:
    return T.expert_actions(joint, beliefs[:, 0, 1])


# ---------------------------------------------------------------------------- model folder
def write_typed_model(out: str | Path, learner: TBDecAIRL, dataset=None, belief_path=None) -> dict:
    """model.json, policy_<agent>.csv (state × belief bin) and checkpoint.pt, atomically."""
    import dataclasses

    import pandas as pd

    from hrcdata import __version__
    from hrcdata.fileio import write_dir_atomically
    from hrcdata.irl.team_model import CHECKPOINT_FILE, MODEL_FILE, MODEL_FORMAT, policy_file

    tables = learner.policies_
    bins = tables.shape[2]
    centres = np.linspace(0, 1, BELIEF_BINS) if bins > 1 else np.array([np.nan])
    doc = {"format": MODEL_FORMAT, "learner": learner.name, "domain": T.NAME, "agents": list(T.AGENTS),
           "action_names": list(T.ACTIONS), "actor_input": "local+belief" if learner.uses_belief else "local",
           "conditioning": ("each agent's belief over the other's type (b(type 0), b(type 1)) from the belief "
                            "module; actor i reads its own, critic and discriminator both"
                            if learner.uses_belief else "none"),
           "belief_bins": [float(c) for c in centres] if bins > 1 else None,
           "belief_model": None if belief_path is None else str(belief_path),
           "belief_fingerprint": learner.belief_.fingerprint(),
           "policy_files": {a: policy_file(a) for a in T.AGENTS}, "checkpoint": CHECKPOINT_FILE,
           "dataset": None if dataset is None else str(dataset), "dataset_fingerprint": learner.demos_.fingerprint(),
           "demonstrations": learner.demos_.counts, "config": dataclasses.asdict(learner.config),
           "device": str(learner.device), "torch_version": torch.__version__, "package_version": __version__,
           "iterations": int(learner.n_iter_), "fit_time_s": round(float(learner.fit_time_), 3),
           "metrics": {"lba": learner.metrics_}, "history": learner.history_}

    def write_into(tmp: Path):
        for i, agent in enumerate(T.AGENTS):
            frame = pd.DataFrame({"state": np.repeat(np.arange(T.N_STATES), bins),
                                  "belief": np.tile(centres, T.N_STATES)})
            for a, name in enumerate(T.ACTIONS):
                frame[name] = tables[i, :, :, a].ravel()
            frame.to_csv(tmp / policy_file(agent), index=False, float_format="%.10g")
        learner.save_checkpoint(tmp / CHECKPOINT_FILE, learner.fit_time_)
        (tmp / MODEL_FILE).write_text(json.dumps(doc, indent=2) + "\n")

    write_dir_atomically(Path(out), write_into)
    return doc
