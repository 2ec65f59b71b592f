"""Synthetic expert demonstrations in the trajectory-dataset format (DESIGN.md).

``synthesize_dataset("sorting", 12, 135, occlusion=0.2, noise=0.3, seed=0)`` samples
expert trajectories in a registered domain from its true reward, hides a fraction of
the steps, passes every visible (s, a) through the domain's observation model at the
given noise level and returns a ``TrajectoryDataset`` (ground truth kept in
``gt_state``/``gt_action``, the observation model stored with it). Same arguments and
seed, same bytes.

Occlusion modes are those of ``hrcdata.datasets.degrade.occlusion_mask`` (``random``,
``block``, ``cover``); ``cover`` hides only steps whose true state is one of the
domain's ``cover_states`` (the dataset's ``occluded`` column gives the realised share).

Random draws come from three independent streams spawned from ``seed``: the expert
trajectories, the occlusion masks and the observation noise. So datasets that differ
only in ``occlusion`` (or ``occlusion_mode``) share the same expert trajectories and
the same noisy observation of every step (paired designs), and random/cover masks
are nested: the steps hidden at 20 % are among those hidden at 30 %.

The expert is the optimal policy of the true reward (uniform over tied optimal
actions), as BIRL assumes of a demonstrator; ``expert_beta`` makes it a Boltzmann
expert over soft Q instead.
"""

from __future__ import annotations

import numpy as np

from hrcdata.datasets.degrade import corrupt, occlusion_mask, sample_rows
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import planning
from hrcdata.irl.domains import Domain, get_domain
from hrcdata.irl.mdp import TabularMDP

def expert_policy(mdp: TabularMDP, weights: np.ndarray, beta: float | None = None) -> np.ndarray:
    """π_E [S, A]: uniform over the optimal actions of Q*, or softmax(β·Q_soft) if β is given."""
    if beta is not None:
        return planning.boltzmann(planning.soft_q(mdp, weights, beta), beta)
    Q = planning.optimal_q(mdp, weights)
    best = Q.max(axis=1, keepdims=True)
    optimal = Q >= best - 1e-9 * (1.0 + np.abs(best))
    return optimal / optimal.sum(axis=1, keepdims=True)


def sample_trajectories(mdp: TabularMDP, policy: np.ndarray, n: int, length: int,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """True states and actions [n, length] of n episodes under the policy."""
    states = np.empty((n, length), dtype=np.int64)
    actions = np.empty((n, length), dtype=np.int64)
    s = sample_rows(np.broadcast_to(mdp.start, (n, mdp.n_states)), rng)
    for t in range(length):
        a = sample_rows(policy[s], rng)
        states[:, t], actions[:, t] = s, a
        if t + 1 < length:
            s = sample_rows(mdp.T[s, a], rng)
    return states, actions


def synthesize_dataset(domain: str | Domain, n_trajectories: int, length: int, occlusion: float = 0.0,
                       noise: float | None = None, seed: int = 0, occlusion_mode: str = "random",
                       expert_beta: float | None = None, mdp_path: str | None = None,
                       cover_states=None, agent: str | None = None) -> TrajectoryDataset:
    """Expert demonstrations in ``domain`` (a registered name, or a Domain), occluded and
    corrupted; ``noise=None`` uses the domain's default level, 0 means exact observations.
    ``cover_states`` overrides the domain's cover states for ``occlusion_mode="cover"``;
    ``agent`` picks the agent of a multi-agent domain (``sorting-team``: its local view)."""
    dom = domain if isinstance(domain, Domain) else get_domain(domain, mdp_path)
    dom = dom.for_agent(agent)
    mdp = dom.mdp
    if mdp.true_weights is None:
        raise BadInputError(f"domain {dom.name!r} has no true weights to generate an expert from")
    if n_trajectories < 1 or length < 1:
        raise BadInputError(f"need at least one trajectory of at least one step, got {n_trajectories} × {length}")
    noise = dom.default_noise if noise is None else float(noise)
    if not 0.0 <= noise <= 1.0:
        raise BadInputError(f"noise must be in [0, 1], got {noise}")
    streams = np.random.SeedSequence(seed).spawn(3)
    trajectory_rng, occlusion_rng, noise_rng = (np.random.default_rng(s) for s in streams)
    states, actions = sample_trajectories(mdp, expert_policy(mdp, mdp.true_weights, expert_beta),
                                          n_trajectories, length, trajectory_rng)
    cover = dom.cover_states if cover_states is None else tuple(int(s) for s in cover_states)
    if occlusion_mode == "cover" and not cover:
        raise BadInputError(f"domain {dom.name!r} has no cover states; pass cover_states for occlusion mode 'cover'")
    hidden = occlusion_mask(n_trajectories, length, occlusion, occlusion_mode, occlusion_rng, states, cover)
    O = dom.observation_model(noise) if noise > 0 else None
    obs_s, obs_a = corrupt(states, actions, O, mdp.n_actions, noise_rng)
    obs_s[hidden], obs_a[hidden] = -1, -1
    from hrcdata import __version__
    provenance = {
        "generator": "hrcdata.irl.demos.synthesize_dataset", "package_version": __version__,
        "domain": dom.name, "n_trajectories": n_trajectories, "length": length,
        "occlusion": occlusion, "occlusion_mode": occlusion_mode, "noise": noise, "seed": seed,
        "occluded_share": float(hidden.mean()),
        "expert": "optimal" if expert_beta is None else f"boltzmann(beta={expert_beta})",
        "true_weights": [float(w) for w in mdp.true_weights],
    }
    episodes = [{"obs_state": obs_s[i], "obs_action": obs_a[i], "gt_state": states[i], "gt_action": actions[i]}
                for i in range(n_trajectories)]
    if occlusion_mode == "cover":
        provenance["cover_states"] = list(cover)
    return TrajectoryDataset.from_arrays(dom.dataset_meta(provenance, agents=(dom.agent,)), episodes, agent=dom.agent,
                                         observation_model=O)
