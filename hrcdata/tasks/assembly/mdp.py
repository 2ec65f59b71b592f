"""The collaborative table assembly as an open team (thesis 7.1.1, 7.3.2; the oDec-MDP of
7.2.1): parts, subtasks, local states, actions, the team and state transitions, the
reward and the scripted expert, in plain Python.

Everything here is a pure function of a `JointState`, so the simulated cell's scripted
agents (`hrcdata.sim.cells.assembly`), the learners' environments (`hrcdata.irl.
assembly_open_env`, `assembly_open_pettingzoo`) and the datasets agree by construction.
Driving a team step by step::

    from hrcdata.tasks import assembly as A
    state = A.start_state(rng=np.random.default_rng(7))      # or order=A.STUDY_ORDERS["task1"]
    while not state.done:
        actions = A.expert_actions(state)                     # (robot action, human action)
        out = A.team_step(state, actions)                     # next state, reward, events
        state = out.state

What the thesis fixes (7.3.2 unless said): the parts "base, leg-support1, leg-support2,
leg1, leg2, two screws for each leg-support ... and two screws for each leg"; "the simple
positioning actions can be done independently by the robot, while the screwing action
requires the assistance of a human" (one agent holds the part aligned, the other screws:
7.1.1, Fig. 7.2b); eight actions ChooseTask, Pick, Place, HoldInPlace, ScrewIn,
CallAgent, ResetTask, NoOp; a local state of TaskName (eleven values, "a valid task name
... when a ChooseTask action is performed"), TaskStatus (seven) and Collab ("unavailable,
partial and full collaboration"); "the task order ... is randomly selected in each
episode"; the human "may choose to stay idle by doing NoOp until the robot needs help
again or may decide to participate by positioning other parts in parallel ... if the
human is engaged in a different task while the robot requires help, the human must
perform a ResetTask action to place the current part back before helping the robot".

Choices the thesis leaves open (each answers the thesis's words quoted):

1. Subtasks (the TaskName values): the four placings PlaceSupport1, PlaceSupport2,
   PlaceLeg1, PlaceLeg2 and the four screwings ScrewSupport1 … ScrewLeg2 (a screwing
   drives both of a part's screws); with None (no task chosen yet), Wait (ChooseTask
   found no subtask the agent may take now) and Finished (the table is assembled: the
   terminal state, in which nobody decides) that is the thesis's eleven.
2. Preconditions ("one may position both leg-supports ... and screw them in before
   positioning their corresponding legs"; "the supports need to be screwed into the base
   before assembling the legs"): ScrewSupport_i after PlaceSupport_i, PlaceLeg_i after
   ScrewSupport_i, ScrewLeg_i after PlaceLeg_i. The valid orders are the interleavings of
   the two sides' chains: C(8, 4) = 70 (`valid_orders`). An episode draws one uniformly
   (seeded: `start_state(rng=)`), or takes a preset: the pilot study's task 1 and task 2
   (`STUDY_ORDERS`; task 2's "screwing them into the base" screws support 2 first, in
   the order they were placed).
3. ChooseTask ("randomly assigns a valid next task"): the agent gets the first subtask of
   the episode's order that is not done, not held by the other agent and whose
   precondition is done; the robot may take any, the human placings only (a screwing is
   the robot's to start: it holds, 7.1.1 "another agent to hold the part"). When both
   choose in one step the robot takes first. None available: TaskName Wait.
4. TaskStatus, seven values: NotStarted (chosen, not begun), Picked (the part in hand),
   Placed (a placing done), Called (a screwing whose helper has been called), HalfScrewed
   (one of its two screws in), Screwed (both in: the screwing done) and Interrupted (the
   human was called while it had a placing under way; it must ResetTask first). None,
   Wait and Finished carry NotStarted (Finished: the status it ended with).
5. Actions: Pick at (placing, NotStarted) -> Picked; Place at (placing, Picked) ->
   Placed, the subtask done; a screwing advances Called -> HalfScrewed -> Screwed in a
   step where both agents are on it and one does HoldInPlace, the other ScrewIn (the
   expert: the robot holds, the human screws, Fig. 7.2b), and does not advance otherwise;
   CallAgent at the robot's (screwing, NotStarted) calls the human for it (the robot ->
   Called); ResetTask at an unfinished placing puts the part back (the subtask pending
   again; the agent -> None, or, Interrupted, -> the robot's screwing, Called), and at
   the robot's (screwing, NotStarted) gives the screwing back; NoOp does nothing (but see
   8). An action not valid in the agent's local state changes nothing (a wasted step).
   The human's CallAgent calls nobody (there is one robot, and it never leaves).
6. Collab: the robot's is unavailable while the human is out of the team, full while it
   and the human are on one screwing (Called, HalfScrewed), partial otherwise. The
   human's is full from a call until the screwing is done; unavailable right after it
   ("leaving is Collab returning to unavailable after a collaborative subtask"), and it
   stays unavailable through a ChooseTask that finds nothing; partial once it takes a
   placing of its own (and in the closed team's start).
7. The team id c (7.2.1, C: P(Ag) -> N): the bitmask of the agents present, robot bit 0,
   human bit 1: c = 1 (the robot alone) or 3 (both). The robot is always in the team;
   an episode starts with the robot alone (`start_state`), and the human is absent (no
   local state, no action; not occluded) until called.
8. The team transition Γ(c, a, c') and the inter-team transition T'_c (deterministic:
   the thesis gives no probabilities): a call with the human absent brings it in at the
   next step, in local state (the robot's screwing, Called, full), "the human arrives";
   the human leaves at the next step when it does NoOp with Collab unavailable ("may
   leave after that"), its local state gone and the robot's Collab unavailable; a call in
   the same step keeps it in (it is called for the screwing). Everything else is the
   intra-team transition T_c with c' = c (`team_transition` gives Γ, `state_transition`
   T_c or T'_c given c'). The closed team (Dec-AIRL's, `closed=True`):
   both agents present from t = 0 and nobody leaves.
9. Step order within a joint step: each agent's own action on the state before the step
   (ChooseTask: robot first), then the screwing's progress, then a call (which finds the
   human as its own action left it: one that just took a placing is Interrupted), then a
   leave. The episode ends (terminated) when every subtask is done (both agents' TaskName
   Finished), or is truncated at `MAX_STEPS` (60; the expert needs 21-27).
10. Reward, common to the team (7.3.2: "the learned reward function must optimize both
   the reward obtained by completing the assembly sooner and the step-cost due to the
   human's presence"), per step: +1 per subtask done in the step, −0.1 for the step (the
   time), −0.3 if the human is present during the step (`REWARD_WEIGHTS` on the features
   `completed`, `step`, `human_present`). A finished episode always completes 8, so a
   team's return differs in its length and the steps the human spent in the cell.
11. The scripted expert (`expert_action`, decentralised: a function of the agent, the
   team id and its own local state only, as π_i(a | c, s_i)), "based on human
   preferences and domain knowledge": the robot chooses, picks and places, and on a
   screwing calls the human and holds; the human, called in, screws; done, it looks for a
   placing to do in parallel (ChooseTask) and leaves if there is none (NoOp with Collab
   unavailable), and after a parallel placing waits for the next call if there is no
   other (NoOp, Collab partial); interrupted, it resets first. The expert is
   deterministic given the episode's order: the order is the episode's only randomness.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np

__all__ = [
    "AGENTS", "ROBOT", "HUMAN", "PARTS", "SCREWS", "SUBTASKS", "TASK_NAMES", "TASK_STATUSES", "COLLABS",
    "ACTIONS", "STATE_FACTORS", "N_LOCAL_STATES", "N_ACTIONS", "N_SUBTASKS", "N_NAMES", "N_STATUSES", "N_COLLABS", "Subtask", "Name", "Status",
    "Collab", "Action", "LocalState", "encode_state", "decode_state", "PRECONDITION", "SUBTASK_PART",
    "is_placing", "is_screwing", "valid_orders", "STUDY_ORDERS", "JointState", "StepOutcome", "team_id",
    "TEAMS", "start_state", "team_step", "next_team", "team_transition", "state_transition", "is_valid_action", "expert_action", "expert_actions",
    "expert_table", "rollout", "check_order", "available", "REWARD_WEIGHTS", "FEATURES", "MAX_STEPS",
]

AGENTS: tuple[str, ...] = ("robot", "human")
ROBOT, HUMAN = 0, 1
# The table's parts (thesis 7.1.1, Fig. 7.2c): the names the cell gives its bodies.
PARTS: tuple[str, ...] = ("base", "support_1", "support_2", "leg_1", "leg_2")
SCREWS: tuple[str, ...] = tuple(f"screw_{part}_{k}" for part in PARTS[1:] for k in ("a", "b"))

SUBTASKS: tuple[str, ...] = ("PlaceSupport1", "PlaceSupport2", "PlaceLeg1", "PlaceLeg2",
                             "ScrewSupport1", "ScrewSupport2", "ScrewLeg1", "ScrewLeg2")
N_SUBTASKS = len(SUBTASKS)
TASK_NAMES: tuple[str, ...] = ("None", *SUBTASKS, "Wait", "Finished")
TASK_STATUSES: tuple[str, ...] = ("NotStarted", "Picked", "Placed", "Called", "HalfScrewed", "Screwed", "Interrupted")
COLLABS: tuple[str, ...] = ("unavailable", "partial", "full")
ACTIONS: tuple[str, ...] = ("ChooseTask", "Pick", "Place", "HoldInPlace", "ScrewIn", "CallAgent", "ResetTask", "NoOp")
STATE_FACTORS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("task_name", TASK_NAMES), ("task_status", TASK_STATUSES), ("collab", COLLABS))
N_NAMES, N_STATUSES, N_COLLABS = len(TASK_NAMES), len(TASK_STATUSES), len(COLLABS)
N_LOCAL_STATES = N_NAMES * N_STATUSES * N_COLLABS  # 11 · 7 · 3 = 231
N_ACTIONS = len(ACTIONS)
MAX_STEPS = 60
FEATURES = ("completed", "step", "human_present")
REWARD_WEIGHTS = (1.0, -0.1, -0.3)


class Subtask(IntEnum):
    PlaceSupport1 = 0
    PlaceSupport2 = 1
    PlaceLeg1 = 2
    PlaceLeg2 = 3
    ScrewSupport1 = 4
    ScrewSupport2 = 5
    ScrewLeg1 = 6
    ScrewLeg2 = 7


class Name(IntEnum):
    """TaskName values: None, the subtasks (subtask k is Name k + 1), Wait, Finished."""

    None_ = 0
    PlaceSupport1 = 1
    PlaceSupport2 = 2
    PlaceLeg1 = 3
    PlaceLeg2 = 4
    ScrewSupport1 = 5
    ScrewSupport2 = 6
    ScrewLeg1 = 7
    ScrewLeg2 = 8
    Wait = 9
    Finished = 10


class Status(IntEnum):
    NotStarted = 0
    Picked = 1
    Placed = 2
    Called = 3
    HalfScrewed = 4
    Screwed = 5
    Interrupted = 6


class Collab(IntEnum):
    unavailable = 0
    partial = 1
    full = 2


class Action(IntEnum):
    ChooseTask = 0
    Pick = 1
    Place = 2
    HoldInPlace = 3
    ScrewIn = 4
    CallAgent = 5
    ResetTask = 6
    NoOp = 7


# The part each subtask moves or screws, and what must be done before it (choice 2).
SUBTASK_PART: tuple[str, ...] = ("support_1", "support_2", "leg_1", "leg_2", "support_1", "support_2", "leg_1", "leg_2")
PRECONDITION: tuple[int | None, ...] = (None, None, Subtask.ScrewSupport1, Subtask.ScrewSupport2,
                                        Subtask.PlaceSupport1, Subtask.PlaceSupport2, Subtask.PlaceLeg1,
                                        Subtask.PlaceLeg2)


def is_placing(subtask: int) -> bool:
    return 0 <= subtask < 4


def is_screwing(subtask: int) -> bool:
    return 4 <= subtask < N_SUBTASKS


@dataclass(frozen=True)
class LocalState:
    """One agent's local state (TaskName, TaskStatus, Collab), as indices."""

    name: int
    status: int
    collab: int

    @property
    def index(self) -> int:
        return encode_state(self.name, self.status, self.collab)

    @property
    def subtask(self) -> int:
        """The subtask the agent is on (-1 for None, Wait, Finished)."""
        return self.name - 1 if 1 <= self.name <= N_SUBTASKS else -1

    @property
    def idle(self) -> bool:
        """Free to choose: no task, Wait, or its subtask done (ChooseTask is valid)."""
        return self.name in (Name.None_, Name.Wait) or (self.subtask >= 0 and self.status in (Status.Placed,
                                                                                              Status.Screwed))

    @property
    def holds(self) -> int:
        """The subtask this agent holds (started, not done; -1 none): others may not take it."""
        if self.subtask < 0 or self.status in (Status.Placed, Status.Screwed):
            return -1
        return self.subtask

    def describe(self) -> str:
        return f"({TASK_NAMES[self.name]}, {TASK_STATUSES[self.status]}, {COLLABS[self.collab]})"


def encode_state(name: int, status: int, collab: int) -> int:
    """Flat local index, first factor fastest: name + 11·(status + 7·collab)."""
    if not (0 <= name < N_NAMES and 0 <= status < N_STATUSES and 0 <= collab < N_COLLABS):
        raise ValueError(f"local state ({name}, {status}, {collab}) outside the factors' ranges")
    return int(name + N_NAMES * (status + N_STATUSES * collab))


def decode_state(index: int) -> LocalState:
    if not 0 <= index < N_LOCAL_STATES:
        raise ValueError(f"local state {index} outside [0, {N_LOCAL_STATES})")
    return LocalState(index % N_NAMES, (index // N_NAMES) % N_STATUSES, index // (N_NAMES * N_STATUSES))


# ----------------------------------------------------------------------- orders
@functools.lru_cache(maxsize=1)
def valid_orders() -> tuple[tuple[int, ...], ...]:
    """Every order of the eight subtasks the preconditions allow (choice 2): the 70
    interleavings of side 1's chain and side 2's, in lexicographic order."""
    chains = ((Subtask.PlaceSupport1, Subtask.ScrewSupport1, Subtask.PlaceLeg1, Subtask.ScrewLeg1),
              (Subtask.PlaceSupport2, Subtask.ScrewSupport2, Subtask.PlaceLeg2, Subtask.ScrewLeg2))
    out = []
    for side_one in itertools.combinations(range(N_SUBTASKS), 4):
        ones, twos = iter(chains[0]), iter(chains[1])
        out.append(tuple(int(next(ones) if k in side_one else next(twos)) for k in range(N_SUBTASKS)))
    return tuple(sorted(out))


def _order(names: str) -> tuple[int, ...]:
    return tuple(int(Subtask[n]) for n in names.split())


# The pilot study's two task orders (7.3.2): "Task 1 entailed positioning leg-support2 and
# screwing it into the base, then positioning leg2 and securing it into its support, and
# analogously for leg-support1 and leg1"; "task 2 involved positioning leg-supports 2 and
# 1, screwing them into the base, positioning leg1, securing it into its support, and
# repeating the process for leg2".
STUDY_ORDERS: dict[str, tuple[int, ...]] = {
    "task1": _order("PlaceSupport2 ScrewSupport2 PlaceLeg2 ScrewLeg2 PlaceSupport1 ScrewSupport1 PlaceLeg1 ScrewLeg1"),
    "task2": _order("PlaceSupport2 PlaceSupport1 ScrewSupport2 ScrewSupport1 PlaceLeg1 ScrewLeg1 PlaceLeg2 ScrewLeg2"),
}


def check_order(order) -> tuple[int, ...]:
    order = tuple(int(k) for k in order)
    if order not in set(valid_orders()):
        names = [SUBTASKS[k] if 0 <= k < N_SUBTASKS else str(k) for k in order]
        raise ValueError(f"not a valid assembly order (each subtask once, a support placed and screwed before "
                         f"its leg): {' '.join(names)}")
    return order


# ----------------------------------------------------------------------- joint state
def team_id(human_present: bool) -> int:
    """The team id c: bit 0 the robot (always in), bit 1 the human (choice 7)."""
    return 3 if human_present else 1


TEAMS: tuple[int, ...] = (1, 3)


@dataclass(frozen=True)
class JointState:
    """The team's global state: the episode's order, which subtasks are done, each agent's
    local state (the human's None while it is absent) and the step."""

    order: tuple[int, ...]
    done: tuple[bool, ...]
    robot: LocalState
    human: LocalState | None
    t: int = 0
    closed: bool = False  # the closed team (Dec-AIRL's): nobody leaves (choice 8)

    @property
    def team(self) -> int:
        return team_id(self.human is not None)

    @property
    def finished(self) -> bool:
        return all(self.done)


    def local(self, agent: int) -> LocalState | None:
        return self.robot if agent == ROBOT else self.human

    def locals(self) -> tuple[int, int]:
        """(robot's flat local state, human's or -1 absent)."""
        return self.robot.index, -1 if self.human is None else self.human.index


def start_state(order=None, rng: np.random.Generator | None = None, closed: bool = False) -> JointState:
    """An episode's first state (choices 2, 7, 8): the order given (a preset of
    `STUDY_ORDERS` or any valid one), else drawn uniformly from `valid_orders` with `rng`;
    the robot alone at (None, NotStarted, unavailable), or with `closed` both agents at
    (None, NotStarted, partial)."""
    if order is None:
        if rng is None:
            raise ValueError("give an order or an rng to draw one")
        orders = valid_orders()
        order = orders[int(rng.integers(len(orders)))]
    order = check_order(order)
    collab = Collab.partial if closed else Collab.unavailable
    robot = LocalState(Name.None_, Status.NotStarted, collab)
    human = LocalState(Name.None_, Status.NotStarted, Collab.partial) if closed else None
    return JointState(order, (False,) * N_SUBTASKS, robot, human, 0, closed)


def available(state: JointState, agent: int, taken: set[int]) -> int:
    """The subtask ChooseTask gives ``agent`` (choice 3), -1 when none."""
    for k in state.order:
        if state.done[k] or k in taken:
            continue
        pre = PRECONDITION[k]
        if pre is not None and not state.done[pre]:
            continue
        if agent == HUMAN and not is_placing(k):
            continue
        return k
    return -1


def is_valid_action(local: LocalState, action: int, agent: int) -> bool:
    """Whether ``action`` does something for ``agent`` in ``local`` on its own (choice 5;
    HoldInPlace and ScrewIn advance a screwing only together, NoOp is always valid)."""
    k, s = local.subtask, local.status
    if action == Action.ChooseTask:
        return local.idle
    if action == Action.Pick:
        return is_placing(k) and s == Status.NotStarted
    if action == Action.Place:
        return is_placing(k) and s == Status.Picked
    if action in (Action.HoldInPlace, Action.ScrewIn):
        return is_screwing(k) and s in (Status.Called, Status.HalfScrewed)
    if action == Action.CallAgent:
        return agent == ROBOT and is_screwing(k) and s == Status.NotStarted
    if action == Action.ResetTask:
        return (is_placing(k) and s in (Status.NotStarted, Status.Picked, Status.Interrupted)) or \
            (agent == ROBOT and is_screwing(k) and s == Status.NotStarted)
    return action == Action.NoOp


@dataclass(frozen=True)
class StepOutcome:
    state: JointState
    reward: float
    completed: int          # subtasks done in the step
    entered: bool           # the human was called in (absent -> present)
    left: bool              # the human left the team
    features: tuple[float, float, float]


def _own(local: LocalState, action: int, agent: int, state: JointState, taken: set[int],
         done: list[bool]) -> tuple[LocalState, int]:
    """An agent's own action (choice 5, not the joint screwing nor the call): its next
    local state and the subtasks it completed."""
    if not is_valid_action(local, action, agent):
        return local, 0
    k = local.subtask
    if action == Action.ChooseTask:
        got = available(state, agent, taken)
        if got < 0:
            return replace(local, name=Name.Wait, status=Status.NotStarted), 0
        taken.add(got)
        collab = Collab.partial if agent == HUMAN else local.collab
        return LocalState(got + 1, Status.NotStarted, collab), 0
    if action == Action.Pick:
        return replace(local, status=Status.Picked), 0
    if action == Action.Place:
        done[k] = True
        return replace(local, status=Status.Placed), 1
    if action == Action.ResetTask:
        if local.status == Status.Interrupted:
            robot = state.robot  # the human goes to the screwing it was called for
            return LocalState(robot.name, Status.Called, Collab.full), 0
        return LocalState(Name.None_, Status.NotStarted, local.collab), 0
    return local, 0


def team_step(state: JointState, actions) -> StepOutcome:
    """One joint step (choices 5, 6, 8, 9, 10). ``actions``: (robot's, human's); the
    human's is ignored while it is absent."""
    a_r = int(actions[ROBOT])
    a_h = int(actions[HUMAN]) if state.human is not None else int(Action.NoOp)
    for a in (a_r, a_h):
        if not 0 <= a < N_ACTIONS:
            raise ValueError(f"action {a} outside [0, {N_ACTIONS})")
    done = list(state.done)
    # What each holds before the step: ChooseTask may take none of it.
    taken = {x.holds for x in (state.robot, state.human) if x is not None} - {-1}
    robot, completed = _own(state.robot, a_r, ROBOT, state, taken, done)
    human = state.human
    if human is not None:
        human, c = _own(state.human, a_h, HUMAN, state, taken, done)
        completed += c
    # The screwing: both on it, one holds and the other screws.
    r0, h0 = state.robot, state.human
    if h0 is not None and is_screwing(r0.subtask) and r0.subtask == h0.subtask and \
            r0.status == h0.status and r0.status in (Status.Called, Status.HalfScrewed) and \
            {a_r, a_h} == {Action.HoldInPlace, Action.ScrewIn}:
        if r0.status == Status.Called:
            robot = replace(r0, status=Status.HalfScrewed)
            human = replace(h0, status=Status.HalfScrewed)
        else:
            done[r0.subtask] = True
            completed += 1
            robot = replace(r0, status=Status.Screwed)
            human = LocalState(h0.name, Status.Screwed, Collab.unavailable)
    # The call (the robot's valid CallAgent: it is now Called on its screwing).
    entered = left = False
    calls = a_r == Action.CallAgent and is_valid_action(r0, a_r, ROBOT)
    if calls:
        robot = replace(robot, status=Status.Called)
        if human is None:
            entered = True
            human = LocalState(robot.name, Status.Called, Collab.full)
        elif is_placing(human.subtask) and human.status in (Status.NotStarted, Status.Picked):
            human = replace(human, status=Status.Interrupted, collab=Collab.full)
        else:
            human = LocalState(robot.name, Status.Called, Collab.full)
    elif h0 is not None and not state.closed and a_h == Action.NoOp and h0.collab == Collab.unavailable:
        left = True
        human = None
    # The robot's Collab follows the team (choice 6).
    if human is None:
        collab = Collab.unavailable
    elif robot.status in (Status.Called, Status.HalfScrewed) and is_screwing(robot.subtask):
        collab = Collab.full
    else:
        collab = Collab.partial
    robot = replace(robot, collab=collab)
    if all(done):
        robot = replace(robot, name=Name.Finished)
        if human is not None:
            human = replace(human, name=Name.Finished)
    features = (float(completed), 1.0, 1.0 if state.human is not None else 0.0)
    reward = float(np.dot(REWARD_WEIGHTS, features))
    nxt = JointState(state.order, tuple(done), robot, human, state.t + 1, state.closed)
    return StepOutcome(nxt, reward, completed, entered, left, features)


def next_team(state: JointState, actions) -> int:
    """Γ(c, a, ·) as the team id it puts all its mass on (choice 8: deterministic)."""
    return team_step(state, actions).state.team


def team_transition(state: JointState, actions) -> dict[int, float]:
    """Γ(c, a, c') of 7.2.1 as {c': probability} for the team of ``state`` (choice 8)."""
    return {next_team(state, actions): 1.0}


def state_transition(state: JointState, actions, new_team: int) -> dict[JointState, float]:
    """The next state's distribution given the next team id c' (7.2.1): the intra-team
    T_c(s, a, s') where c' = c, the inter-team T'_c(s, c', s') where the team changes (the
    human enters called for the robot's screwing, or leaves with its local state). Empty
    where Γ gives c' no mass (choice 8: every transition is deterministic)."""
    out = team_step(state, actions).state
    return {out: 1.0} if out.team == new_team else {}


# ----------------------------------------------------------------------- expert
def expert_action(agent: int, team: int, local: int) -> int:
    """The scripted expert's action (choice 11) for ``agent`` (0 robot, 1 human) in team
    ``team`` in flat local state ``local``; a function of these alone (π_i(a | c, s_i))."""
    if team not in TEAMS or (agent == HUMAN and team != 3):
        raise ValueError(f"agent {agent} is not in team {team}")
    s = decode_state(local)
    k = s.subtask
    if s.name == Name.Finished:
        return Action.NoOp
    if agent == HUMAN and s.name == Name.Wait:
        return Action.NoOp  # partial: wait for the call; unavailable: leave (choice 8)
    if s.idle:
        return Action.ChooseTask
    if s.status == Status.Interrupted:
        return Action.ResetTask
    if is_placing(k):
        return Action.Pick if s.status == Status.NotStarted else Action.Place if s.status == Status.Picked \
            else Action.NoOp
    if agent == ROBOT:
        return Action.CallAgent if s.status == Status.NotStarted else Action.HoldInPlace
    return Action.ScrewIn if s.status in (Status.Called, Status.HalfScrewed) else Action.NoOp


def expert_actions(state: JointState) -> tuple[int, int]:
    """The expert team's joint action in ``state`` (the human's NoOp while absent)."""
    team = state.team
    a_h = int(Action.NoOp) if state.human is None else expert_action(HUMAN, team, state.human.index)
    return expert_action(ROBOT, team, state.robot.index), a_h


@functools.lru_cache(maxsize=None)
def expert_table() -> np.ndarray:
    """[4, 2, 231] expert actions indexed by (team id, agent, local state); -1 where the
    agent is not in the team (team ids 0 and 2 cannot occur)."""
    table = np.full((4, len(AGENTS), N_LOCAL_STATES), -1, dtype=np.int64)
    for team in TEAMS:
        for agent in range(len(AGENTS)):
            if agent == HUMAN and team != 3:
                continue
            table[team, agent] = [expert_action(agent, team, s) for s in range(N_LOCAL_STATES)]
    table.setflags(write=False)
    return table


def rollout(state: JointState, policy=expert_actions, max_steps: int = MAX_STEPS) -> list[tuple[JointState, tuple,
                                                                                                 StepOutcome]]:
    """(state, joint action, outcome) of each step from ``state`` under ``policy(state)``
    until the table is assembled or ``max_steps``."""
    out = []
    while not state.finished and state.t < max_steps:
        actions = policy(state)
        step = team_step(state, actions)
        out.append((state, actions, step))
        state = step.state
    return out
