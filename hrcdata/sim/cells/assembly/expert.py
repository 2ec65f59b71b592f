"""`TaskDriver`: the assembly task's team, step by step, driving the cell's bodies.

The team's state is the task's own (`hrcdata.tasks.assembly`: `start_state`,
`team_step`), its joint actions the scripted expert's (`expert_actions`) or any policy
of the joint state. One joint step of the oDec-MDP is played as one motion per agent in
the team (`motions`), decided together at the step's first tick; the step ends when both
motions are played and, after a call that brings the human in, once the human has
walked up to the bench. Then `team_step` gives the next state: the human leaving walks
out (`AssemblyCell.dismiss_human`), a call lights the lamp until it is answered, and the
completion tag shows after each of the human's steps that did something (thesis 7.3.2:
"an AprilTag positioned just outside the workspace was used to signal the completion of
actions, which participants activated after each task step").

What a motion does to the parts is decided from the step's outcome before it is played
(`team_step` is a pure function): a Place that the rules accept puts its part on its
goal, a ScrewIn that advances the screwing drives a screw, an action that changes nothing
in its state is played as a rest (NoOp). So every frame's parts agree with the task's
state: a part is placed or screwed exactly when its subtask is done.

Ground truth (`truth`, merged into the cell's): "members" (the agents in the task's
team), "team_id" (`hrcdata.tasks.assembly.team_id`), "task" {"order", "done", "step",
"finished"}, and per agent "in_team", "state" ({"task_name", "task_status", "collab"},
the decision state: the local state at the step's start, held through the step; None
while absent), "state_index" (-1 absent), "action" / "action_index" (the action being
played; None / -1 absent), "decision" (the action started at this tick),
"decision_id" (the agent's decisions so far, this one included), "focus_part".
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from hrcdata.sim.cells.assembly.motions import AssemblyMotions, Effect
from hrcdata.tasks import assembly as A

Policy = Callable[[A.JointState], tuple[int, int]]


def effect_of(state: A.JointState, actions: tuple[int, int], out: A.StepOutcome, agent: int,
              carrying: str | None) -> Effect:
    """What `agent`'s action does in this joint step (`motions.Effect`)."""
    local = state.local(agent)
    action = int(actions[agent])
    if local is None or not A.is_valid_action(local, action, agent) or action == A.Action.NoOp:
        return Effect("rest")
    k = local.subtask
    part = A.SUBTASK_PART[k] if k >= 0 else None
    if action == A.Action.ChooseTask:
        return Effect("choose")
    if action == A.Action.Pick:
        return Effect("pick", part)
    if action == A.Action.Place:
        return Effect("place", part)
    if action == A.Action.HoldInPlace:
        return Effect("hold", part)
    if action == A.Action.ScrewIn:
        after = out.state.local(agent)
        advanced = after is not None and after.status != local.status
        site = 0 if local.status == A.Status.Called else 1
        return Effect("screw", part, site) if advanced else Effect("reach", part)
    if action == A.Action.CallAgent:
        return Effect("call", part) if agent == A.ROBOT else Effect("wave")
    if action == A.Action.ResetTask:
        return Effect("put_back", carrying) if carrying else Effect("rest")
    return Effect("rest")


class TaskDriver:
    """Drives an `AssemblyCell` by the task's team (module docstring); the cell calls it
    at the start of every tick (`AssemblyCell.run`)."""

    def __init__(self, cell, order=None, rng: np.random.Generator | None = None, policy: Policy = A.expert_actions,
                 closed: bool = False):
        self.cell = cell
        # closed: the closed team (Dec-AIRL's): the human is called in before the first step and never leaves
        self.state = A.start_state(order=order, rng=rng, closed=closed)
        self.policy = policy
        self.motions = AssemblyMotions(cell)
        self.actions: tuple[int, int] | None = None
        self.outcome: A.StepOutcome | None = None
        self.decision_state: A.JointState = self.state
        self.decision_ids = {"robot": 0, "human": 0}
        self.decided = {"robot": False, "human": False}
        self.focus: dict[str, str | None] = {"robot": None, "human": None}
        self.steps = 0
        self._human_was_in = False

    # -- the cell's per-tick callback
    def __call__(self, cell) -> None:
        self.decided = {"robot": False, "human": False}
        if self.state.closed and self.steps == 0 and self.actions is None and cell.presence != "present":
            if cell.presence == "outside":
                cell.call_human()  # the closed team's human walks in before the first step
            return
        if self.state.closed and self.steps == 0 and self.actions is None and cell.lamp_on:
            cell.answer_call()
        if self.actions is not None and self._step_over():
            self._commit()
        if self.actions is None:
            self._decide()
        self.motions.tick("robot")
        if self.decision_state.human is not None:
            self.motions.tick("human")

    def _step_over(self) -> bool:
        if not (self.motions.done("robot") and self.motions.done("human")):
            return False
        return not (self.outcome.entered and self.cell.presence != "present")

    def _decide(self) -> None:
        state = self.state
        actions = tuple(int(a) for a in self.policy(state))
        out = A.team_step(state, actions)
        self.actions, self.outcome, self.decision_state = actions, out, state
        fps = self.cell.config.fps
        steps = {"robot": self.cell.config.robot_step_s, "human": self.cell.config.human_step_s}
        for agent_index, agent in enumerate(A.AGENTS):
            local = state.local(agent_index)
            hand = self.motions.hands[agent]
            if local is None:
                hand.primitive = None
                self.focus[agent] = None
                continue
            if agent == "human" and not self._human_was_in:
                hand.pose = self.motions.rest_pose("human")  # it has just walked up: its hand from rest
            carrying = hand.carrying[1] if hand.carrying is not None and hand.carrying[0] == "part" else None
            effect = effect_of(state, actions, out, agent_index, carrying)
            self.decision_ids[agent] += 1
            self.decided[agent] = True
            self.focus[agent] = effect.part
            n = max(1, int(round(steps[agent] * fps)))
            hand.primitive = self.motions.build(agent, actions[agent_index], effect, n, self.decision_ids[agent])
        self._human_was_in = state.human is not None
        if actions[A.ROBOT] == A.Action.CallAgent and A.is_valid_action(state.robot, actions[A.ROBOT], A.ROBOT):
            self.cell.call_human()

    def _commit(self) -> None:
        state, actions, out = self.decision_state, self.actions, self.outcome
        if actions[A.ROBOT] == A.Action.CallAgent and self.cell.lamp_on:
            self.cell.answer_call()
        if out.left:
            self.cell.dismiss_human()
            self._human_was_in = False
        human = state.human
        if human is not None and actions[A.HUMAN] != A.Action.NoOp and out.state.human != human:
            self.cell.signal_completion()
        self.state = out.state
        self.actions = self.outcome = None
        self.steps += 1

    # -- ground truth
    def truth(self) -> dict:
        state = self.decision_state
        agents = {}
        for agent_index, agent in enumerate(A.AGENTS):
            local = state.local(agent_index)
            playing = self.actions is not None and local is not None
            action = self.actions[agent_index] if playing else None
            agents[agent] = {
                "in_team": local is not None,
                "state": None if local is None else {
                    factor: values[v] for (factor, values), v in zip(A.STATE_FACTORS, (local.name, local.status,
                                                                                        local.collab))},
                "state_index": -1 if local is None else local.index,
                "action": None if action is None else A.ACTIONS[action],
                "action_index": -1 if action is None else int(action),
                "decision": bool(self.decided[agent]),
                "decision_id": self.decision_ids[agent],
                "focus_part": self.focus[agent] if local is not None else None,
            }
        team = [agent for i, agent in enumerate(A.AGENTS) if state.local(i) is not None]
        return {"members": team, "team_id": state.team, "agents": agents,
                "task": {"order": [A.SUBTASKS[k] for k in state.order],
                         "done": [A.SUBTASKS[k] for k in range(A.N_SUBTASKS) if state.done[k]],
                         "step": state.t, "finished": state.finished}}
