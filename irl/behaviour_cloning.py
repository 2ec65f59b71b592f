"""Behaviour cloning for the sorting team: one classifier per agent from its local
state to its action, fitted to the expert joint pairs by cross-entropy.

The actors are the Dec-AIRL actors' architecture (two hidden layers of 64 tanh units
on the one-hot factor codes of the local state), so the two differ only in how they
learn: BC maximises the likelihood of the demonstrated actions (forward KL, mode
covering; thesis 2.5) and never sees the dynamics, so states absent from the
demonstrations keep whatever the network generalises to.

An iteration is ``steps_per_iteration`` Adam steps, each on ``batch_size`` pairs drawn
at random with replacement; gradients clipped to ``max_grad_norm``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from hrcdata.irl import sorting_team_env as E
from hrcdata.irl.dec_ppo import StateCodes, mlp
from hrcdata.irl.team_data import TeamDemonstrations
from hrcdata.irl.team_training import TeamLearner, load_modules_state, modules_state


@dataclass(frozen=True)
class BCConfig:
    """Behaviour-cloning hyperparameters (learning rate, batch and clipping as Dec-AIRL's)."""

    iterations: int = 40
    steps_per_iteration: int = 50
    seed: int = 0
    learning_rate: float = 3e-4
    batch_size: int = 128
    max_grad_norm: float = 0.5
    actor_hidden: tuple[int, ...] = (64, 64)

    def __post_init__(self):
        object.__setattr__(self, "actor_hidden", tuple(int(h) for h in self.actor_hidden))
        if min(self.iterations, self.steps_per_iteration, self.batch_size) < 1 or self.learning_rate <= 0:
            raise ValueError("iterations, steps_per_iteration, batch_size and learning_rate must be positive")


class BehaviourCloning(TeamLearner):
    """``fit(demos)``; then ``policies_`` [2, 96, 6], ``metrics_``, ``history_``."""

    name = "bc"
    actor_input = "local"
    config_class = BCConfig

    def _setup(self, demos: TeamDemonstrations) -> None:
        cfg = self.config
        init, rng_seed = np.random.SeedSequence(cfg.seed).spawn(2)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(init.generate_state(1)[0]))
            self.actors_ = nn.ModuleList([mlp(E.LOCAL_FEATURES, cfg.actor_hidden, E.N_ACTIONS, out_gain=0.01)
                                          for _ in E.AGENTS]).to(self.device)
        self.optimizer_ = torch.optim.Adam(self.actors_.parameters(), lr=cfg.learning_rate)
        self.rng_ = np.random.default_rng(rng_seed)
        self._codes = StateCodes(self.device)
        self._states = torch.as_tensor(demos.states, device=self.device)
        self._actions = torch.as_tensor(demos.actions, device=self.device)

    def _iteration(self) -> dict:
        cfg = self.config
        total = 0.0
        for _ in range(cfg.steps_per_iteration):
            idx = torch.as_tensor(self.rng_.integers(len(self._states), size=cfg.batch_size), device=self.device)
            loss = sum(F.cross_entropy(self.actors_[i](self._codes.local[self._states[idx, i]]), self._actions[idx, i])
                       for i in range(2))
            self.optimizer_.zero_grad()
            loss.backward()
            for actor in self.actors_:
                nn.utils.clip_grad_norm_(actor.parameters(), cfg.max_grad_norm)
            self.optimizer_.step()
            total += float(loss.detach())
        return {"bc_loss": total / cfg.steps_per_iteration}

    @torch.no_grad()
    def policy_tables(self) -> np.ndarray:
        codes = self._codes.local
        return np.stack([torch.softmax(actor(codes).double(), -1).cpu().numpy() for actor in self.actors_])

    def _state(self) -> dict:
        return {**modules_state(actors=self.actors_, optimizer=self.optimizer_), "rng": E.rng_state(self.rng_)}

    def _load_state(self, state: dict) -> None:
        load_modules_state(state, actors=self.actors_, optimizer=self.optimizer_)
        E.set_rng_state(self.rng_, state["rng"])
