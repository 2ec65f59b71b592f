"""Single-agent onion sorting (thesis, chapter 5.4.2), domain ``sorting-single`` (alias
``sorting``): a human sorts onions off a conveyor. Not the team Dec-MDP of the cell
(``sorting-team``, ``hrcdata.tasks.sorting``): other states, actions and value order.


- States: 48 = onion × eef × pred, flat index ``onion + 4·(eef + 4·pred)``:
  onion ∈ {OnConveyor, InFront, InBin, Picked}, eef (end effector) ∈ {OnConveyor,
  InFront, InBin, AtHome}, pred ∈ {Bad, Good, Unknown} (the blemish prediction).
- Actions: InspectAfterPicking, PlaceOnConveyor, PlaceInBin, Pick, ClaimNewOnion.
- Dynamics (as the thesis's code): Pick an onion on the conveyor → (Picked, AtHome, pred);
  Inspect a held onion → (InFront, InFront, ·) with an unknown prediction becoming Bad
  or Good with probability 0.5 each; PlaceOnConveyor → (OnConveyor, OnConveyor,
  Unknown); PlaceInBin → (InBin, InBin, Unknown); ClaimNewOnion after placing →
  (OnConveyor, AtHome, Unknown). A valid action fails (the state stays) with
  probability 0.05. An action that is not possible in a state leaves the state
  unchanged (the thesis's code sends it to an absorbing sink instead, which a Boltzmann
  expert at β = 0.3 falls into within a few steps).
- Start: (OnConveyor, AtHome, Unknown) = state 44. γ = 0.99.
- Features (Boolean, on (s, a)): good onion placed on conveyor, bad onion placed on
  conveyor, good onion placed in bin, bad onion placed in bin, claim new onion (when
  none is in focus), pick if unknown. True weights [1, −1, −1, 1, 1.5, 0.5].
- Observation model: a known prediction (Bad/Good) is seen flipped with probability
  ``noise`` (0.3, the thesis's estimate; its code uses 0.285); the rest is seen as it is.
- Cover (state-dependent occlusion, ``demos`` mode ``cover``): the states in which the
  sorter holds the onion up, (Picked, AtHome, ·) and (InFront, InFront, ·). The thesis's
  occluded frame (Fig. 5.4e) is one of these, a passer-by blocking the camera while
  "the expert could be placing the onion back on the conveyor or in the bin": the
  decision the features reward is hidden exactly where it is made. About half of an
  expert's steps are in these states.
"""

from __future__ import annotations

import itertools

import numpy as np

from hrcdata.datasets.observation_models import state_noise_model
from hrcdata.datasets.trajectories import StateFactor
from hrcdata.irl.domains import Domain, state_names
from hrcdata.irl.mdp import TabularMDP

ONION = ("OnConveyor", "InFront", "InBin", "Picked")
EEF = ("OnConveyor", "InFront", "InBin", "AtHome")
PRED = ("Bad", "Good", "Unknown")
ACTIONS = ("InspectAfterPicking", "PlaceOnConveyor", "PlaceInBin", "Pick", "ClaimNewOnion")
INSPECT, PLACE_CONVEYOR, PLACE_BIN, PICK, CLAIM = range(5)
ON_CONVEYOR, IN_FRONT, IN_BIN, PICKED = range(4)
AT_HOME = 3
BAD, GOOD, UNKNOWN = range(3)
FEATURES = ("good_on_conveyor", "bad_on_conveyor", "good_in_bin", "bad_in_bin", "claim_new_onion", "pick_if_unknown")
TRUE_WEIGHTS = (1.0, -1.0, -1.0, 1.0, 1.5, 0.5)
FAIL = 0.05
GAMMA = 0.99
DEFAULT_NOISE = 0.3
NAME = "sorting-single"
N_STATES = len(ONION) * len(EEF) * len(PRED)


def index(onion: int, eef: int, pred: int) -> int:
    return onion + 4 * (eef + 4 * pred)


START = index(ON_CONVEYOR, AT_HOME, UNKNOWN)
COVER = tuple(sorted(index(o, e, p) for (o, e) in ((PICKED, AT_HOME), (IN_FRONT, IN_FRONT)) for p in range(3)))


def _holding(onion: int, eef: int) -> bool:
    return (onion, eef) in ((PICKED, AT_HOME), (IN_FRONT, IN_FRONT))


def _can_pick(onion: int, eef: int) -> bool:
    return onion == ON_CONVEYOR and eef in (ON_CONVEYOR, AT_HOME)


def _can_claim(onion: int, eef: int) -> bool:
    return (onion, eef) in ((ON_CONVEYOR, ON_CONVEYOR), (IN_BIN, IN_BIN))


def _outcomes(onion: int, eef: int, pred: int, action: int) -> dict[int, float] | None:
    """Next-state distribution of a valid action before failure, or None if invalid."""
    if action == INSPECT and _holding(onion, eef):
        if pred == UNKNOWN:
            return {index(IN_FRONT, IN_FRONT, BAD): 0.5, index(IN_FRONT, IN_FRONT, GOOD): 0.5}
        return {index(IN_FRONT, IN_FRONT, pred): 1.0}
    if action == PLACE_CONVEYOR and _holding(onion, eef):
        return {index(ON_CONVEYOR, ON_CONVEYOR, UNKNOWN): 1.0}
    if action == PLACE_BIN and _holding(onion, eef):
        return {index(IN_BIN, IN_BIN, UNKNOWN): 1.0}
    if action == PICK and _can_pick(onion, eef):
        return {index(PICKED, AT_HOME, pred): 1.0}
    if action == CLAIM and _can_claim(onion, eef):
        return {index(ON_CONVEYOR, AT_HOME, UNKNOWN): 1.0}
    return None


def transitions(fail: float = FAIL) -> np.ndarray:
    T = np.zeros((N_STATES, len(ACTIONS), N_STATES))
    for onion, eef, pred in itertools.product(range(4), range(4), range(3)):
        s = index(onion, eef, pred)
        for a in range(len(ACTIONS)):
            out = _outcomes(onion, eef, pred, a)
            if out is None:
                T[s, a, s] = 1.0
                continue
            T[s, a, s] += fail
            for s_next, p in out.items():
                T[s, a, s_next] += (1.0 - fail) * p
    return T


def features() -> np.ndarray:
    phi = np.zeros((N_STATES, len(ACTIONS), len(FEATURES)))
    for onion, eef, pred in itertools.product(range(4), range(4), range(3)):
        s = index(onion, eef, pred)
        if _holding(onion, eef) and pred in (GOOD, BAD):
            good = pred == GOOD
            phi[s, PLACE_CONVEYOR, 0 if good else 1] = 1.0
            phi[s, PLACE_BIN, 2 if good else 3] = 1.0
        if _can_claim(onion, eef):
            phi[s, CLAIM, 4] = 1.0
        if _can_pick(onion, eef) and pred == UNKNOWN:
            phi[s, PICK, 5] = 1.0
    return phi


def observation_model(noise: float = DEFAULT_NOISE) -> np.ndarray:
    confusions = {}
    for onion, eef in itertools.product(range(4), range(4)):
        confusions[index(onion, eef, BAD)] = {index(onion, eef, GOOD): float(noise)}
        confusions[index(onion, eef, GOOD)] = {index(onion, eef, BAD): float(noise)}
    return state_noise_model(N_STATES, len(ACTIONS), confusions)


def make() -> Domain:
    factors = (StateFactor("onion", ONION), StateFactor("eef", EEF), StateFactor("pred", PRED))
    start = np.zeros(N_STATES)
    start[START] = 1.0
    mdp = TabularMDP(T=transitions(), features=features(), gamma=GAMMA, start=start,
                     true_weights=np.array(TRUE_WEIGHTS), state_names=state_names(factors),
                     action_names=ACTIONS, name=NAME, feature_names=FEATURES)
    return Domain(NAME, mdp, factors, observation_model, DEFAULT_NOISE, cover_states=COVER)
