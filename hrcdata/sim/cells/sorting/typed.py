"""The typed sorting cell (`hrcdata record sorting --typed`): the sorting cell with the
human's fatigue, its thumbs gestures and the Panda's two speeds, under the rules of the
`sorting-typed` task (`hrcdata.tasks.sorting.typed`, thesis ch. 8), which this module
reads, never copies.

Each agent's decisions are its steps in the domain's sense:
- The human's type (Unfatigued / Fatigued) moves by the domain's rule 3 at the end of
  each of its steps: a working step (a task action other than Noop) tires an unfatigued
  human with probability `FATIGUE_HAZARD`, a fatigued one recovers with `RECOVERY` per
  step; a change clears its indication flag, a gesture that says something new sets it.
- Both agents choose as the domain's expert (`expert_actions`): the human gives
  ThumbsDown once fatigued, rests (Noop) while fatigued, gives ThumbsUp once rested,
  and otherwise sorts as the untyped cell's human; the robot keeps its exact Eq. 8.1
  belief over the human's type (`ROBOT_FILTER`, updated with each of the human's
  finished steps) and gives SpeedUp / SlowDown when the expert does, otherwise it
  sorts as the untyped cell's robot.
- The robot's modes are speeds: a super-collaborative robot's motions take
  `COLLABORATIVE_COMPLETION` (0.5) of a collaborative one's (the domain's collaborative
  robot completes a task action in a step with that probability, a super one every
  step: twice as fast); its joints stay within their velocity limits, so the fastest
  segments are capped (`PandaArm`). A signal (SpeedUp / SlowDown) lasts
  `signal_hold_s`: the arm holds its place while the gripper turns about its own axis
  by `SIGNAL_TWIST` (+0.5 rad for SpeedUp, -0.5 for SlowDown) and back between two still
  ticks, a gesture of the robot's own that its joints show; the mode changes when it ends.
- A fatigued human moves `fatigued_slowdown` times slower (its gestures; its task
  actions take no effect in the domain, and its expert takes none) and each of its rest
  steps (Noop) lasts `rest_step_s`. Rule 5: the agents interact only while the human is
  unfatigued.
- A gesture: the gloved right hand rises to `GESTURE_PALM` (in front of the right
  shoulder, away from every named region, so the end-effector location it keeps is the
  one it had: a gesture is a Noop for the sorting task), curls into a fist with the
  thumb out, is rolled thumb up (ThumbsUp, palm up) or thumb down (ThumbsDown, palm
  down), held `gesture_hold_s`, and goes back. cam_robot (the camera facing the human)
  sees it.

The sorting task's ground truth stays as the untyped cell writes it (a gesture or a
signal is the action Noop there, so `hrcdata extract` without --typed reads a typed
recording as any other); each agent's entry in /groundtruth/agents adds the typed
fields (`TYPED_FIELDS`): "type" / "type_index" (the human's fatigue, the robot's mode),
"indication", "typed_action" / "typed_action_index" (the domain's ten actions: a
gesture or signal, else the task action), "typed_state_index" (the domain's index of
the decision state: base + 96·(type + 2·indication), type and flag as at the decision),
"gesture" (the signal of the action under way, "none" otherwise), "gesture_shown" (the
hand holds the gesture pose this frame); the robot's also "belief_fatigued" (its b).
Every recording carries the `hrcdata.typed` metadata record (`typed_records`): the
domain, the type names, and where the gesture is shown.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from hrcdata.config import Range, knob
from hrcdata.rigs.spec import TYPED_RECORD
from hrcdata.sim.cells.sorting.cell import SortingCell
from hrcdata.sim.cells.sorting.config import SortingCellConfig
from hrcdata.sim.cells.sorting.sorter import Sorter
from hrcdata.sim.primitives import Primitive, Segment
from hrcdata.tasks.sorting import typed as domain
from hrcdata.tasks.sorting.mdp import Action, LocalState

TYPED_FIELDS = ("type", "type_index", "indication", "typed_action", "typed_action_index", "typed_state_index",
                "gesture", "gesture_shown")
ROBOT, HUMAN = domain.ROBOT, domain.HUMAN
# The gesture pose of the human's palm (world frame): forward of its right shoulder at
# chest height, the arm half stretched (its forearm then runs below the fist, not in front
# of the thumb), 30 cm from its inspection pose and 40 cm from home, so it lies in no
# named region (`hrcdata.tasks.sorting.regions`), and in cam_robot's view past the Panda.
GESTURE_PALM = (-0.33, 0.08, 1.32)
GESTURE_RADIUS_M = 0.12  # a hand within this of GESTURE_PALM is in the gesture pose (the record's)
GESTURE_TWIST = {domain.THUMBS_UP: np.pi, domain.THUMBS_DOWN: 0.0}  # palm up: the thumb up; palm down: down
# The fingers pitched up for ThumbsDown: its thumb, at the palm's rear edge, then points
# down and forward, clear of the fist as a camera in front and above sees it (level, the
# fist hides it).
GESTURE_TILT = {domain.THUMBS_UP: 0.0, domain.THUMBS_DOWN: 0.7}
# The Panda's signal: its gripper turned about its own axis (panda_joint7 alone, the TCP on
# the axis stays put) and back: one way for SpeedUp, the other for SlowDown.
SIGNAL_TWIST = {domain.SPEED_UP: 0.5, domain.SLOW_DOWN: -0.5}
# The fist: four fingers folded flat under the palm, the thumb straight out of it (hand.py's curls).
FIST_CURLS = (2.8, 2.8, 2.8, 2.8, 1.45)


@dataclass(frozen=True)
class TypedSortingCellConfig(SortingCellConfig):
    """The sorting cell's settings and the typed cell's own (module docstring)."""

    fatigued_slowdown: float = knob(1.6, "a fatigued human's motions take this many times as long",
                                    Range(1.0, 5.0))
    gesture_hold_s: float = knob(1.2, "how long the human holds a thumbs gesture", Range(0.2, 5.0), unit="s")
    gesture_move_s: float = knob(0.8, "how long the human's hand takes to the gesture pose and back (each way)",
                                 Range(0.1, 5.0), unit="s")
    rest_step_s: float = knob(1.0, "how long each of a fatigued human's rest steps (Noop) lasts", Range(0.1, 10.0),
                              unit="s")
    signal_hold_s: float = knob(0.8, "how long the Panda holds still while it signals its new mode (SpeedUp / "
                                     "SlowDown)", Range(0.1, 5.0), unit="s")


def typed_records(config: TypedSortingCellConfig) -> dict[str, dict[str, str]]:
    """The MCAP metadata record of a typed recording: the domain, its type names and its
    gestures, and where the human shows them (what a real rig's protocol would say)."""
    return {TYPED_RECORD: {
        "domain": domain.NAME,
        "types": json.dumps({agent: list(names) for agent, names in domain.TYPES.items()}),
        "signals": json.dumps({agent: [domain.ACTIONS[a] for a in acts] for agent, acts in domain.SIGNALS.items()}),
        "gesture_region": json.dumps({"frame": "world", "centre": list(GESTURE_PALM), "radius_m": GESTURE_RADIUS_M}),
        "gesture_camera_faces": "human",
    }}


class TypedSortingCell(SortingCell):
    """`SortingCell` with types, gestures and the robot's modes (module docstring)."""

    def __init__(self, config: TypedSortingCellConfig | None = None, seed: int = 0, **kw):
        config = config or TypedSortingCellConfig()
        super().__init__(config, seed=seed, **kw)
        # Its own stream, spawned apart from the untyped cell's eight (which stay as they are).
        self._rng_type = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(9)[8])
        self.types = [0, 0]             # robot mode, human fatigue (the domain's type indices)
        self.indication = [1, 1]
        self.typed_action = [int(Action.Noop), int(Action.Noop)]   # of the step under way
        self.decision_typed = [(0, 1), (0, 1)]                     # (type, indication) at its decision
        self._pred = domain.ROBOT_FILTER.reset(1)                  # the robot's belief over the human
        self._gesture_shown = False
        self._timing = {"robot": dict(self.robot.timing), "human": dict(self.human.timing)}

    # -- beliefs and types
    def belief_fatigued(self) -> float:
        return float(domain.ROBOT_FILTER.type_belief(self._pred)[0, 1])

    def _interaction(self) -> int:
        # Rule 5: a resting human's hand is away from the belt.
        return int(super()._interaction() and self.types[HUMAN] == 0)

    def _end_human_step(self) -> None:
        """The domain's rules 3 for the human's step that has just ended, and the robot's
        belief update with the action it saw."""
        a = self.typed_action[HUMAN]
        t, ind = self.types[HUMAN], self.indication[HUMAN]
        if (a == domain.THUMBS_UP and t == 0) or (a == domain.THUMBS_DOWN and t == 1):
            ind = 1
        u = self._rng_type.random()
        if (t == 0 and a in domain.WORK_ACTIONS and u < domain.FATIGUE_HAZARD) or (t == 1 and u < domain.RECOVERY):
            t, ind = 1 - t, 0
        self.types[HUMAN], self.indication[HUMAN] = t, ind
        self._pred = domain.ROBOT_FILTER.update(self._pred, np.array([a]))

    def _end_robot_step(self) -> None:
        a = self.typed_action[ROBOT]
        if a == domain.SPEED_UP:
            self.types[ROBOT] = 1
        elif a == domain.SLOW_DOWN:
            self.types[ROBOT] = 0

    def _set_speeds(self) -> None:
        fast = domain.COLLABORATIVE_COMPLETION if self.types[ROBOT] == 1 else 1.0
        slow = self.config.fatigued_slowdown if self.types[HUMAN] == 1 else 1.0
        self.robot.timing = {k: v * fast for k, v in self._timing["robot"].items()}
        self.human.timing = {k: v * slow for k, v in self._timing["human"].items()}

    # -- decisions
    def _decision(self, sorter: Sorter, state: LocalState) -> int:
        i = ROBOT if sorter is self.robot else HUMAN
        if sorter.primitive is not None:  # a step has ended (the first decision ends none)
            (self._end_robot_step if i == ROBOT else self._end_human_step)()
        self._set_speeds()
        robot_state, human_state = self.local_states()
        bases = [robot_state.index, human_state.index]
        bases[i] = state.index
        joint = domain.encode(np.array([bases]), np.array([self.types]), np.array([self.indication]))
        typed = int(domain.expert_actions(joint, np.array([self.belief_fatigued()]))[0, i])
        if i == ROBOT and hasattr(self.robot_policy, "typed_action"):
            # A learned typed robot (`hrcdata.irl.typed_closed_loop`) picks from its typed
            # state and the belief the scripted robot acts on; the human's signals are not
            # its own: invalid, run as Noop.
            typed = int(self.robot_policy.typed_action(int(joint[0, ROBOT]), self.belief_fatigued()))
            if typed in domain.SIGNALS[self.human.name]:
                self.robot.invalid_actions += 1
                typed = int(Action.Noop)
        self.decision_typed[i] = (self.types[i], self.indication[i])
        if typed >= domain.N_TASK_ACTIONS or (i == HUMAN and self.types[HUMAN] == 1):
            self.typed_action[i] = typed       # a signal, or the fatigued human's rest (Noop)
            return int(Action.Noop)
        action = super()._decision(sorter, state)
        self.typed_action[i] = int(action)
        return action

    def _make_primitive(self, s: Sorter, action: int) -> Primitive:
        i = ROBOT if s is self.robot else HUMAN
        typed = self.typed_action[i]
        if typed in GESTURE_TWIST:
            return self._gesture_primitive(s, typed)
        hold = {domain.SPEED_UP: self.config.signal_hold_s, domain.SLOW_DOWN: self.config.signal_hold_s}.get(typed)
        if i == HUMAN and self.types[HUMAN] == 1 and typed == Action.Noop:
            hold = self.config.rest_step_s
        if hold is None:
            return super()._make_primitive(s, action)
        s.decisions += 1
        n, here = self._hold_ticks(s, hold), s.pose.copy()
        if typed not in SIGNAL_TWIST:  # a rest: the hand holds where it is
            return Primitive(int(Action.Noop), [Segment(n, here)], s.decisions)
        # A signal: a still tick, the gripper turned about its axis and back (the TCP where it
        # is), a still tick: apart from the motions before and after it in the joint speeds.
        turned = here + np.array([0.0, 0.0, 0.0, SIGNAL_TWIST[typed], 0.0, 0.0])
        turn = max(1, (n - 2) // 2)
        return Primitive(int(Action.Noop), [Segment(1, here), Segment(turn, turned), Segment(turn, here),
                                            Segment(max(1, n - 2 - 2 * turn), here)], s.decisions)

    def _hold_ticks(self, s: Sorter, seconds: float) -> int:
        j = self.config.timing_jitter
        factor = s.rng.uniform(1.0 - j, 1.0 + j) if j > 0 else 1.0
        return max(1, int(round(seconds * factor * self.config.fps)))

    def _gesture_primitive(self, s: Sorter, gesture: int) -> Primitive:
        """Raise the gloved hand to the gesture pose, fist and thumb out, rolled thumb up
        or down; hold; go back to where it was (module docstring)."""
        slow = self.config.fatigued_slowdown if self.types[HUMAN] == 1 else 1.0
        hand = s.body.hand
        here, before = s.pose.copy(), hand.target.copy()
        pose = np.array([*GESTURE_PALM, GESTURE_TWIST[gesture], GESTURE_TILT[gesture], 0.0])

        def ticks(seconds):
            return self._hold_ticks(s, seconds * slow)

        def shown(value):
            def apply():
                self._gesture_shown = value
                if not value:
                    hand.target = before.copy()  # the hand opens (or keeps its grasp) on the way back
            return apply

        s.decisions += 1
        fist = np.asarray(FIST_CURLS, float)
        # The fingers curl while the hand rises; fingers round a held onion stay, the thumb comes out.
        hand.target = np.r_[before[:4], fist[4]] if s.held else fist
        segs = [Segment(ticks(self.config.gesture_move_s), pose),
                Segment(ticks(self.config.gesture_hold_s), pose, on_tick=shown(True), on_end=shown(False)),
                Segment(ticks(self.config.gesture_move_s), here)]
        return Primitive(int(Action.Noop), segs, s.decisions)

    # -- ground truth
    def _task_truth(self) -> dict:
        truth = super()._task_truth()
        for i, sorter in ((ROBOT, self.robot), (HUMAN, self.human)):
            agent = truth["agents"][sorter.name]
            under_way = sorter.primitive is not None and not sorter.primitive.done
            typed = self.typed_action[i] if sorter.primitive is not None else int(Action.Noop)
            d_type, d_ind = self.decision_typed[i]
            agent.update({
                "type": domain.TYPES[sorter.name][self.types[i]], "type_index": self.types[i],
                "indication": self.indication[i],
                "typed_action": domain.ACTIONS[typed], "typed_action_index": typed,
                "typed_state_index": int(domain.encode(agent["state_index"], d_type, d_ind)),
                "gesture": domain.ACTIONS[typed] if typed >= domain.N_TASK_ACTIONS else "none",
                "gesture_shown": bool(i == HUMAN and under_way and self._gesture_shown),
            })
        truth["agents"]["robot"]["belief_fatigued"] = self.belief_fatigued()
        return truth
