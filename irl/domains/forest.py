"""Forest world (thesis, chapter 5.4.1): a fugitive crosses a 4×4 grid to a safe sector.

- States: x + 4·y for sector (x, y), x, y ∈ {0..3} (factors ``x`` then ``y``).
- Actions: N (y+1), E (x+1), W (x−1), S (y−1); a move off the grid stays put. The
  intended move happens with probability 0.9; with 0.1 the fugitive takes one of the
  other three moves instead (1/30 each).
- Features (state-based, any action): river at (1, 1) = state 5, army at (3, 2) = state
  11, goal at (3, 3) = state 15.
- True weights: [−0.5, −1, 1] (the thesis's code; its text says [−0.5, −1, 0.1]).
- γ = 0.99; the start state is uniform over the 13 sectors without a feature.
- Observation model: a hidden tunnel from (2, 3) makes the goal ambiguous — a fugitive
  at the goal (3, 3) is seen at (2, 3) = state 14 with probability ``noise`` (0.3 in the
  seed); everything else is seen as it is.
- Forest cover (state-dependent occlusion, ``demos`` mode ``cover``): the thesis's
  fugitive "is not always visible due to forest cover in some sectors". Cover here is
  the north-east quadrant x, y ≥ 2, states 10, 11, 14, 15 (the army sector, the tunnel
  entrance and the safe sector: the goal is safe because it is covered). The thesis's
  code comments out ``forest_cover = [3, 4, 11]``, but an expert spends only ~5 % of
  its steps there (about 69 % at the goal), so that set cannot realise 10–40 % occlusion;
  pass ``cover_states=(3, 4, 11)`` to ``synthesize_dataset`` to use it anyway.
"""

from __future__ import annotations

import numpy as np

from hrcdata.datasets.observation_models import state_noise_model
from hrcdata.datasets.trajectories import StateFactor
from hrcdata.irl.domains import Domain, state_names
from hrcdata.irl.mdp import TabularMDP

SIZE = 4
ACTIONS = ("N", "E", "W", "S")
MOVES = ((0, 1), (1, 0), (-1, 0), (0, -1))  # (dx, dy) per action
RIVER, ARMY, GOAL, GOAL_SEEN_AS = 5, 11, 15, 14
COVER = (10, 11, 14, 15)
FEATURES = ("river", "army", "goal")
TRUE_WEIGHTS = (-0.5, -1.0, 1.0)
SLIP = 0.1
GAMMA = 0.99
DEFAULT_NOISE = 0.3


def transitions(slip: float = SLIP) -> np.ndarray:
    S, A = SIZE * SIZE, len(ACTIONS)
    T = np.zeros((S, A, S))
    for s in range(S):
        x, y = s % SIZE, s // SIZE
        for a in range(A):
            for b, (dx, dy) in enumerate(MOVES):
                nx, ny = min(max(x + dx, 0), SIZE - 1), min(max(y + dy, 0), SIZE - 1)
                T[s, a, nx + SIZE * ny] += (1.0 - slip) if a == b else slip / (A - 1)
    return T


def observation_model(noise: float = DEFAULT_NOISE) -> np.ndarray:
    return state_noise_model(SIZE * SIZE, len(ACTIONS), {GOAL: {GOAL_SEEN_AS: float(noise)}})


def make() -> Domain:
    S, A = SIZE * SIZE, len(ACTIONS)
    phi = np.zeros((S, A, 3))
    for k, s in enumerate((RIVER, ARMY, GOAL)):
        phi[s, :, k] = 1.0
    start = np.ones(S)
    start[[RIVER, ARMY, GOAL]] = 0.0
    factors = (StateFactor("x", tuple(map(str, range(SIZE)))), StateFactor("y", tuple(map(str, range(SIZE)))))
    mdp = TabularMDP(T=transitions(), features=phi, gamma=GAMMA, start=start / start.sum(),
                     true_weights=np.array(TRUE_WEIGHTS), state_names=state_names(factors),
                     action_names=ACTIONS, name="forest", feature_names=FEATURES)
    return Domain("forest", mdp, factors, observation_model, DEFAULT_NOISE, cover_states=COVER)
