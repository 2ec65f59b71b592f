"""The open assembly team (``hrcdata.tasks.assembly``, thesis 7.3.2) as oDec-AIRL sees it:
the ``OpenTeam`` entry ``ASSEMBLY_TEAM`` (``open_teams.OPEN_TEAMS["assembly-open"]``) and
the expert's support for LBA.

- Agents ``robot`` (bit 0 of the team id) and ``human`` (bit 1); datasets always list
  both (the team size is 2); team ids 1 and 3 occur (``open_teams.feasible_teams(2)``).
- Local states: the task's 231 (TaskName, TaskStatus, Collab), one-hot per factor (21
  numbers); actions: its eight.
- Terminal pairs: a dataset holds no row for the assembled table, so an episode's last
  joint pair ends it when its joint action drives a leg's second screw (both agents at
  (ScrewLeg_i, HalfScrewed), one HoldInPlace and the other ScrewIn). Every valid order
  ends on a leg's screwing, so an expert episode's last pair is one; an extracted
  recording cut exactly after a first leg's screws would be read as finished (its
  successor's h masked), the only case this rule gets wrong.
- LBA support (``expert_support``): the expert is deterministic given its order, so the
  (team id, agent, local state) triples it reaches from the 70 valid orders are every
  state a held-out expert episode can contain; weights: how often.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from hrcdata.irl import assembly_open_env as AE
from hrcdata.irl.open_teams import OpenTeam
from hrcdata.tasks import assembly as A


def terminal_pairs(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """[n] whether joint pairs (states, actions [n, 2], -1 absent) drive a leg's second
    screw (module docstring)."""
    s = np.maximum(states, 0)
    name, status, _ = AE.decode(s)
    legs = (name[:, 0] == A.Name.ScrewLeg1) | (name[:, 0] == A.Name.ScrewLeg2)
    both = (states >= 0).all(axis=1) & (name[:, 0] == name[:, 1]) & legs & \
        (status == A.Status.HalfScrewed).all(axis=1)
    pair = ((actions[:, 0] == A.Action.HoldInPlace) & (actions[:, 1] == A.Action.ScrewIn)) | \
        ((actions[:, 0] == A.Action.ScrewIn) & (actions[:, 1] == A.Action.HoldInPlace))
    return both & pair


@functools.lru_cache(maxsize=2)
def expert_support(max_agents: int = 2, closed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(triples [k, 3] of (team id, agent, local state), occupancy weights [k]) the expert
    team (``closed``: the closed team's) reaches, over the 70 valid orders."""
    counts: dict[tuple[int, int, int], int] = {}
    for order in A.valid_orders():
        for state, _, _ in A.rollout(A.start_state(order=order, closed=closed)):
            for i, local in enumerate(state.locals()):
                if local >= 0:
                    key = (state.team, i, local)
                    counts[key] = counts.get(key, 0) + 1
    keys = np.array(sorted(counts), dtype=np.int64)
    return keys, np.array([counts[tuple(k)] for k in keys], dtype=np.float64)


def _expert_table(max_agents: int = 2) -> np.ndarray:
    return A.expert_table()


def env_state(env) -> dict:
    return {f"env_{k}": torch.as_tensor(v) for k, v in env.get_state().items()}


def load_env_state(env, state: dict) -> None:
    env.set_state({k: state[f"env_{k}"].cpu().numpy() for k in ("order", "done", "local", "t")})


ASSEMBLY_TEAM = OpenTeam(
    name=AE.NAME, all_agents=A.AGENTS, team_sizes=(2,), factor_sizes=AE.FACTOR_SIZES, action_names=A.ACTIONS,
    make_env=lambda n, N, seed: AE.AssemblyOpenBatchEnv(n, seed=seed), env_state=env_state,
    load_env_state=load_env_state, terminal=terminal_pairs, expert_table=_expert_table,
    expert_support=lambda N: expert_support(N), writes_datasets="hrcdata expert assembly-open")
