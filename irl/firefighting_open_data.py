"""Expert joint demonstrations of the open firefighting team as a trajectory dataset.

``expert_open_team_dataset(episodes, max_agents, seed)`` runs the scripted expert
(``firefighting_open.expert_action``) in the vectorised env (``firefighting_open_env``)
until every episode ends (every fire out; the expert always gets there well inside
``max_steps``) and returns a ``TrajectoryDataset`` of domain ``firefighting-open``, format
version 2, with agents ``agent_0`` … ``agent_{N-1}`` (N = ``max_agents``):

- one row per (episode, t, agent) for every possible agent, at every joint step t of
  the episode (the agents step together: (episode, t) is a joint step);
- ``team``: the team id c at step t (bit i = agent i), the same in all rows of a step;
- an agent not yet called is ``absent``: ``obs_state`` / ``obs_action`` -1, no ground
  truth, not ``occluded``, confidence 1 (that it is absent is known);
- a present agent's row: its flat local state and action, the truth in ``gt_state`` /
  ``gt_action``; with ``occlusion`` > 0 that share of each agent's steps in the team is
  hidden (``obs_state`` -1, ``occluded``), at random or in one block per episode, with
  the dataset layer's ``occlusion_mask``. There is no observation noise (the domain has
  no noise model; ``domains.firefighting_open`` says why).

Random draws come from two streams spawned from ``seed``: the start cells and the
occlusion, so datasets that differ only in occlusion share the same expert episodes.
"""

from __future__ import annotations

import numpy as np

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import firefighting_open as F
from hrcdata.irl import firefighting_open_env as FE

DOMAIN = F.NAME


def expert_rollouts(episodes: int, max_agents: int, seed: int | np.random.SeedSequence = 0,
                    max_steps: int = F.MAX_STEPS, call_rule: str = "pays", closed: bool = False) -> dict:
    """The first episode of each of ``episodes`` teams under the scripted expert: arrays
    [episodes, max_steps] ``team``, ``reward``, ``length`` [episodes] (its steps), ``done``
    [episodes] (every fire out), and [episodes, max_steps, N] ``local`` (-1 absent) and
    ``action`` (-1 absent); entries past an episode's length are -1 (team 0). ``closed``:
    the closed team's episodes (every agent present from t = 0), from the same start cells."""
    env = FE.FirefightingOpenBatchEnv(episodes, max_agents, seed=seed, max_steps=max_steps, closed=closed)
    env.reset()
    return FE.first_episodes(env, lambda local, team: FE.expert_actions(local, team, max_agents, call_rule), max_steps)


def expert_open_team_dataset(episodes: int, max_agents: int = 3, seed: int = 0, occlusion: float = 0.0,
                             occlusion_mode: str = "random", max_steps: int = F.MAX_STEPS,
                             closed: bool = False) -> TrajectoryDataset:
    """Expert joint trajectories of the open firefighting team (module docstring); with
    ``closed``, of the closed team (every agent present throughout: what `hrcdata train
    dec-airl` trains the Table 7.1 baseline on), from the same start cells."""
    from hrcdata import __version__
    from hrcdata.irl.team_data import open_team_steps
    from hrcdata.irl.domains import get_domain

    names = F.agents(max_agents)
    if episodes < 1 or max_steps < 1:
        raise BadInputError(f"need at least one episode of at least one step, got {episodes} × {max_steps}")
    if occlusion_mode == "cover":
        raise BadInputError(f"occlusion mode 'cover' needs cover states, which {DOMAIN} does not define; "
                            f"use random or block")
    if not 0.0 <= occlusion < 1.0:
        raise BadInputError(f"occlusion must be in [0, 1), got {occlusion}")
    trajectory_seed, occlusion_seed = np.random.SeedSequence(seed).spawn(2)
    occlusion_rng = np.random.default_rng(occlusion_seed)
    roll = expert_rollouts(episodes, max_agents, trajectory_seed, max_steps, closed=closed)
    unfinished = np.flatnonzero(~roll["done"])
    if unfinished.size:
        raise BadInputError(f"{unfinished.size} expert episodes did not put every fire out in {max_steps} steps "
                            f"(first: episode {int(unfinished[0])}); give more steps")
    steps = open_team_steps(roll, names, occlusion, occlusion_mode, occlusion_rng)
    present_rows = ~steps["absent"]
    provenance = {"generator": "hrcdata.irl.firefighting_open_data.expert_open_team_dataset",
                  "package_version": __version__, "domain": DOMAIN,
                  "expert": "hrcdata.irl.firefighting_open.expert_action", "episodes": episodes,
                  "max_agents": max_agents, "closed": closed, "max_steps": max_steps, "occlusion": occlusion,
                  "occlusion_mode": occlusion_mode, "seed": seed,
                  "occluded_share": float(steps.loc[present_rows, "occluded"].mean()),
                  "absent_share": float(steps["absent"].mean()),
                  "mean_return": float(roll["reward"].sum(axis=1).mean()),
                  "mean_length": float(roll["length"].mean())}
    meta = get_domain(DOMAIN).dataset_meta(provenance, agents=names)
    return TrajectoryDataset(meta, steps)
