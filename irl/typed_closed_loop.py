"""Closed loop in the typed sorting cell (thesis Table 8.1 in the cell, issue 32 s. 4): a
learned `sorting-typed` robot policy (`hrcdata train tb-dec-airl`, with or without the
belief input) drives the PyBullet cell's Panda beside the cell's scripted typed human,
who tires, rests, gestures and recovers by the domain's rules (`hrcdata record sorting
--typed`'s cell, `hrcdata.sim.cells.sorting.typed`).

Driver (`TypedLearnedRobot`): at every robot decision the typed cell hands over the
robot's typed local state (its sorting state, its mode and indication flag: the domain's
index) and the robot's belief b(Fatigued) over the human, the exact Eq. 8.1 filter the
cell keeps for its scripted robot over the human's finished steps; the model folder's
robot policy table (policy_robot.csv over state × belief bin) gives the first most
probable action at the bin of b (a model without the belief input has one bin). A
signal (SpeedUp / SlowDown) switches the Panda's speed when it ends, as the scripted
robot's does; a task action runs its motion primitive; an action not valid in the
state (a task action its state refuses, or the human's ThumbsUp / ThumbsDown) is counted
and run as Noop (the cell does this). The learned and the scripted robot act on the same
belief, so they differ only by the policy.

Scoring, per episode, from the simulator's truth of every tick (the untyped closed
loop's `closed_loop.score_ticks`): onions sorted = the placements (an onion released
into a bin or back on the belt), and the evaluation reward of Table 8.1 = correct − wrong
placements (+1 a blemished onion in a bin or a good one back on the belt, −1 the other
two); adverse interactions as in the untyped loop; plus the share of robot decisions in
the super-collaborative mode, the robot's signals and the human's fatigued share of
ticks. `evaluate` runs the model, an optional baseline model (the other of TB-Dec-AIRL /
Dec-AIRL) and the cell's scripted typed robot (the expert) on the same seeds; the cell
class is the caller's (the CLI gives `hrcdata.sim.cells.sorting.typed`'s: irl does not
import the simulator).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.fileio import read_json_document
from hrcdata.irl import sorting_typed as T
from hrcdata.irl.closed_loop import COUNTS, check_episodes, run_episodes, score_ticks
from hrcdata.irl.team_model import MODEL_FILE, MODEL_FORMAT
from hrcdata.tasks import sorting as S

DOMAIN = T.NAME
EXPERT = "expert"
DEFAULT_SECONDS = 120.0


class TypedLearnedRobot:
    """A typed model's robot policy as the typed cell's robot driver (module docstring)."""

    def __init__(self, model_dir: str | Path):
        self.model_dir = Path(model_dir)
        self.doc, self.table = load_typed_policy(self.model_dir, "robot")
        self.bins = self.table.shape[1]
        self.task_action = int(S.Action.Noop)

    def typed_action(self, typed_state: int, belief_fatigued: float) -> int:
        """The policy's typed action in ``typed_state`` at the bin of ``belief_fatigued``;
        the task action the cell then asks for (`__call__`) is kept."""
        b = 0 if self.bins == 1 else int(np.clip(np.rint(belief_fatigued * (self.bins - 1)), 0, self.bins - 1))
        action = int(np.argmax(self.table[typed_state, b]))
        self.task_action = action if action < T.N_TASK_ACTIONS else int(S.Action.Noop)
        return action

    def __call__(self, state: S.LocalState, cell) -> int:
        return self.task_action


def load_typed_policy(model_dir: Path, agent: str) -> tuple[dict, np.ndarray]:
    """model.json and ``agent``'s policy table [384 states, belief bins, 10 actions] of a
    `sorting-typed` model folder; a folder of another domain or with a malformed table is
    one line."""
    import pandas as pd

    doc = read_json_document(model_dir / MODEL_FILE, MODEL_FORMAT, "team model")
    if doc.get("domain") != DOMAIN:
        raise BadInputError(f"{model_dir}: a model of domain {doc.get('domain')!r}, not {DOMAIN}")
    path = model_dir / doc.get("policy_files", {}).get(agent, f"policy_{agent}.csv")
    try:
        frame = pd.read_csv(path)
    except (OSError, ValueError) as err:
        raise BadInputError(f"{path}: unreadable policy table ({err})") from None
    bins = 1 if doc.get("belief_bins") is None else len(doc["belief_bins"])
    missing = [c for c in ("state", *T.ACTIONS) if c not in frame.columns]
    if missing or len(frame) != T.N_STATES * bins:
        raise BadInputError(f"{path}: expected columns state, belief, {', '.join(T.ACTIONS)} and "
                            f"{T.N_STATES} x {bins} rows; got {len(frame)} rows" + (f", missing {missing}" if missing
                                                                                      else ""))
    frame = frame.sort_values(["state", "belief"] if bins > 1 else ["state"], kind="stable")
    table = frame[list(T.ACTIONS)].to_numpy(np.float64).reshape(T.N_STATES, bins, T.N_ACTIONS)
    if not np.isfinite(table).all():
        raise BadInputError(f"{path}: non-finite probabilities")
    return doc, table


def typed_counts(ticks) -> dict:
    """The typed shares of an episode's truth (module docstring): robot decisions in the
    super-collaborative mode and its signals, the human's fatigued ticks."""
    decisions = super_decisions = signals = fatigued = n = 0
    for truth in ticks:
        robot, human = truth["agents"]["robot"], truth["agents"]["human"]
        n += 1
        fatigued += int(human["type_index"] == 1)
        if robot["decision"]:
            decisions += 1
            super_decisions += int(robot["type_index"] == 1)
            signals += int(robot["typed_action_index"] in T.SIGNALS["robot"])
    return {"robot_super_share": super_decisions / decisions if decisions else None, "robot_signals": signals,
            "human_fatigued_share": fatigued / n if n else None}


def run_episode(task: dict) -> dict:
    """One episode: task {"policy", "model_dir" (None: the scripted robot), "seed",
    "seconds", "cell": config kwargs, "cell_class", "config_class" (the typed cell's)};
    its counts and scores. Picklable."""
    driver = None if task["model_dir"] is None else TypedLearnedRobot(task["model_dir"])
    config = task["config_class"](**task["cell"])
    with task["cell_class"](config, seed=task["seed"], robot_policy=driver) as cell:
        ticks = list(cell.run_task(task["seconds"]))
        invalid = cell.robot.invalid_actions
    counts = score_ticks(ticks)
    counts["invalid_actions"] = invalid
    return {"policy": task["policy"], "seed": task["seed"], **counts, "sorted": counts["correct"] + counts["wrong"],
            "reward": counts["correct"] - counts["wrong"], **typed_counts(ticks)}


def summarise(rows: list[dict]) -> dict:
    """Means ± std over episodes of onions sorted and reward, totals of the counts."""
    sorted_, reward = (np.array([r[k] for r in rows], float) for k in ("sorted", "reward"))
    shares = {k: [r[k] for r in rows if r[k] is not None] for k in ("robot_super_share", "human_fatigued_share")}
    return {"episodes": len(rows), "sorted_mean": float(sorted_.mean()), "sorted_std": float(sorted_.std()),
            "reward_mean": float(reward.mean()), "reward_std": float(reward.std()),
            **{k: int(sum(r[k] for r in rows)) for k in (*COUNTS, "robot_signals")},
            **{k: float(np.mean(v)) if v else None for k, v in shares.items()}}


@dataclasses.dataclass(frozen=True)
class TypedClosedLoopSettings:
    episodes: int
    seconds: float = DEFAULT_SECONDS
    seed: int = 0

    def __post_init__(self):
        check_episodes(self.episodes, self.seconds, self.seed)


def evaluate(model_dir: str | Path, settings: TypedClosedLoopSettings, cell_class, config_class,
             baseline_dir: str | Path | None = None, jobs: int = 1, cell: dict | None = None,
             on_episode=None) -> dict:
    """Episodes seed, seed + 1, ... for the model, the baseline model (if any) and the
    scripted typed robot, on the same seeds, in ``cell_class(config_class(**cell), seed,
    robot_policy)`` (the typed sorting cell); {"settings", "cell", "policies": {name:
    {"model_dir", "episodes", "total"}}}. The model folders are checked here, before any
    episode, so a bad one is one line."""
    models = {}
    for path in (model_dir, baseline_dir):
        if path is None:
            continue
        doc, _ = load_typed_policy(Path(path), "robot")
        name = doc.get("learner", "learned")
        if name in models or name == EXPERT:
            name = f"{name} ({Path(path).name})"
        models[name] = str(path)
    models[EXPERT] = None
    cell = {"width": 16, "height": 12, **(cell or {})}  # nothing is rendered: the truth drives the robot
    tasks = [{"policy": name, "model_dir": path, "seed": settings.seed + k, "seconds": settings.seconds,
              "cell": cell, "cell_class": cell_class, "config_class": config_class}
             for name, path in models.items() for k in range(settings.episodes)]
    rows = run_episodes(run_episode, tasks, jobs, "policy", "typed closed-loop", on_episode)
    return {"settings": dataclasses.asdict(settings), "cell": cell,
            "policies": {name: {"model_dir": path, "episodes": rows[name], "total": summarise(rows[name])}
                         for name, path in models.items()}}
