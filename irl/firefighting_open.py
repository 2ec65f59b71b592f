"""Urban firefighting as an OPEN team (thesis 7.3.1, the oDec-MDP of 7.2.1): the rules,
the local state, the reward and a scripted expert, in plain Python and numpy tables.

The PettingZoo form (``firefighting_open_pettingzoo``) steps one team with the scalar
rule functions here (``move``, ``team_step``, ``local_state``); the vectorised form
(``firefighting_open_env``) steps many teams with the tables built from the same
functions (``MOVE``, ``FIRE_AT``), so the tests can hold one against the other.

What the thesis fixes (7.3.1: "a 3x3 grid. There are three active fires - a large,
medium, and small fire ... with intensities 0.9, 0.6, and 0.3 ... 4 cardinal direction
actions, a CallAgent action, and an Extinguish action. A CallAgent action calls one
agent at a time (up to 3 agents) and the Extinguish action at a fire location reduces
its intensity by 0.1. Each agent's local state contains - their location, the fire
locations and intensities, and the number of teammates at their location"):

- Grid cells ``x + 3·y``, x to the east, y to the south, (0, 0) the north-west corner.
- Actions (index order): North (y − 1), South (y + 1), West (x − 1), East (x + 1),
  CallAgent, Extinguish.
- Fires and intensities are kept in tenths (the thesis's 0.1 steps, as integers so no
  rounding can drift): large 9, medium 6, small 3.
- Local state: ``location`` (9), ``large`` (0.0 … 0.9, 10 values), ``medium`` (0.0 …
  0.6, 7), ``small`` (0.0 … 0.3, 4), ``teammates`` (other present agents at the
  location: 0, 1, 2); flat index, first factor fastest (the dataset convention):
  ``location + 9·(large + 10·(medium + 7·(small + 4·teammates)))``, 7560 states. The
  fires' locations are fixed, so the local state need not carry them (thesis: "the fire
  locations and intensities"). One state space serves both team sizes (with at most two
  agents ``teammates`` is never 2).
- Team id c (7.2.1, C: P(Ag) -> N): the bitmask of the agents present, bit i = agent i
  (``agent_0`` = 1, ``agent_0`` + ``agent_1`` = 3, all three = 7). Agents outside c are
  ABSENT: they have no local state and take no action (not occluded: nobody is there
  to be seen).

Choices the thesis leaves open (each answers the thesis's words quoted):

1. Fire cells (Fig. 7.5 shows a layout; the text gives none): large at (2, 0),
   medium at (0, 2), small at (2, 2).
2. Who starts ("Agent 0 heads towards the medium fire, and ... calls Agent 1 to
   join", Fig. 7.5): the team starts as agent_0 alone (c = 1), at a cell drawn
   uniformly from the nine (seeded; ``start_cell`` fixes it). The draw is the only
   randomness: every rule below is deterministic (the thesis gives no probabilities).
3. Where a called agent enters ("calls Agent 1 to join"): at the caller's cell, at the
   next step (the call takes the caller's step; the team id changes from t to t + 1,
   Γ(c, a, c') of 7.2.1).
4. "calls one agent at a time": however many present agents call in one step, at most
   one agent enters, the lowest-numbered absent one, at the cell of the
   lowest-numbered caller; so c runs 1 -> 3 -> 7. A call with the team full (``max_agents``,
   2 or 3: "up to 3 agents") changes nothing. Agents never leave (the thesis
   "focus[es] on the agent being called in").
5. "Extinguish ... at a fire location reduces its intensity by 0.1": each agent that
   extinguishes at a burning fire's cell lowers it by one tenth, several agents at one
   fire add up, floored at 0; Extinguish anywhere else does nothing. A move off the grid
   stays put.
6. Moves and extinguishing happen at once (simultaneous actions); ``teammates`` is
   counted after the moves, and a newly entered agent counts at its cell.
7. The episode ends (termination) when every fire is out, or is truncated after
   ``max_steps`` (100) steps.
8. Reward, common to the team (7.3.1: "a delicate balance between the cost incurred
   by having additional agents present vs the reward accrued by extinguishing fires
   sooner"), per step: +1 per tenth of intensity removed, −1 for the step itself (the
   fires burn on while any is left), −0.5 per agent present during the step
   (``REWARD_WEIGHTS`` on the features ``removed``, ``step``, ``present``). Every
   finished episode removes the same 18 tenths, so a team's return differs only in
   how long the fires burned and how many agent-steps it paid: an extra agent pays when
   the time it saves outweighs its presence.
9. The scripted expert (``expert_action``, decentralised: a function of the team id,
   the agent's number and its local state only, as the oDec-MDP's π_i(a | c, s_i)):
   agent k of a team of n targets the k-th (mod the number burning) of the burning
   fires taken largest first, walks to it (x first, then y) and extinguishes it;
   agent_0, the team's leader, calls the next agent when the team is not full and the
   call pays by the estimate of ``call_pays`` (the finishing time of the fires' tenths
   under that assignment, with and without the newcomer, ignoring the walks of the
   agents already present and adding the newcomer's walk from the caller's cell).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from hrcdata.errors import BadInputError

NAME = "firefighting-open"
SIDE = 3
N_CELLS = SIDE * SIDE
ACTIONS = ("North", "South", "West", "East", "CallAgent", "Extinguish")
NORTH, SOUTH, WEST, EAST, CALL, EXTINGUISH = range(len(ACTIONS))
N_ACTIONS = len(ACTIONS)
FIRES = ("large", "medium", "small")
FIRE_CELLS = (2 + SIDE * 0, 0 + SIDE * 2, 2 + SIDE * 2)  # (2, 0), (0, 2), (2, 2): choice 1
START_LEVELS = (9, 6, 3)  # intensities in tenths: 0.9, 0.6, 0.3
TOTAL_LEVELS = sum(START_LEVELS)
MAX_TEAMMATES = 2  # other agents at one cell in a team of at most three
MAX_AGENTS_CHOICES = (2, 3)
ALL_AGENTS = ("agent_0", "agent_1", "agent_2")
MAX_STEPS = 100
FEATURES = ("removed", "step", "present")
REWARD_WEIGHTS = (1.0, -1.0, -0.5)
FACTORS = (
    ("location", tuple(f"({c % SIDE},{c // SIDE})" for c in range(N_CELLS))),
    *((fire, tuple(f"{v / 10:.1f}" for v in range(level + 1))) for fire, level in zip(FIRES, START_LEVELS)),
    ("teammates", tuple(str(k) for k in range(MAX_TEAMMATES + 1))),
)
FACTOR_SIZES = tuple(len(values) for _, values in FACTORS)
N_STATES = int(np.prod(FACTOR_SIZES))  # 9 · 10 · 7 · 4 · 3 = 7560
CALL_RULES = ("pays", "never", "always")


def agents(max_agents: int) -> tuple[str, ...]:
    """The possible agents of a team of at most ``max_agents`` (2 or 3)."""
    if max_agents not in MAX_AGENTS_CHOICES:
        raise BadInputError(f"max agents must be 2 or 3 (the thesis's teams), got {max_agents!r}")
    return ALL_AGENTS[:max_agents]


def team_id(present) -> int:
    """The team id c: the bitmask of the present agents (bit i = agent i)."""
    return int(sum(1 << i for i, p in enumerate(present) if p))


def team_members(c: int) -> tuple[int, ...]:
    return tuple(i for i in range(len(ALL_AGENTS)) if c >> i & 1)


def move(cell: int, action: int) -> int:
    """The cell after ``action`` (a move off the grid, CallAgent and Extinguish stay)."""
    x, y = cell % SIDE, cell // SIDE
    if action == NORTH:
        y = max(y - 1, 0)
    elif action == SOUTH:
        y = min(y + 1, SIDE - 1)
    elif action == WEST:
        x = max(x - 1, 0)
    elif action == EAST:
        x = min(x + 1, SIDE - 1)
    return x + SIDE * y


def fire_at(cell: int) -> int:
    """The fire at ``cell`` (index into FIRES), or -1."""
    return FIRE_CELLS.index(cell) if cell in FIRE_CELLS else -1


def local_state(cell: int, levels, teammates: int) -> int:
    """Flat local state index (module docstring)."""
    values = (cell, *levels, min(int(teammates), MAX_TEAMMATES))
    index, radix = 0, 1
    for v, size in zip(values, FACTOR_SIZES):
        if not 0 <= v < size:
            raise ValueError(f"factor value {v} outside [0, {size})")
        index += int(v) * radix
        radix *= size
    return index


def decode_local_state(index: int) -> tuple[int, tuple[int, int, int], int]:
    """(cell, fire levels, teammates) of a flat local state index."""
    if not 0 <= index < N_STATES:
        raise ValueError(f"local state {index} outside [0, {N_STATES})")
    out = []
    for size in FACTOR_SIZES:
        out.append(int(index % size))
        index //= size
    return out[0], (out[1], out[2], out[3]), out[4]


@dataclass(frozen=True)
class TeamState:
    """One team's global state: each possible agent's cell (None = absent), the fires'
    levels in tenths, the team id and the step."""

    cells: tuple[int | None, ...]
    levels: tuple[int, int, int]
    t: int = 0

    @property
    def team(self) -> int:
        return team_id(c is not None for c in self.cells)

    @property
    def done(self) -> bool:
        return sum(self.levels) == 0

    def teammates(self, i: int) -> int:
        return sum(1 for j, c in enumerate(self.cells) if j != i and c is not None and c == self.cells[i])

    def local(self, i: int) -> int | None:
        """Agent i's local state index, None while it is absent."""
        if self.cells[i] is None:
            return None
        return local_state(self.cells[i], self.levels, self.teammates(i))


def start_state(max_agents: int, start_cell: int) -> TeamState:
    if not 0 <= start_cell < N_CELLS:
        raise BadInputError(f"start cell must be in [0, {N_CELLS}), got {start_cell}")
    return TeamState(cells=(int(start_cell),) + (None,) * (len(agents(max_agents)) - 1), levels=START_LEVELS)


@dataclass(frozen=True)
class StepOutcome:
    state: TeamState
    reward: float
    removed: int
    called: int  # the agent that entered (-1: none)


def team_step(state: TeamState, actions, max_agents: int) -> StepOutcome:
    """One joint step (choices 3-6, 8 of the module docstring). ``actions``: one per
    possible agent; an absent agent's entry is ignored."""
    present = [i for i, c in enumerate(state.cells) if c is not None]
    acts = {i: int(actions[i]) for i in present}
    for a in acts.values():
        if not 0 <= a < N_ACTIONS:
            raise ValueError(f"action {a} outside [0, {N_ACTIONS})")
    levels = list(state.levels)
    for f in range(len(FIRES)):
        crew = sum(1 for i in present if acts[i] == EXTINGUISH and fire_at(state.cells[i]) == f)
        levels[f] -= min(crew, levels[f])
    removed = sum(state.levels) - sum(levels)
    cells = [move(state.cells[i], acts[i]) if i in acts else None for i in range(len(state.cells))]
    callers = [i for i in present if acts[i] == CALL]
    called = -1
    if callers and len(present) < max_agents:
        called = min(i for i, c in enumerate(cells) if c is None)
        cells[called] = cells[callers[0]]
    reward = float(np.dot(REWARD_WEIGHTS, (removed, 1.0, len(present))))
    return StepOutcome(TeamState(tuple(cells), tuple(levels), state.t + 1), reward, removed, called)


# ----------------------------------------------------------------------- tables
MOVE = np.array([[move(c, a) for a in range(N_ACTIONS)] for c in range(N_CELLS)], dtype=np.int64)
FIRE_AT = np.array([fire_at(c) for c in range(N_CELLS)], dtype=np.int64)
RADIX = np.cumprod((1,) + FACTOR_SIZES[:-1]).astype(np.int64)  # location, large, medium, small, teammates


# ----------------------------------------------------------------------- expert
def targets(levels, n: int) -> tuple[int, ...]:
    """The fire each of the n present agents heads for (choice 9): agent k takes the
    k-th burning fire, largest first, modulo the number burning; -1 when all are out."""
    burning = [f for f in range(len(FIRES)) if levels[f] > 0]
    return tuple(burning[k % len(burning)] if burning else -1 for k in range(n))


def distance(a: int, b: int) -> int:
    return abs(a % SIDE - b % SIDE) + abs(a // SIDE - b // SIDE)


def finish_time(levels, delays) -> int:
    """Steps until every fire is out when agent k extinguishes its target (``targets``)
    from step ``delays[k]`` on, walking nothing: the estimate of ``call_pays``."""
    levels = list(levels)
    t = 0
    while sum(levels) > 0:
        aims = targets(levels, len(delays))
        crews = [0] * len(FIRES)
        for k, aim in enumerate(aims):
            if t >= delays[k]:
                crews[aim] += 1
        for f in range(len(FIRES)):
            levels[f] -= min(crews[f], levels[f])
        t += 1
    return t


@functools.lru_cache(maxsize=None)
def call_pays(n: int, levels: tuple[int, int, int], caller_cell: int) -> bool:
    """Whether the leader's call of an (n+1)-th agent now costs less than going on with
    n (choice 9). Without the call the n agents finish in T_a steps, each step costing
    1 + 0.5·n; with it the leader spends this step calling, the newcomer enters next step
    at the caller's cell and walks to its target, the team finishes in T_b steps and
    pays for the newcomer in T_b − 1 of them. The tenths removed are the same."""
    w_step, w_agent = -REWARD_WEIGHTS[1], -REWARD_WEIGHTS[2]
    if sum(levels) == 0:
        return False
    t_a = finish_time(levels, [0] * n)
    aim = targets(levels, n + 1)[n]
    walk = distance(caller_cell, FIRE_CELLS[aim])
    t_b = finish_time(levels, [1] + [0] * (n - 1) + [1 + walk])
    cost_a = t_a * (w_step + w_agent * n)
    cost_b = t_b * (w_step + w_agent * n) + w_agent * (t_b - 1)
    return cost_b < cost_a


def expert_action(agent: int, team: int, local: int, max_agents: int, call_rule: str = "pays") -> int:
    """The scripted expert's action for ``agent`` in team ``team`` in local state
    ``local`` (choice 9). ``call_rule``: ``"pays"`` (the expert), ``"never"`` (a team that
    never calls) or ``"always"`` (the leader calls whenever the team is not full): the
    two references the expert's calls are measured against."""
    if call_rule not in CALL_RULES:
        raise ValueError(f"call_rule must be one of {CALL_RULES}, got {call_rule!r}")
    members = team_members(team)
    if agent not in members:
        raise ValueError(f"agent {agent} is not in team {team}")
    cell, levels, _ = decode_local_state(local)
    n = len(members)
    if sum(levels) == 0:
        return EXTINGUISH  # the episode has ended; any action
    if agent == 0 and n < max_agents and (call_rule == "always" or (call_rule == "pays" and call_pays(n, levels, cell))):
        return CALL
    goal = FIRE_CELLS[targets(levels, n)[members.index(agent)]]
    gx, gy, x, y = goal % SIDE, goal // SIDE, cell % SIDE, cell // SIDE
    if x != gx:
        return EAST if gx > x else WEST
    if y != gy:
        return SOUTH if gy > y else NORTH
    return EXTINGUISH


@functools.lru_cache(maxsize=None)
def expert_table(max_agents: int, call_rule: str = "pays") -> np.ndarray:
    """[8, 3, N_STATES] expert actions indexed by (team id, agent, local state); -1 where
    the agent is not in the team (team ids that cannot occur stay -1 throughout)."""
    agents(max_agents)
    table = np.full((1 << len(ALL_AGENTS), len(ALL_AGENTS), N_STATES), -1, dtype=np.int64)
    for n in range(1, max_agents + 1):
        team = (1 << n) - 1
        for i in range(n):
            table[team, i] = [expert_action(i, team, s, max_agents, call_rule) for s in range(N_STATES)]
    return table
