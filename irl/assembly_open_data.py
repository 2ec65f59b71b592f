"""Expert joint demonstrations of the open assembly team as a trajectory dataset
(``hrcdata expert assembly-open``).

``expert_assembly_dataset(episodes, seed)`` runs the task's scripted expert
(``hrcdata.tasks.assembly.expert_action``) in the vectorised env (``assembly_open_env``),
one episode per team, each with its own order drawn from the seed (or the preset
``order``), until the table is assembled, and returns a ``TrajectoryDataset`` of domain
``assembly-open``, format version 2, agents ``robot`` and ``human``:

- one row per (episode, t, agent) for both agents at every joint step of the episode;
- ``team``: the team id c at step t (1 the robot alone, 3 with the human);
- the human outside the team is ``absent``: ``obs_state`` / ``obs_action`` -1, no ground
  truth, not ``occluded``, confidence 1 (that it is absent is known);
- a present agent's row: its flat local state and action, the truth in ``gt_state`` /
  ``gt_action``; with ``occlusion`` > 0 that share of each agent's steps in the team is
  hidden (``obs_state`` -1, ``occluded``), at random or in one block per episode.

``closed=True`` writes the closed team's expert (both agents present throughout, nobody
leaves: Dec-AIRL's data in Table 7.2). Random draws come from two streams spawned from
``seed``: the orders and the occlusion.
"""

from __future__ import annotations

import numpy as np

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import assembly_open_env as AE
from hrcdata.irl.firefighting_open_env import first_episodes
from hrcdata.tasks import assembly as A

DOMAIN = AE.NAME


def expert_rollouts(episodes: int, seed: int | np.random.SeedSequence = 0, max_steps: int = A.MAX_STEPS,
                    closed: bool = False, order=None) -> dict:
    """The first episode of each of ``episodes`` teams under the scripted expert: arrays
    [episodes, max_steps] ``team``, ``reward``, ``length`` [episodes], ``done`` [episodes]
    (assembled), and [episodes, max_steps, 2] ``local`` / ``action`` (-1 absent), plus
    ``order`` [episodes, 8]."""
    env = AE.AssemblyOpenBatchEnv(episodes, seed=seed, max_steps=max_steps, closed=closed, order=order)
    env.reset()
    orders = env.order.copy()
    return {**first_episodes(env, AE.expert_actions, max_steps), "order": orders}


def expert_assembly_dataset(episodes: int, seed: int = 0, occlusion: float = 0.0, occlusion_mode: str = "random",
                            max_steps: int = A.MAX_STEPS, closed: bool = False, order=None) -> TrajectoryDataset:
    """Expert joint trajectories of the open (or ``closed``) assembly team (module docstring)."""
    from hrcdata import __version__
    from hrcdata.irl.team_data import open_team_steps
    from hrcdata.irl.domains import get_domain

    if episodes < 1 or max_steps < 1:
        raise BadInputError(f"need at least one episode of at least one step, got {episodes} × {max_steps}")
    if occlusion_mode not in ("random", "block"):
        raise BadInputError(f"occlusion mode must be random or block ({DOMAIN} has no cover states), "
                            f"got {occlusion_mode!r}")
    if not 0.0 <= occlusion < 1.0:
        raise BadInputError(f"occlusion must be in [0, 1), got {occlusion}")
    if order is not None:
        try:
            order = A.check_order(order)
        except ValueError as err:
            raise BadInputError(str(err)) from None
    order_seed, occlusion_seed = np.random.SeedSequence(seed).spawn(2)
    occlusion_rng = np.random.default_rng(occlusion_seed)
    roll = expert_rollouts(episodes, order_seed, max_steps, closed, order)
    unfinished = np.flatnonzero(~roll["done"])
    if unfinished.size:
        raise BadInputError(f"{unfinished.size} expert episodes did not assemble the table in {max_steps} steps "
                            f"(first: episode {int(unfinished[0])}); give more steps")
    steps = open_team_steps(roll, A.AGENTS, occlusion, occlusion_mode, occlusion_rng)
    lengths = roll["length"]
    human_steps = (roll["local"][:, :, 1] >= 0).sum(axis=1)
    provenance = {"generator": "hrcdata.irl.assembly_open_data.expert_assembly_dataset",
                  "package_version": __version__, "domain": DOMAIN,
                  "expert": "hrcdata.tasks.assembly.expert_action", "episodes": episodes, "closed": closed,
                  "order": None if order is None else [A.SUBTASKS[j] for j in order],
                  "distinct_orders": int(len({tuple(o) for o in roll["order"]})),
                  "max_steps": max_steps, "occlusion": occlusion, "occlusion_mode": occlusion_mode, "seed": seed,
                  "occluded_share": float(steps.loc[~steps["absent"], "occluded"].mean()),
                  "absent_share": float(steps["absent"].mean()),
                  "mean_return": float(roll["reward"].sum(axis=1).mean()), "mean_length": float(lengths.mean()),
                  "mean_human_steps": float(human_steps.mean())}
    meta = get_domain(DOMAIN).dataset_meta(provenance, agents=A.AGENTS)
    return TrajectoryDataset(meta, steps)
