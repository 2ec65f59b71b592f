"""Closed loop in the sorting cell: a learned robot policy drives the PyBullet cell's
robot beside the scripted human, and the sort is scored from the simulator's truth
(thesis, Table 6.3).

Driver (`LearnedRobot`, the cell's `robot_policy` hook): at every robot decision tick
the cell hands over the robot's observed local state (the interaction flag set as the
cell's protocol sets it); the model folder's robot policy
(`team_model.TeamPolicy`, greedy: the first most probable action of
``policy_robot.csv``) picks the action, and the cell runs that action's motion
primitive. An action not valid in the state is counted and run as Noop (the cell
does this). The human is the cell's scripted expert.

The robot's view (`senses`): without, the robot reads which onion to pick, its
blemish (at a Detect and after an Inspect) and whether the human contends for the
belt off the simulator's truth; with senses (the cell's `RobotSenses`, made in each
worker by a picklable factory: the robot's own camera is
`hrcdata.labelers.sorting.robot_senses.PerceivedSensesFactory`, which the CLI composes; irl
imports no perception) it gets them from there, the learned and the scripted robot
alike, so the two still differ only by the policy. Its
holding and its hand's region are proprioception, the simulator's either way; the
senses' errors are counted against the truth of each tick (`seen_<key>` counts).

The human's part of the robot's view can be noisy (the seed's robustness test,
`team_metrics.execute`): with ``noise`` q the human's local state is seen through
`domains.sorting_team.observation_model(q)` (a known onion prediction seen flipped
with probability q). A centralised policy (``actor_input`` global) reads that seen
state; the robot's own interaction flag is ``sensed`` (default: part of its local
state, as a Dec-MDP agent observes it, so the noise cannot reach it) or
``inferred`` (the robot contends as the cell says, and reads the human's contention
off the seen state, `contends_for_belt`; the noise reaches it there).

Scoring, per episode, from the ground truth of every tick (`score_ticks`):
- The sort (Table 6.3): an onion counts once it is decided - in a bin, or past the
  agents' reach on the belt (downstream of both reach windows, or gone under the exit
  hood) - and only if it was offered to the team: it came in upstream of both reach
  windows or an agent held it (onions laid down past the reach at the start were never
  sortable). TP = blemished onion in a bin, FP = good onion in a bin, FN = blemished
  onion passed on the belt, TN = good onion passed; precision = TP / (TP + FP),
  recall = TP / (TP + FN). The robot's own sort counts only its bin (TP, FP) against
  the same FN: a robot that bins nothing has recall 0 whenever a blemished onion got
  through.
- Placements: correct = a blemished onion released into a bin or a good one put back
  on the belt; wrong = the other two (team and robot).
- Adverse interactions: the human's hand and the robot's gripper both in the belt
  region at once (`regions.over_belt` of each; counted once per stretch of such
  ticks, and the ticks too); and the Dec-MDP's count: robot decisions other than Noop
  in an interaction state.
- Invalid actions of the policy, and robot decisions.

`evaluate` runs the episodes for the learned robot and, in the same run and on the
same seeds, for the cell's own scripted robot (the baseline: precision and recall ~1,
no adverse interaction).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.tasks import sorting as S
from hrcdata.tasks.sorting.regions import HUMAN_REGIONS, REGIONS, ROBOT_REGIONS, over_belt

INTERACTION_SOURCES = ("sensed", "inferred")
ROBOTS = ("learned", "expert")
DEFAULT_SECONDS = 120.0
# The agents' reach along the belt: onions fed in upstream of it are offered to the
# team; past it (and not held) they are decided.
REACH_START_X = min(ROBOT_REGIONS.pick_x[0], HUMAN_REGIONS.pick_x[0])
REACH_END_X = max(ROBOT_REGIONS.pick_x[1], HUMAN_REGIONS.pick_x[1])
COUNTS = ("tp", "fp", "tn", "fn", "robot_tp", "robot_fp", "correct", "wrong", "robot_correct", "robot_wrong",
          "adverse", "adverse_ticks", "interaction_acts", "invalid_actions", "decisions", "undecided")


class LearnedRobot:
    """A team model's robot policy as the cell's `robot_policy` (module docstring)."""

    def __init__(self, policy, noise: float = 0.0, interaction: str = "sensed",
                 rng: np.random.Generator | None = None):
        if interaction not in INTERACTION_SOURCES:
            raise BadInputError(f"interaction must be one of {', '.join(INTERACTION_SOURCES)}, got {interaction!r}")
        if not 0.0 <= noise <= 1.0:
            raise BadInputError(f"noise must be a flip rate in [0, 1], got {noise}")
        self.policy, self.noise, self.interaction = policy, float(noise), interaction
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.confusion = None
        if noise > 0:
            from hrcdata.irl.domains.sorting_team import observation_model
            from hrcdata.irl.team_metrics import state_confusion

            self.confusion = state_confusion(observation_model(noise))  # [S·A, S]

    def seen_human(self, cell) -> S.LocalState:
        """The human's local state as the robot sees it (interaction flag as it is)."""
        human = cell.human.local_state().with_interaction(cell._interaction())
        if self.confusion is None:
            return human
        action = cell.human.action_under_way()
        row = self.confusion[human.index * S.N_ACTIONS + (int(S.Action.Noop) if action is None else action)]
        return S.decode_state(int(self.rng.choice(S.N_LOCAL_STATES, p=row / row.sum())))

    def __call__(self, state: S.LocalState, cell) -> int:
        needs_human = self.policy.actor_input != "local" or self.interaction == "inferred"
        if not needs_human:
            return self.policy.action("robot", state.index)
        human = self.seen_human(cell)
        if self.interaction == "inferred":
            flag = int(cell.robot.contends() and S.contends_for_belt(human))
            state = state.with_interaction(flag)
        if self.policy.actor_input == "local":
            return self.policy.action("robot", state.index)
        return self.policy.action("robot", state.index, human.with_interaction(state.interaction).index)


def _ratio(num: float, den: float) -> float | None:
    return float(num / den) if den > 0 else None


def sort_scores(counts: dict) -> dict:
    """Precision and recall of the team's and the robot's sort (None where 0/0)."""
    return {"precision": _ratio(counts["tp"], counts["tp"] + counts["fp"]),
            "recall": _ratio(counts["tp"], counts["tp"] + counts["fn"]),
            "robot_precision": _ratio(counts["robot_tp"], counts["robot_tp"] + counts["robot_fp"]),
            "robot_recall": _ratio(counts["robot_tp"], counts["robot_tp"] + counts["fn"])}


def score_ticks(ticks) -> dict:
    """The counts of `COUNTS` from an episode's task ground truth ("agents", "objects"
    of every tick, `SortingCell.run_task`), without invalid actions (the cell keeps
    those). Module docstring for the rules."""
    counts = dict.fromkeys(COUNTS, 0)
    blemished: dict[str, bool] = {}
    offered: set[str] = set()
    last: dict[str, dict] = {}
    both_before = False
    for truth in ticks:
        robot, human = truth["agents"]["robot"], truth["agents"]["human"]
        now = {o["id"]: o for o in truth["objects"]}
        for oid, o in now.items():
            if oid not in blemished:
                blemished[oid] = bool(o["blemished"])
                if o["position"][0] <= REACH_START_X:
                    offered.add(oid)
            before = last.get(oid)
            if o["status"].startswith("held_by_"):
                offered.add(oid)
            elif before is not None and before["status"].startswith("held_by_"):
                agent = before["status"][len("held_by_"):]
                binned = o["status"].endswith("_bin")
                right = binned == blemished[oid]
                counts["correct" if right else "wrong"] += 1
                if agent == "robot":
                    counts["robot_correct" if right else "robot_wrong"] += 1
        for oid in set(last) - set(now):  # gone under the exit hood
            last[oid] = {**last[oid], "status": "exited"}
        last.update(now)
        both = (over_belt(robot["hand_position"], REGIONS["robot"])
                and over_belt(human["hand_position"], REGIONS["human"]))
        counts["adverse_ticks"] += int(both)
        counts["adverse"] += int(both and not both_before)
        both_before = both
        if robot["decision"]:
            counts["decisions"] += 1
            counts["interaction_acts"] += int(robot["state"]["interaction"] == "1" and robot["action"] != "Noop")
    for oid, o in last.items():
        if oid not in offered:
            continue
        status, bad = o["status"], blemished[oid]
        if status.endswith("_bin"):
            counts["tp" if bad else "fp"] += 1
            if status == "in_robot_bin":
                counts["robot_tp" if bad else "robot_fp"] += 1
        elif status == "exited" or (status in ("on_belt", "returned_to_belt") and o["position"][0] > REACH_END_X):
            counts["fn" if bad else "tn"] += 1
        else:
            counts["undecided"] += 1
    return counts


def run_episode(task: dict) -> dict:
    """One episode: task {"robot": "learned" | "expert", "model_dir", "seed", "seconds",
    "noise", "interaction", "cell": SortingCellConfig kwargs, "senses": None or the
    settings' factory}; returns its counts and scores (with senses also their counts,
    `seen_<key>`). Picklable, for `hrcdata.parallel.run_pool`."""
    from hrcdata.irl.team_model import TeamPolicy
    from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig

    driver = None
    if task["robot"] == "learned":
        channel = np.random.default_rng(np.random.SeedSequence([task["seed"], 1]))
        driver = LearnedRobot(TeamPolicy.load(task["model_dir"]), task["noise"], task["interaction"], channel)
    senses = task["senses"]() if task.get("senses") is not None else None
    with SortingCell(SortingCellConfig(**task["cell"]), seed=task["seed"], robot_policy=driver,
                     robot_senses=senses) as cell:
        counts = score_ticks(cell.run_task(task["seconds"]))
        counts["invalid_actions"] = cell.robot.invalid_actions
    if senses is not None:
        counts.update({f"seen_{k}": int(v) for k, v in senses.stats.items()})
    return {"robot": task["robot"], "seed": task["seed"], **counts, **sort_scores(counts)}


def run_episodes(run_episode, tasks: list[dict], jobs: int, key: str, what: str, on_episode=None
                 ) -> dict[str, list[dict]]:
    """Run closed-loop episode ``tasks`` (dicts with ``key`` naming the policy and
    ``seed``) through ``run_episode`` in ``jobs`` worker processes; each policy's rows in
    the tasks' order. A worker that died is one error naming ``what`` episode it ran.
    The sorting, typed-sorting and assembly closed loops share it."""
    from hrcdata.parallel import run_in_order

    rows = run_in_order(run_episode, tasks, jobs, lambda i, t: f"{what} episode {t[key]} seed {t['seed']}",
                        None if on_episode is None else lambda done, row: on_episode(row))
    out: dict[str, list[dict]] = {}
    for t, row in zip(tasks, rows):
        out.setdefault(t[key], []).append(row)
    return out


def summarise(rows: list[dict]) -> dict:
    """Totals of the counts over episodes (the senses' too, where there are any), pooled
    precision and recall, and per-episode means of the counts."""
    keys = list(COUNTS) + [k for k in rows[0] if k.startswith("seen_")]
    total = {k: int(sum(r[k] for r in rows)) for k in keys}
    return {"episodes": len(rows), **total, **sort_scores(total),
            **{f"{k}_per_episode": total[k] / len(rows) for k in ("adverse", "correct", "wrong", "invalid_actions")}}


def check_episodes(episodes: int, seconds: float, seed: int) -> None:
    """The run settings every cell's closed loop takes, or one line naming the option."""
    if episodes < 1:
        raise BadInputError(f"--episodes must be positive, got {episodes}")
    if not seconds > 0:
        raise BadInputError(f"--seconds must be positive, got {seconds}")
    if seed < 0:
        raise BadInputError(f"--seed must be non-negative, got {seed}")


@dataclasses.dataclass(frozen=True)
class ClosedLoopSettings:
    episodes: int
    seconds: float = DEFAULT_SECONDS
    seed: int = 0
    noise: float = 0.0
    interaction: str = "sensed"
    # The robot's view of the onions and of the human: None, the simulator's truth; else a
    # picklable callable each episode calls in its worker for its `RobotSenses` (the
    # robot's own camera: `hrcdata.labelers.sorting.robot_senses.PerceivedSensesFactory`), on
    # images of width x height (the cell renders nothing without senses).
    senses: Callable[[], object] | None = None
    width: int = 320
    height: int = 240

    @property
    def robot_view(self) -> str:
        return "simulator" if self.senses is None else "perception"

    def __post_init__(self):
        check_episodes(self.episodes, self.seconds, self.seed)
        if not 0.0 <= self.noise <= 1.0:
            raise BadInputError(f"--noise must be a flip rate in [0, 1], got {self.noise}")
        if self.interaction not in INTERACTION_SOURCES:
            raise BadInputError(f"--interaction must be one of {', '.join(INTERACTION_SOURCES)}, "
                                f"got {self.interaction!r}")
        if self.senses is not None and not (self.width >= 64 and self.height >= 48):
            raise BadInputError(f"perception needs images of at least 64x48, got {self.width}x{self.height}")

    def cell(self) -> dict:
        """The cell's image size: only perception renders anything."""
        if self.robot_view == "perception":
            return {"width": self.width, "height": self.height}
        return {"width": 16, "height": 12}


def evaluate(model_dir: str | Path, settings: ClosedLoopSettings, jobs: int = 1, cell: dict | None = None,
             robots: tuple[str, ...] = ROBOTS, on_episode=None) -> dict:
    """Episodes seed, seed + 1, ... for each of `robots` (the learned policy and the
    expert baseline, on the same seeds); returns {"model_dir", "learner", "settings",
    "cell", robot: {"episodes": [rows], "total": summary}}. The model folder is checked once,
    here, so a bad one is one line before any episode starts."""
    from hrcdata.irl.team_model import TeamPolicy

    model_dir = Path(model_dir)
    learner = TeamPolicy.load(model_dir).learner if "learned" in robots else None
    cell = {**settings.cell(), **(cell or {})}
    tasks = [{"robot": robot, "model_dir": str(model_dir), "seed": settings.seed + k, "seconds": settings.seconds,
              "noise": settings.noise, "interaction": settings.interaction, "cell": cell, "senses": settings.senses}
             for robot in robots for k in range(settings.episodes)]
    rows = run_episodes(run_episode, tasks, jobs, "robot", "closed-loop", on_episode)
    described = {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings) if f.name != "senses"}
    described.update(robot_view=settings.robot_view, senses=None if settings.senses is None else repr(settings.senses))
    out = {"model_dir": str(model_dir), "learner": learner, "settings": described, "cell": cell}
    for robot in robots:
        out[robot] = {"episodes": rows[robot], "total": summarise(rows[robot])}
    return out
