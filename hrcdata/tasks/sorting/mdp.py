"""The collaborative onion-sorting Dec-MDP: local states, actions, dynamics and the expert.

Each agent (robot, human) has a factored local state of four variables (thesis,
chapter 6.2.2):

    onion        {Unknown, OnConveyor, InFront, AtHome}   where the onion in focus is
    eef          {InBin, OnConveyor, InFront, AtHome}     where the hand / gripper is
    prediction   {Unknown, Bad, Good}                     the agent's belief about it
    interaction  {0, 1}                                   both agents contend for the belt
                                                           (`is_interaction`; deviates from
                                                           the public code, see there)

4 * 4 * 3 * 2 = 96 local states, and six actions {Noop, Detect, Pick, Inspect,
PlaceOnConveyor, PlaceInBin}. Value and action orders are those of the thesis's
public Dec-MDP code (prasuchit/ma-gym, DecHuRoSorting), so indices are comparable.

Flat index (mixed radix, first factor fastest):

    state_index = onion + 4 * (eef + 4 * (prediction + 3 * interaction))

so onion = index % 4, eef = (index // 4) % 4, prediction = (index // 16) % 3,
interaction = index // 48. The dataset layer's (s, a) index is s * 6 + a.

Dynamics (`transition`): Noop keeps the state; Detect finds an onion on the belt and
sees a blemish with probability DETECT_BAD (0.4, else Good); Pick brings it home;
Inspect shows it in front, where a Bad onion stays Bad with INSPECT_BAD_STAYS_BAD
(0.9) and a Good one turns out Bad with INSPECT_GOOD_TURNS_BAD (0.3), as in the
public code; PlaceOnConveyor and PlaceInBin leave the hand at the belt / the bin with
nothing in focus. The interaction factor of a next state is set from both agents'
next states (`with_interaction`).

Pure Python: used by the simulator, the labelers and the Dec-MDP learners.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "ONION_LOCATIONS",
    "EEF_LOCATIONS",
    "PREDICTIONS",
    "INTERACTIONS",
    "ACTIONS",
    "AGENTS",
    "STATE_FACTORS",
    "N_LOCAL_STATES",
    "N_ACTIONS",
    "Onion",
    "Eef",
    "Prediction",
    "Action",
    "LocalState",
    "encode_state",
    "decode_state",
    "action_index",
    "contends_for_belt",
    "is_interaction",
    "with_interaction",
    "is_valid_action",
    "next_states",
    "DETECT_BAD",
    "INSPECT_BAD_STAYS_BAD",
    "INSPECT_GOOD_TURNS_BAD",
    "transition",
    "expert_policy",
    "expert_policy_table",
]

ONION_LOCATIONS: tuple[str, ...] = ("Unknown", "OnConveyor", "InFront", "AtHome")
EEF_LOCATIONS: tuple[str, ...] = ("InBin", "OnConveyor", "InFront", "AtHome")
PREDICTIONS: tuple[str, ...] = ("Unknown", "Bad", "Good")
INTERACTIONS: tuple[str, ...] = ("0", "1")
ACTIONS: tuple[str, ...] = ("Noop", "Detect", "Pick", "Inspect", "PlaceOnConveyor", "PlaceInBin")
AGENTS: tuple[str, ...] = ("robot", "human")

# Factor names in index order (first fastest) and their value names.
STATE_FACTORS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("onion", ONION_LOCATIONS),
    ("eef", EEF_LOCATIONS),
    ("prediction", PREDICTIONS),
    ("interaction", INTERACTIONS),
)
N_ONION, N_EEF, N_PRED, N_INTERACTION = 4, 4, 3, 2
N_LOCAL_STATES = N_ONION * N_EEF * N_PRED * N_INTERACTION  # 96
N_ACTIONS = len(ACTIONS)  # 6


class Onion(IntEnum):
    Unknown = 0
    OnConveyor = 1
    InFront = 2
    AtHome = 3


class Eef(IntEnum):
    InBin = 0
    OnConveyor = 1
    InFront = 2
    AtHome = 3


class Prediction(IntEnum):
    Unknown = 0
    Bad = 1
    Good = 2


class Action(IntEnum):
    Noop = 0
    Detect = 1
    Pick = 2
    Inspect = 3
    PlaceOnConveyor = 4
    PlaceInBin = 5


@dataclass(frozen=True)
class LocalState:
    """One agent's local state; fields hold value indices (see the module docstring)."""

    onion: int
    eef: int
    prediction: int
    interaction: int = 0

    def __post_init__(self):
        for (name, values), value in zip(STATE_FACTORS, (self.onion, self.eef, self.prediction, self.interaction)):
            if isinstance(value, bool) or int(value) != value or not 0 <= value < len(values):
                raise ValueError(f"LocalState.{name} must be an int in [0, {len(values)}), got {value!r}")
            object.__setattr__(self, name, int(value))

    @property
    def index(self) -> int:
        return encode_state(self.onion, self.eef, self.prediction, self.interaction)

    @classmethod
    def from_index(cls, index: int) -> "LocalState":
        return decode_state(index)

    def with_interaction(self, interaction: int) -> "LocalState":
        return LocalState(self.onion, self.eef, self.prediction, int(interaction))

    def names(self) -> dict[str, str]:
        """{factor: value name}, the form the ground truth publishes."""
        return {
            "onion": ONION_LOCATIONS[self.onion],
            "eef": EEF_LOCATIONS[self.eef],
            "prediction": PREDICTIONS[self.prediction],
            "interaction": INTERACTIONS[self.interaction],
        }

    @classmethod
    def from_names(cls, names: dict[str, str]) -> "LocalState":
        try:
            return cls(*(values.index(str(names[factor])) for factor, values in STATE_FACTORS))
        except (KeyError, ValueError) as err:
            raise ValueError(f"not a sorting local state: {names!r} ({err})") from None

    def is_consistent(self) -> bool:
        """Whether the state can occur (the public code's isValidState).

        A held onion moves with the hand (InFront/AtHome onion => same eef location), and
        the prediction is known exactly when an onion is in focus.
        """
        if self.onion == Onion.InFront and self.eef != Eef.InFront:
            return False
        if self.onion == Onion.AtHome and self.eef != Eef.AtHome:
            return False
        return (self.onion == Onion.Unknown) == (self.prediction == Prediction.Unknown)


def encode_state(onion: int, eef: int, prediction: int, interaction: int = 0) -> int:
    """Flat local-state index: onion + 4·(eef + 4·(prediction + 3·interaction))."""
    for (name, values), value in zip(STATE_FACTORS, (onion, eef, prediction, interaction)):
        if not 0 <= int(value) < len(values):
            raise ValueError(f"{name} must be in [0, {len(values)}), got {value!r}")
    return int(onion) + N_ONION * (int(eef) + N_EEF * (int(prediction) + N_PRED * int(interaction)))


def decode_state(index: int) -> LocalState:
    """Inverse of `encode_state`."""
    if isinstance(index, bool) or int(index) != index or not 0 <= index < N_LOCAL_STATES:
        raise ValueError(f"local state index must be in [0, {N_LOCAL_STATES}), got {index!r}")
    index = int(index)
    return LocalState(index % N_ONION, (index // N_ONION) % N_EEF, (index // (N_ONION * N_EEF)) % N_PRED,
                      index // (N_ONION * N_EEF * N_PRED))


def action_index(name: str) -> int:
    try:
        return ACTIONS.index(name)
    except ValueError:
        raise ValueError(f"unknown sorting action {name!r}; expected one of {ACTIONS}") from None


def contends_for_belt(state: LocalState) -> bool:
    """Whether the agent's next move (or the one under way) takes its hand into the belt.

    An onion in focus on the belt with a known prediction is about to be picked (or is
    being picked); a Good onion in front is about to be put back on the belt.
    """
    if state.onion == Onion.OnConveyor:
        return state.prediction != Prediction.Unknown
    return state.onion == Onion.InFront and state.prediction == Prediction.Good


def is_interaction(robot: LocalState, human: LocalState) -> bool:
    """Both agents contend for the belt (`contends_for_belt` holds for both).

    This keeps the public code's check_interaction cases (a) both hold a Good onion in
    front (both about to place it back) and (c) both target onions on the belt with a
    known prediction (both about to pick), and adds the mixed case (one about to pick,
    the other about to place back), which contends for the belt just as much.

    Deviation: the public code's case (b), "both have no onion in focus", is dropped.
    An agent with nothing in focus is detecting (looking from home), not reaching, so
    it contends for nothing; with (b) a human that found no reachable onion for a long
    time kept the robot in Noop all along, while onions passed through its own reach.
    """
    return contends_for_belt(robot) and contends_for_belt(human)


def with_interaction(robot: LocalState, human: LocalState) -> tuple[LocalState, LocalState]:
    """Both local states with the interaction factor set by `is_interaction`."""
    flag = int(is_interaction(robot, human))
    return robot.with_interaction(flag), human.with_interaction(flag)


def is_valid_action(state: LocalState, action: int) -> bool:
    """The public code's isValidAction (the interaction factor does not matter)."""
    action = Action(action)
    if action == Action.Noop:
        return True
    if action == Action.Detect:
        return state.prediction == Prediction.Unknown or state.onion == Onion.Unknown
    if action == Action.Pick:
        return state.onion == Onion.OnConveyor and state.eef != Eef.OnConveyor
    # Inspect, PlaceOnConveyor, PlaceInBin need a known onion in hand, off the belt.
    return (state.prediction != Prediction.Unknown and state.onion != Onion.Unknown
            and state.onion == state.eef and state.eef != Eef.OnConveyor)


def next_states(state: LocalState, action: int) -> tuple[LocalState, ...]:
    """Local states (interaction 0; set it with `with_interaction`) reachable by a valid action.

    Deterministic parts follow the public code; Detect and Inspect can give either
    prediction. Raises ValueError for an invalid action.
    """
    if not is_valid_action(state, action):
        raise ValueError(f"{ACTIONS[int(action)]} is not valid in {state.names()}")
    action = Action(action)
    if action == Action.Noop:
        return (state.with_interaction(0),)
    if action == Action.Detect:
        return tuple(LocalState(Onion.OnConveyor, Eef.AtHome, p) for p in (Prediction.Bad, Prediction.Good))
    if action == Action.Pick:
        return (LocalState(Onion.AtHome, Eef.AtHome, state.prediction),)
    if action == Action.Inspect:
        return tuple(LocalState(Onion.InFront, Eef.InFront, p) for p in (Prediction.Bad, Prediction.Good))
    if action == Action.PlaceOnConveyor:
        return (LocalState(Onion.Unknown, Eef.OnConveyor, Prediction.Unknown),)
    return (LocalState(Onion.Unknown, Eef.InBin, Prediction.Unknown),)


# Outcome probabilities of the stochastic actions (the public Dec-MDP code's values).
DETECT_BAD = 0.4              # Detect: the onion found looks blemished
INSPECT_BAD_STAYS_BAD = 0.9   # Inspect of an onion predicted Bad: still Bad
INSPECT_GOOD_TURNS_BAD = 0.3  # Inspect of an onion predicted Good: a blemish shows


def transition(state: LocalState, action: int) -> tuple[tuple[LocalState, float], ...]:
    """(next local state, probability) pairs of a valid action, interaction 0 (set it
    with `with_interaction` once both agents' next states are known). The states are
    those of `next_states`. Raises ValueError for an invalid action."""
    outcomes = next_states(state, action)
    if len(outcomes) == 1:
        return ((outcomes[0], 1.0),)
    bad, good = outcomes  # Detect and Inspect list (Bad, Good)
    if Action(action) == Action.Detect:
        p_bad = DETECT_BAD
    else:
        p_bad = INSPECT_BAD_STAYS_BAD if state.prediction == Prediction.Bad else INSPECT_GOOD_TURNS_BAD
    return ((bad, p_bad), (good, 1.0 - p_bad))


def expert_policy(state: LocalState, agent: str) -> int:
    """The scripted expert's action index for `agent` ("robot" or "human") in `state`.

    Detect a new onion when none is in focus; pick the one in focus; discard an onion
    whose first look showed a blemish (Bad at home) without inspecting; inspect the
    others; after inspection put Good onions back on the belt and Bad ones in the bin.
    The human has priority at the belt: in an interaction state (both contend for the
    belt, `is_interaction`) the robot waits (Noop) while the human acts, as in the
    thesis's expert.
    """
    if agent not in AGENTS:
        raise ValueError(f"agent must be one of {AGENTS}, got {agent!r}")
    if agent == "robot" and state.interaction:
        return int(Action.Noop)
    if state.onion == Onion.Unknown:
        return int(Action.Detect)
    if state.onion == Onion.OnConveyor:
        return int(Action.Pick) if state.eef != Eef.OnConveyor else int(Action.Noop)
    if state.onion == Onion.AtHome:
        return int(Action.PlaceInBin) if state.prediction == Prediction.Bad else int(Action.Inspect)
    # In front after inspection.
    return int(Action.PlaceInBin) if state.prediction == Prediction.Bad else int(Action.PlaceOnConveyor)


def expert_policy_table(agent: str) -> tuple[int, ...]:
    """expert_policy for every local state index, a lookup table of length 96."""
    return tuple(expert_policy(decode_state(s), agent) for s in range(N_LOCAL_STATES))
