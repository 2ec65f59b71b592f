"""What the tabular learners share: dataset ↔ MDP checks, the Gaussian prior, the
thesis's gradient ascent, the reward-optimality-region cache and the fitted result.

The learners themselves (``map_birl``, ``mmap_birl``, ``hidden_data_em``) each read
top to bottom in their own file and call into this one.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.config import Range, check_knobs, knob, positive
from hrcdata.errors import BadInputError
from hrcdata.irl import planning
from hrcdata.irl.inference import ObservedTrajectories, encode_observations
from hrcdata.irl.mdp import TabularMDP


# --------------------------------------------------------------------------- data


def resolve_mdp(dataset: TrajectoryDataset, mdp: TabularMDP | None, agent: str | None = None) -> TabularMDP:
    """The MDP to learn in: the one given, else the dataset's registered domain as
    `agent` sees it (multi-agent domains; default the dataset's first agent)."""
    if mdp is None:
        from hrcdata.irl.domains import get_domain
        agent = learning_agent(dataset, agent)
        mdp = get_domain(dataset.meta.domain, dataset.meta.mdp_path).for_agent(agent).mdp
    meta = dataset.meta
    mismatched = [f"{what}: dataset {mine}, MDP {theirs}"
                  for what, mine, theirs in (("states", meta.n_states, mdp.n_states),
                                             ("actions", meta.n_actions, mdp.n_actions)) if mine != theirs]
    if mismatched:
        raise BadInputError(
            f"dataset (domain {meta.domain!r}) and MDP {mdp.name!r} disagree in the number of "
            f"{'; '.join(mismatched)}; the MDP must have exactly the dataset's states and actions")
    return mdp


def learning_agent(dataset: TrajectoryDataset, agent: str | None) -> str:
    """The agent whose trajectories a learner fits: `agent`, else the dataset's only one."""
    agents = dataset.meta.agents
    if agent is None:
        if len(agents) > 1:
            raise BadInputError(f"the dataset has agents {', '.join(agents)}: say which one to learn from (--agent)")
        return agents[0]
    if agent not in agents:
        raise BadInputError(f"agent {agent!r} is not in this dataset (agents: {', '.join(agents)})")
    return agent


def observed_trajectories(dataset: TrajectoryDataset, mdp: TabularMDP, use_noise_model: bool = True,
                          agent: str | None = None) -> ObservedTrajectories:
    """The dataset's observations encoded against its observation model (or taken as exact)."""
    trajs = dataset.trajectories(agent)
    return encode_observations([t.obs_state for t in trajs], [t.obs_action for t in trajs],
                               mdp.n_states, mdp.n_actions,
                               dataset.observation_model_for(agent or dataset.meta.agents[0])
                               if use_noise_model else None)


# --------------------------------------------------------------------------- prior


@dataclass(frozen=True)
class GaussianPrior:
    """Independent N(mean, std²) over each weight (thesis eq. 5.4)."""

    mean: float | np.ndarray
    std: float | np.ndarray

    def __post_init__(self):
        if np.any(np.asarray(self.std) <= 0):
            raise BadInputError(f"prior std must be positive, got {self.std}")

    def log_density(self, theta: np.ndarray) -> float:
        z = (theta - self.mean) / self.std
        return float(np.sum(-0.5 * z**2 - np.log(np.sqrt(2 * np.pi) * np.broadcast_to(self.std, theta.shape))))

    def gradient(self, theta: np.ndarray) -> np.ndarray:
        return -(theta - self.mean) / np.asarray(self.std) ** 2

    def sample(self, k: int, rng: np.random.Generator) -> np.ndarray:
        return rng.normal(np.broadcast_to(self.mean, (k,)), np.broadcast_to(self.std, (k,)))


def posterior_value_and_gradient(prior: GaussianPrior, theta: np.ndarray, log_likelihood: float,
                                 counts: np.ndarray, model: planning.PolicyModel | None) -> tuple[float, np.ndarray | None]:
    """log prior + log likelihood, and its gradient ∇log prior + Σ_{s,a} N(s, a)·∇log π(a|s)
    for (expected) visit counts N — the BIRL gradient whether N is observed or posterior."""
    value = prior.log_density(theta) + float(log_likelihood)
    if model is None:
        return value, None
    return value, prior.gradient(theta) + np.einsum("sa,sak->k", counts, model.grad_log_policy)


@dataclass(frozen=True)
class BoltzmannPriorConfig:
    """What every tabular learner shares, defaults from the thesis's chapter 5.4: the
    expert's Boltzmann temperature β = 0.3 and the Gaussian prior N(μ = −1, σ² = 0.5)
    over each weight (initial weights are a draw from it)."""

    beta: float = knob(0.3, "Boltzmann temperature β of the expert's policy", positive())
    prior_mean: float = knob(-1.0, "Gaussian prior mean of every weight (initial weights are a draw from the prior)",
                             Range())
    prior_std: float = knob(math.sqrt(0.5), "Gaussian prior std of every weight", positive())
    seed: int = knob(0, "seed of the initial weights", Range(0, integer=True))
    verbose: bool = False

    def __post_init__(self):
        check_knobs(self)

    @property
    def prior(self) -> GaussianPrior:
        return GaussianPrior(self.prior_mean, self.prior_std)


@dataclass(frozen=True)
class BIRLConfig(BoltzmannPriorConfig):
    """Hyperparameters of the Bayesian learners (thesis 5.4, appendix B Algorithm 1):
    step δ = 0.01 with decay 0.95; the ascent stops once an accepted step moves no
    weight by more than ε·(1 − γ)/γ or after ``max_iter`` gradient evaluations."""

    step_size: float = knob(0.01, "initial gradient step δ", positive())
    decay: float = knob(0.95, "step decay after a rejected step", Range(0.0, 1.0, lo_open=True))
    q: str = knob("soft", "soft Bellman Q or hard Q*", choices=planning.Q_MODES)
    epsilon: float = knob(0.01, "stopping threshold ε (a step below ε·(1 − γ)/γ ends the ascent)", positive())
    max_iter: int = knob(2000, "cap on gradient evaluations", Range(1, None, integer=True))
    # Choi & Kim's reward-optimality-region cache (appendix B); q="optimal" only.
    cache_regions: bool = knob(False, "reuse Q* inside reward-optimality regions (q=optimal only)")
    # Ascents from this many prior samples, keeping the best log posterior (Algorithm 1
    # uses one; at high noise the posterior can be bimodal, e.g. good/bad swapped).
    n_starts: int = knob(1, "ascents from this many prior samples, best kept", Range(1, None, integer=True),
                         cli="--starts")

    def __post_init__(self):
        super().__post_init__()
        if self.cache_regions and self.q != "optimal":
            raise BadInputError("cache_regions needs q='optimal' (soft Q has no reward-optimality regions)")


# --------------------------------------------------------------------------- Q cache


class RewardRegionCache:
    """Choi & Kim's reward-optimality regions for hard Q* (thesis eq. 2.12, appendix B).

    Within the region of weights where a deterministic policy π stays optimal, Q* = G·θ
    with G = (I − γ·P_π)⁻¹·Φ fixed, so Q* and ∂Q*/∂θ can be reused without planning.
    θ lies in π's region iff Q = G·θ is greedy-consistent with π (policy improvement
    theorem), which is the H^π·R ≤ 0 test. Only Q* and G are reused: the posterior
    gradient still changes inside a region through the Boltzmann policy."""

    def __init__(self, mdp: TabularMDP, max_entries: int = 64):
        self.mdp = mdp
        self.entries: list[tuple[np.ndarray, np.ndarray]] = []  # (greedy actions [S], G [S, A, K])
        self.max_entries = max_entries
        self.hits = 0
        self.misses = 0

    def lookup(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        rows = np.arange(self.mdp.n_states)
        for i, (actions, G) in enumerate(self.entries):
            Q = G @ theta
            best = Q.max(axis=1)
            if np.all(Q[rows, actions] >= best - 1e-10 * (1.0 + np.abs(best))):
                self.hits += 1
                if i:  # most recently used first
                    self.entries.insert(0, self.entries.pop(i))
                return Q, G
        self.misses += 1
        return None

    def add(self, Q: np.ndarray) -> np.ndarray:
        G = planning.q_jacobian(self.mdp, planning.greedy(Q))
        self.entries.insert(0, (Q.argmax(axis=1), G))
        del self.entries[self.max_entries:]
        return G


def make_policy_model_fn(mdp: TabularMDP, config: BIRLConfig) -> Callable[[np.ndarray, bool], planning.PolicyModel]:
    """θ ↦ PolicyModel with a warm start from the last Q (and the region cache if asked)."""
    cache = RewardRegionCache(mdp) if config.cache_regions else None
    last_q: list[np.ndarray | None] = [None]

    def model(theta: np.ndarray, with_gradient: bool = True) -> planning.PolicyModel:
        Q = dQ = None
        if cache is not None:
            hit = cache.lookup(theta)
            if hit is not None:
                Q, dQ = hit
            else:
                Q = planning.optimal_q(mdp, theta, None if last_q[0] is None else planning.greedy(last_q[0]))
                dQ = cache.add(Q)
        pm = planning.policy_model(mdp, theta, config.beta, config.q, warm_q=last_q[0],
                                   with_gradient=with_gradient, Q=Q, dQ=dQ)
        last_q[0] = pm.Q
        return pm

    model.cache = cache  # type: ignore[attr-defined]
    return model


# --------------------------------------------------------------------------- ascent


@dataclass
class AscentResult:
    theta: np.ndarray
    value: float
    n_iter: int
    n_evaluations: int
    converged: bool
    history: list[float] = field(default_factory=list)


def gradient_ascent(objective: Callable[[np.ndarray], tuple[float, np.ndarray]], theta0: np.ndarray,
                    config: BIRLConfig, gamma: float, label: str = "") -> AscentResult:
    """The thesis's ascent θ ← θ + δ·∇ with step decay, made monotone.

    A step that lowers the objective is rejected and δ shrinks by ``decay`` (the thesis
    shrinks δ every iteration whether or not the step helped, which can stop short of
    the optimum or overshoot); an accepted step lets δ grow back by 1/decay. Stops when
    an accepted step moves every weight by less than ε·(1 − γ)/γ (Algorithm 1, line 10).
    """
    tol = config.epsilon * (1.0 - gamma) / max(gamma, 1e-12)
    theta = np.asarray(theta0, dtype=np.float64).copy()
    value, grad = objective(theta)
    if not np.isfinite(value):
        raise BadInputError("the data have probability 0 under the initial weights; check the dataset against the MDP")
    step = config.step_size
    history = [value]
    evaluations = 1
    converged = False
    it = 0
    t0 = time.perf_counter()
    while evaluations < config.max_iter:
        it += 1
        proposal = theta + step * grad
        new_value, new_grad = objective(proposal)
        evaluations += 1
        if np.isfinite(new_value) and new_value >= value:
            moved = float(np.max(np.abs(proposal - theta)))
            theta, value, grad = proposal, new_value, new_grad
            history.append(value)
            step = step / config.decay
            if moved < tol:
                converged = True
                break
        else:
            step *= config.decay
            if step * float(np.max(np.abs(grad))) < tol * 1e-3:
                # The step can no longer move the weights: a (numerical) optimum.
                converged = True
                break
        if config.verbose and it % 100 == 0:
            print(f"{label} iteration {it}: log posterior {value:.6f}, step {step:.3g}, "
                  f"{time.perf_counter() - t0:.1f}s", file=sys.stderr)
    return AscentResult(theta, value, it, evaluations, converged, history)


# --------------------------------------------------------------------------- result


class FittedLearnerMixin:
    """Attributes every fitted tabular learner exposes (scikit-learn style, trailing _)."""

    weights_: np.ndarray
    policy_: np.ndarray  # Boltzmann policy [S, A] at the learned weights
    q_values_: np.ndarray
    log_posterior_: float
    n_iter_: int
    converged_: bool
    fit_time_: float
    mdp_: TabularMDP

    def _set_policy(self, mdp: TabularMDP, weights: np.ndarray, beta: float, q: str) -> None:
        self.mdp_ = mdp
        self.weights_ = np.asarray(weights, dtype=np.float64)
        self.q_values_ = planning.q_values(mdp, self.weights_, beta, q)
        self.policy_ = planning.boltzmann(self.q_values_, beta)

    def _fit_by_ascent(self, mdp: TabularMDP, objective, t0: float, cache=None) -> None:
        """Run the thesis's ascent from a prior sample and store the fitted attributes."""
        cfg = self.config  # type: ignore[attr-defined]
        rng = np.random.default_rng(cfg.seed)
        result = None
        for _ in range(cfg.n_starts):
            theta0 = cfg.prior.sample(mdp.n_features, rng)
            run = gradient_ascent(objective, theta0, cfg, mdp.gamma, label=getattr(self, "name", ""))
            if result is None or run.value > result.value:
                result = run
        self._set_policy(mdp, result.theta, cfg.beta, cfg.q)
        self.log_posterior_ = result.value
        self.n_iter_ = result.n_iter
        self.n_evaluations_ = result.n_evaluations
        self.converged_ = result.converged
        self.history_ = result.history
        self.cache_ = cache
        self.fit_time_ = time.perf_counter() - t0

    @property
    def hyperparameters(self) -> dict:
        from dataclasses import asdict
        return asdict(self.config)  # type: ignore[attr-defined]
