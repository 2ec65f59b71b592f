"""How well learned team policies match the expert and how they behave when executed.

Policy tables: ``[2, 96, 6]`` for decentralised policies (each agent's action
probabilities given its local state) or ``[2, 96, 96, 6]`` for centralised ones (given
the global state, [robot state, human state]); agent order ``robot``, ``human``.

LBA (learned behaviour accuracy, DESIGN.md): the share of states where the learned
policy's action (its first most probable one) is the expert's
(``hrcdata.tasks.sorting.expert_policy``). The states are the joint states a
demonstration of the expert team can contain (the support of its state distribution
from the start distribution, 183 joint states from the uniform start), the same set
for decentralised and centralised learners:
- ``lba``: each of those joint states counts once (the thesis's count "across the
  states of the sort");
- ``lba_occupancy``: weighted by how often the expert team is there (the thesis's
  Table 6.2 measures LBA on states sampled from demonstrations).

``execute``: run the learned robot policy (greedy, as a state machine runs the
table) beside the scripted human, with the robot seeing the human's local state
through a noisy channel, and count adverse interactions, correct and wrong
placements and the evaluation reward per episode (``sorting_team_env``). The channel
is an observation model O [S·A, S·A] (row: the human's true (s, a); column: what the
robot sees; from a dataset, or ``sorting_team.observation_model(flip_rate)``: a known
prediction seen flipped). ``interaction`` says where the robot's own interaction
factor comes from: ``sensed`` (default) - it is part of the robot's local state, which
a Dec-MDP agent observes (the human's reach is seen directly); ``inferred`` - the
robot derives it from its own state and the human state it sees, so the noise reaches
it too. A centralised robot policy also reads the seen human state itself.
"""

from __future__ import annotations

import functools

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_team_env as E

INTERACTION_SOURCES = ("sensed", "inferred")


@functools.lru_cache(maxsize=4)
def evaluation_states(start: str = "uniform") -> tuple[np.ndarray, np.ndarray]:
    """(joint states [k, 2], occupancy weights [k] summing to 1) of the expert team."""
    occ = E.expert_team_occupancy(start)
    pairs = np.argwhere(occ > 0)
    weights = occ[pairs[:, 0], pairs[:, 1]]
    return pairs, weights / weights.sum()


def _check_tables(tables: np.ndarray) -> np.ndarray:
    tables = np.asarray(tables, dtype=np.float64)
    if tables.shape not in ((2, E.N_STATES, E.N_ACTIONS), (2, E.N_STATES, E.N_STATES, E.N_ACTIONS)):
        raise ValueError(f"policy tables must be [2, 96, 6] or [2, 96, 96, 6], got {tables.shape}")
    return tables


def rows(tables: np.ndarray, joint: np.ndarray, agent: int) -> np.ndarray:
    """Action probabilities [n, 6] of ``agent`` in joint states [n, 2] (its table's input)."""
    table = tables[agent]
    return table[joint[:, agent]] if table.ndim == 2 else table[joint[:, 0], joint[:, 1]]


def learned_behavior_accuracy(tables: np.ndarray, start: str = "uniform") -> dict[str, dict[str, float]]:
    """{agent: {"lba", "lba_occupancy"}} (module docstring)."""
    tables = _check_tables(tables)
    pairs, weights = evaluation_states(start)
    out = {}
    for i, agent in enumerate(E.AGENTS):
        agree = rows(tables, pairs, i).argmax(axis=1) == E.EXPERT[i, pairs[:, i]]
        out[agent] = {"lba": float(agree.mean()), "lba_occupancy": float((agree * weights).sum())}
    return out


def state_confusion(observation_model: np.ndarray) -> np.ndarray:
    """[S·A, S] P(seen state | true (s, a)) of an [S·A, S·A] observation model."""
    O = np.asarray(observation_model, dtype=np.float64)
    n = E.N_STATES * E.N_ACTIONS
    if O.shape != (n, n):
        raise BadInputError(f"observation model has shape {O.shape}, expected ({n}, {n}) for sorting-team")
    return O.reshape(n, E.N_STATES, E.N_ACTIONS).sum(axis=2)


def execute(tables: np.ndarray, episodes: int = 200, seed: int = 0, observation_model: np.ndarray | None = None,
            interaction: str = "sensed", start: str = "uniform", max_steps: int = E.MAX_STEPS) -> dict:
    """Per-episode mean and std of adverse interactions, correct and wrong placements
    and the evaluation reward, with the learned robot (greedy) and the scripted human
    (module docstring). Same seed, same episodes for every learner (paired)."""
    tables = _check_tables(tables)
    if interaction not in INTERACTION_SOURCES:
        raise BadInputError(f"interaction must be one of {', '.join(INTERACTION_SOURCES)}, got {interaction!r}")
    confusion = None if observation_model is None else state_confusion(observation_model)
    env_seed, channel_seed = np.random.SeedSequence(seed).spawn(2)
    env = E.SortingTeamBatchEnv(episodes, env_seed, start=start, max_steps=max_steps)
    channel = np.random.default_rng(channel_seed)
    totals = {k: np.zeros(episodes) for k in ("adverse", "correct", "wrong", "return")}
    joint = env.reset()
    from hrcdata.irl.dec_ppo import sample_rows
    for _ in range(max_steps):
        a_h = E.EXPERT[1, joint[:, 1]]
        seen = joint.copy()
        if confusion is not None:
            seen[:, 1] = sample_rows(confusion[joint[:, 1] * E.N_ACTIONS + a_h], channel)
        # The seen pair's interaction factors: the robot's own (sensed) flag, or the one
        # its view of both states implies (inferred).
        seen = E.set_interaction(seen) if interaction == "inferred" else \
            seen % E.N_BASE + E.N_BASE * (joint[:, :1] // E.N_BASE)
        a_r = rows(tables, seen, 0).argmax(axis=1)
        out = env.step(np.stack([a_r, a_h], axis=1))
        for k, v in (("adverse", out["adverse"]), ("correct", out["correct"]), ("wrong", out["wrong"]),
                     ("return", out["reward"])):
            totals[k] += v
        joint = out["state"]
    return {f"{k}_{stat}": float(getattr(np, stat)(v)) for k, v in totals.items() for stat in ("mean", "std")}


def expert_tables() -> np.ndarray:
    """The scripted experts as decentralised policy tables [2, 96, 6]."""
    return E.expert_policies()
