"""One closed-loop episode in the assembly cell: a robot policy of (team id, local state)
drives the Panda (and, by its CallAgent, calls the human proxy in) beside the task's
scripted human, and the episode is scored from the cell's ground truth.

The robot's policy is a table ``robot_table`` [4, 231] of action indices by (team id,
the robot's flat local state) (a learned model's greedy actions, computed from its
actors by ``hrcdata.irl.assembly_closed_loop``), or None for the task's scripted expert
(`hrcdata.tasks.assembly.expert_actions`). The human is always the task's scripted
expert. ``closed``: the closed team (Dec-AIRL's: the human walks in before the first step
and never leaves; `expert.TaskDriver`). The order is the one the cell draws from the
seed (or a preset), so every policy meets the same order on the same seed.

Per episode (`run_episode`), counted up to the step that assembles the table (or
``max_steps`` joint steps, ``finished`` false):
- ``steps``, ``seconds``: joint steps and simulated seconds to assemble (the cell's
  clock; a step lasts until both agents' motions are played and a called human has
  walked in);
- ``human_steps``: joint steps with the human in the team; ``human_seconds``: simulated
  seconds the human is in the cell (walking in, present or walking out, the cell's
  ``human_presence`` of each tick);
- adverse interactions: ``refused_actions``, an agent's action (not NoOp) that the task's
  preconditions refuse (`is_valid_action`: it changes nothing and is played as a rest;
  HoldInPlace and ScrewIn are accepted on a screwing that awaits them, partner or not);
  ``same_part``, joint steps in which both agents' motions act on the same part other
  than the screwing's hold and screw (`truth` "focus_part" of both at a decision tick);
  ``adverse`` their sum; ``calls``, the robot's CallAgent decisions.
"""

from __future__ import annotations

import numpy as np

from hrcdata.tasks import assembly as A

SCREWING_PAIR = {"HoldInPlace", "ScrewIn"}


def table_policy(robot_table: np.ndarray | None):
    """The joint policy of `TaskDriver`: the robot by its table (None: the expert), the
    human the scripted expert."""
    if robot_table is None:
        return A.expert_actions
    table = np.asarray(robot_table, dtype=np.int64)

    def act(state: A.JointState) -> tuple[int, int]:
        a_h = int(A.Action.NoOp) if state.human is None else A.expert_action(A.HUMAN, state.team, state.human.index)
        return int(table[state.team, state.robot.index]), a_h

    return act


def run_episode(task: dict) -> dict:
    """task {"policy": name, "seed", "robot_table" ([4, 231] or None), "closed", "cell":
    AssemblyCellConfig kwargs, "max_steps"}: the row of one episode (module docstring).
    Picklable, for `hrcdata.parallel.run_pool`."""
    from hrcdata.sim.cells.assembly.cell import AssemblyCell
    from hrcdata.sim.cells.assembly.config import AssemblyCellConfig
    from hrcdata.sim.cells.assembly.expert import TaskDriver

    config = AssemblyCellConfig(**task["cell"])
    max_steps = int(task.get("max_steps", A.MAX_STEPS))
    log: list[tuple[A.JointState, tuple[int, int]]] = []
    base = table_policy(task["robot_table"])

    def policy(state):
        actions = base(state)
        log.append((state, actions))
        return actions

    row = {"policy": task["policy"], "seed": int(task["seed"]), "closed": bool(task["closed"]), "finished": False,
           "steps": None, "seconds": None, "same_part": 0}
    dt = 1.0 / config.fps
    human_ticks = 0
    with AssemblyCell(config, seed=task["seed"]) as cell:
        order = cell.driver.state.order  # the cell's own draw from the seed (or its preset)
        driver = cell.driver = TaskDriver(cell, order=order, policy=policy, closed=bool(task["closed"]))
        row["order"] = [A.SUBTASKS[k] for k in order]
        for tick in cell.run(max_steps * 10 * max(config.robot_step_s, config.human_step_s) + 60.0):
            truth = tick.groundtruth
            human_ticks += int(truth["team"]["human_presence"] != "outside")
            robot, human = truth["agents"]["robot"], truth["agents"]["human"]
            if robot.get("decision") and human.get("decision") and robot["focus_part"] is not None and \
                    robot["focus_part"] == human["focus_part"] and {robot["action"], human["action"]} != SCREWING_PAIR:
                row["same_part"] += 1
            if driver.state.finished or driver.steps >= max_steps:
                row["finished"] = bool(driver.state.finished)
                break
        else:
            raise RuntimeError(f"seed {task['seed']}: the episode ran out of simulated time before "
                               f"{max_steps} steps")
        steps = driver.steps
        seconds = cell.time_s
    played = log[:steps]
    refused = 0
    for state, actions in played:
        for agent in range(len(A.AGENTS)):
            local = state.local(agent)
            if local is not None and actions[agent] != A.Action.NoOp and \
                    not A.is_valid_action(local, actions[agent], agent):
                refused += 1
    row.update(steps=steps if row["finished"] else None, seconds=round(seconds, 4) if row["finished"] else None,
               steps_run=steps, seconds_run=round(seconds, 4),
               human_steps=sum(state.human is not None for state, _ in played),
               human_seconds=round(human_ticks * dt, 4), refused_actions=refused,
               calls=sum(int(a[A.ROBOT] == A.Action.CallAgent) for _, a in played))
    row["adverse"] = row["refused_actions"] + row["same_part"]
    return row
