"""The assembly task's rule-based labeler: per frame each agent's local state (TaskName,
TaskStatus, Collab) and action, and the team id, from the cell's perception
(`hrcdata.perception.assembly.AssemblyFrame`: the parts' tag poses, the robot's hand
and gripper, the human's glove; not its completion tag, which this rig's cameras do not
resolve at 320x240). Nothing here reads /groundtruth.

1. Joint steps. The team decides together, and one joint step lasts one of the robot's
   decisions (the rig's `task_parameters`: `robot_step_s`, `human_step_s` when the human
   is in and slower), except the step of a call, which ends once the called human has
   walked up (its glove, come into the cell, stops moving). The frames are cut into
   steps so, from the first frame on. (The call lamp would mark that step too, but no
   camera of the simulated cell's rig has it in view.)
2. Who is in the team: the human is in while its glove is seen near the base (within
   `presence_radius_m`, in the floor plane) in at least `presence_share` of the step's
   frames; otherwise it is out (absent, not occluded). The team id is the bitmask of the
   agents present (robot bit 0, human bit 1: the task's `team_id`).
3. Each agent's action in each step, from what moved (`RuleConfig` has the thresholds):
   the robot's from its gripper and hand: the open hand ending over a placed part not yet
   screwed (where it waits for the called human; where a part lies is where the hand set
   it down) is CallAgent; the gripper closing
   with the hand lifting after it is Pick (of the part nearest the fingers when they
   close), closing on a part that stays is HoldInPlace, staying closed is HoldInPlace
   (a screwing's second screw), opening with a part in hand is Place, or ResetTask when
   the part comes to rest where it started; an open gripper whose hand goes out and comes
   back (off the straight line between where the step starts and ends) is ChooseTask,
   otherwise NoOp. The human's from the parts and its glove: a part in the stock area that
   moves (not the robot's) is its Pick, the part it carries coming to rest is Place (at
   its start: ResetTask), its glove reaching the part the robot holds is ScrewIn, an
   excursion of the glove ChooseTask, else NoOp; a step in which the glove is never seen
   is unseen (-1), and so is the last step where the recording ends before it would.
4. Local states: the task's own rules replayed on those joint actions (the vocabulary's
   `team_step`) from the task's start state, under the valid order of the subtasks whose
   replayed ChooseTask outcomes agree most with what each agent then started (a part
   picked: its placing; a call for a part: its screwing; `order_shown`). So TaskStatus and Collab follow the rules:
   Called by a call, HalfScrewed and Screwed by the screwing steps (a screw turning in is
   not visible; the hold and the screw are), Interrupted by a call while the human has a
   placing under way.
Each frame's label carries its step's index (`FrameLabel.decision`), so the step rule
(`hrcdata.labelers.steps.collapse`) keeps the labeler's steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.config import Range, check_knobs, knob
from hrcdata.errors import BadInputError
from hrcdata.labelers.assembly.task import TASK, check_task, mdp
from hrcdata.labelers.steps import ABSENT, UNKNOWN, FrameLabel


@dataclass(frozen=True)
class RuleConfig:
    presence_radius_m: float = knob(0.95, "the human is in the cell with its glove this near the base (floor plane)",
                                    Range(0.1, 5.0), unit="m")
    presence_share: float = knob(0.5, "... in this share of a step's frames", Range(0.0, 1.0))
    lift_m: float = knob(0.05, "a Pick: the hand rises this much after the gripper closes", Range(0.0, 1.0), unit="m")
    moved_m: float = knob(0.05, "a part moved: this far from where the step found it, in two frames or more",
                          Range(0.0, 1.0), unit="m")
    home_m: float = knob(0.03, "a part back where it started: this near", Range(0.0, 1.0), unit="m")
    excursion_m: float = knob(0.08, "a look (ChooseTask): the hand this far off its start-to-end line",
                              Range(0.0, 2.0), unit="m")
    screw_reach_m: float = knob(0.2, "ScrewIn: the glove this near the part the robot holds", Range(0.0, 2.0),
                                unit="m")
    call_xy_m: float = knob(0.06, "CallAgent: the open hand ends over a placed part, this near (floor plane)",
                            Range(0.0, 1.0), unit="m")
    pick_reach_m: float = knob(0.08, "the human's Pick: its glove this near a part in stock (floor plane)",
                               Range(0.0, 1.0), unit="m")
    glove_excursion_m: float = knob(0.05, "the human's look (ChooseTask): its glove this far off its line",
                                    Range(0.0, 2.0), unit="m")

    def __post_init__(self):
        check_knobs(self)


def _filled(values: list) -> list:
    """Each None replaced by the last value before it (the first known one at the start)."""
    out, last = [], next((v for v in values if v is not None), None)
    for v in values:
        last = v if v is not None else last
        out.append(last)
    return out


def _off_line(points: np.ndarray) -> float:
    """The largest distance of a path's points [n, 3] from the segment between its ends."""
    if len(points) < 3:
        return 0.0
    a, b = points[0], points[-1]
    d = b - a
    length = float(d @ d)
    w = np.clip(((points - a) @ d) / length, 0.0, 1.0) if length > 1e-12 else np.zeros(len(points))
    return float(np.max(np.linalg.norm(points - (a + w[:, None] * d), axis=1)))


def _lowest(path: np.ndarray) -> np.ndarray:
    """A place's lowest hand point: where it set the part down (in the step's later half,
    after the carry from where it was picked)."""
    late = path[len(path) // 2:]
    return late[int(np.argmin(late[:, 2]))]


@dataclass(frozen=True)
class JointStep:
    first: int
    last: int
    human_in: bool
    cut_short: bool = False   # the recording ends before the step's nominal length


class AssemblyRuleLabeler:
    """The rules (module docstring); `label(recording, scene, rig)` -> agent -> frame labels."""

    name = "rules"
    note: str | None = None   # set where it stands in for another labeler asked for (the provenance says so)

    def __init__(self, config: RuleConfig = RuleConfig()):
        self.config = config

    # -- 1, 2: joint steps and the team
    def human_near(self, scene) -> np.ndarray:
        bases = [f.parts["base"] for f in scene if "base" in f.parts]
        centre = np.median(np.array(bases), axis=0) if bases else np.zeros(3)
        return np.array([f.glove is not None and float(np.linalg.norm((f.glove - centre)[:2]))
                         <= self.config.presence_radius_m for f in scene], bool)

    def joint_steps(self, scene, rig) -> list[JointStep]:
        cfg = self.config
        stamps = np.array([f.stamp_ns for f in scene], np.int64)
        dt = float(np.median(np.diff(stamps))) / 1e9 if len(stamps) > 1 else 0.1
        params = TASK.parameters_of(rig)
        n_robot = max(1, int(round(params.robot_step_s / dt)))
        n_both = max(n_robot, int(round(params.human_step_s / dt)))
        near = self.human_near(scene)
        steps, k, n = [], 0, len(scene)
        while k < n:
            inside = near[k:k + n_robot].mean() >= cfg.presence_share
            e = min(k + (n_both if inside else n_robot), n) - 1
            if not near[k] and near[k:e + 1].any():
                # The human walking in: a called human's step ends once it has walked up.
                while e + 1 < n and not near[e] and e - k < 10 * n_robot:
                    e += 1
            first = next((near[i] for i in range(k, e + 1) if scene[i].glove is not None), False)
            last = next((near[i] for i in range(e, k - 1, -1) if scene[i].glove is not None), False)
            # In the team: at the bench from the step's start to its end (one walking in or
            # out is not), most of the step.
            steps.append(JointStep(k, e, bool(first and last and near[k:e + 1].mean() >= cfg.presence_share),
                                   cut_short=e == n - 1 and e - k + 1 < n_robot))
            k = e + 1
        return steps

    # -- 3: actions
    def actions(self, scene, steps: list[JointStep]) -> list[tuple[int, int, str | None, str | None]]:
        """Per joint step: (robot's action, human's action (-1 unseen or out), the part the
        robot's action is on, the part the human's is on)."""
        cfg, A = self.config, mdp.Action
        parts = [p for p in TASK.vocabulary.PARTS if p != "base"]
        seen = {p: [f.parts.get(p) for f in scene] for p in parts}
        where = {p: _filled(v) for p, v in seen.items()}
        home = {}
        for p in parts:
            known = [v for v in seen[p][:max(5, len(scene) // 20)] if v is not None]
            home[p] = np.median(np.array(known), axis=0) if known else None
        hand = _filled([f.robot_hand for f in scene])
        grip = _filled([f.gripping for f in scene])
        robot_carries = human_carries = robot_holds = None

        def settled(p, b):
            """Where part p lies once put down at frame b: as the next frames see it (None: unseen)."""
            after = [v for v in seen[p][max(0, b - 1):b + 9] if v is not None]
            return np.median(np.array(after), axis=0) if after else None
        placed: set[str] = set()
        rest_at: dict[str, np.ndarray] = {}   # where each placed part lies
        screwed: set[str] = set()
        holds = 0
        out = []
        for step in steps:
            a, b = step.first, step.last
            path = np.array([h for h in hand[a:b + 1] if h is not None]).reshape(-1, 3)
            g0, g1 = grip[a], grip[b]
            a_r, part_r = int(A.NoOp), None
            end = hand[b]
            called = [p for p in parts if p in rest_at and p not in screwed and end is not None and
                      np.linalg.norm((rest_at[p] - end)[:2]) < cfg.call_xy_m]
            if robot_carries is None and g1 is not True and called:
                a_r, part_r = int(A.CallAgent), called[0]
                robot_holds = None
            elif robot_carries is not None:
                part_r = robot_carries
                if g1 is False or g1 is None:
                    final = settled(part_r, b)
                    back = home[part_r] is not None and final is not None and \
                        np.linalg.norm(final - home[part_r]) < cfg.home_m
                    a_r = int(A.ResetTask if back else A.Place)
                    if not back:
                        placed.add(part_r)
                        # Where it lies: where the fingers let it go, the place's lowest point (a
                        # placed part's own tags are partly hidden on the base, its pose least sure there).
                        rest_at[part_r] = _lowest(path) if len(path) else final
                    robot_carries = None
                else:
                    a_r = int(A.Place)
                    placed.add(part_r)
                    rest_at[part_r] = _lowest(path) if len(path) else where[part_r][b]
                    robot_carries = None
            elif g1 is True and g0 is not True:
                closed = next((k for k in range(a, b + 1) if grip[k] is True), b)
                lifted = len(path) and hand[b] is not None and hand[closed] is not None and \
                    hand[b][2] - min(h[2] for h in hand[closed:b + 1] if h is not None) > cfg.lift_m
                at = hand[closed]
                near = [p for p in parts if where[p][closed] is not None and at is not None]
                nearest = min(near, key=lambda p: np.linalg.norm(where[p][closed] - at)) if near else None
                if lifted and nearest is not None and nearest not in placed:
                    a_r, part_r, robot_carries = int(A.Pick), nearest, nearest
                else:
                    a_r, part_r, robot_holds = int(A.HoldInPlace), nearest, nearest
                    holds = 0
            elif g0 is True and g1 is True:
                a_r, part_r = int(A.HoldInPlace), robot_holds
            else:
                if robot_holds is not None and holds >= 2:
                    screwed.add(robot_holds)
                robot_holds = None
                a_r = int(A.ChooseTask if _off_line(path) > cfg.excursion_m else A.NoOp)
            a_h, part_h = UNKNOWN, None
            gloves = [(k, scene[k].glove) for k in range(a, b + 1) if scene[k].glove is not None]
            if step.human_in and gloves:
                stock = [p for p in parts if p != part_r and p != robot_carries and p not in placed and
                         home[p] is not None]
                # A part in stock the glove reaches that then moves or goes out of sight (in the hand).
                reached = [p for p in stock if min(np.linalg.norm((g - where[p][k])[:2]) for k, g in gloves)
                           < cfg.pick_reach_m]
                tail = range(max(a, b - max(1, (b - a) // 4)), b + 1)
                moved = [p for p in reached if sum(v is not None and np.linalg.norm(v - home[p]) > cfg.moved_m
                                                   for v in seen[p][a:b + 1]) >= 2 or
                         all(seen[p][k] is None for k in tail)]
                if human_carries is not None:
                    final = settled(human_carries, b)
                    back = final is not None and home[human_carries] is not None and \
                        np.linalg.norm(final - home[human_carries]) < cfg.home_m
                    a_h, part_h = int(A.ResetTask if back else A.Place), human_carries
                    if not back:
                        placed.add(human_carries)
                        rest_at[human_carries] = final if final is not None else gloves[-1][1]
                    human_carries = None
                elif moved:
                    a_h, part_h = int(A.Pick), moved[0]
                    human_carries = moved[0]
                else:
                    target = robot_holds if a_r == A.HoldInPlace else None
                    reach = min((np.linalg.norm(g - where[target][k]) for k, g in gloves
                                 if target is not None and where[target][k] is not None), default=np.inf)
                    glove_path = np.array([g for _, g in gloves])
                    if reach < cfg.screw_reach_m:
                        a_h, part_h = int(A.ScrewIn), target
                    else:
                        a_h = int(A.ChooseTask if _off_line(glove_path) > cfg.glove_excursion_m else A.NoOp)
            holds += int(a_r == A.HoldInPlace)
            out.append((a_r, a_h, part_r, part_h))
        return out

    # -- 4: states by the task's rules
    @staticmethod
    def order_shown(acts) -> tuple[int, ...]:
        """The subtasks' order the steps show: of the task's valid orders, the one under
        which the replayed ChooseTask outcomes agree with what each agent then started
        most often (a part picked: its placing; a call for a part: its screwing), ties
        going to the one that lists the subtasks in the order they were first started.
        (The first-started order alone is not it: a placing the human chose first because
        the other was not yet free can come after it in the episode's order.)"""
        A, part_of = mdp.Action, TASK.vocabulary.SUBTASK_PART
        started: list[int] = []
        for a_r, a_h, part_r, part_h in acts:
            for action, part in ((a_r, part_r), (a_h, part_h)):
                if part is None or action not in (A.Pick, A.CallAgent):
                    continue
                span = range(4) if action == A.Pick else range(4, mdp.N_SUBTASKS)
                k = next(k for k in span if part_of[k] == part)
                if k not in started:
                    started.append(k)

        def agreed(order) -> int:
            n = 0
            while n < min(len(order), len(started)) and order[n] == started[n]:
                n += 1
            return n

        def consistent(order) -> int:
            state, hits = mdp.start_state(order=order), 0
            for a_r, a_h, part_r, part_h in acts:
                if a_r < 0:
                    break
                for agent, action, part in ((mdp.ROBOT, a_r, part_r), (mdp.HUMAN, a_h, part_h)):
                    local = state.local(agent)
                    if local is not None and part is not None and action in (A.Pick, A.CallAgent):
                        hits += int(local.subtask >= 0 and part_of[local.subtask] == part)
                state = mdp.team_step(state, (a_r, a_h if a_h >= 0 else int(A.NoOp))).state
            return hits
        return max(mdp.valid_orders(), key=lambda order: (consistent(order), agreed(order)))

    def label(self, recording, scene, rig, frames=None) -> dict[str, list[FrameLabel]]:
        check_task(rig.task)
        if not scene:
            raise BadInputError(f"{recording.path}: no frames to label")
        steps = self.joint_steps(scene, rig)
        acts = self.actions(scene, steps)
        state = mdp.start_state(order=self.order_shown(acts))
        labels: dict[str, list[FrameLabel]] = {"robot": [], "human": []}
        for j, (step, (a_r, a_h, _, _)) in enumerate(zip(steps, acts)):
            team = mdp.team_id(step.human_in)
            if step.cut_short:  # the recording ends before the step does: its actions cannot be judged
                a_r = a_h = UNKNOWN
            robot_state = state.robot.index
            human_state = state.human.index if state.human is not None else UNKNOWN
            for k in range(step.first, step.last + 1):
                stamp = scene[k].stamp_ns
                robot_seen = a_r >= 0
                labels["robot"].append(FrameLabel(stamp, robot_state if robot_seen else UNKNOWN, a_r,
                                                  1.0 if robot_seen else 0.0, j, team))
                if step.human_in:
                    seen = a_h >= 0 and human_state >= 0
                    labels["human"].append(FrameLabel(stamp, human_state if seen else UNKNOWN, a_h if seen else UNKNOWN,
                                                      1.0 if seen else 0.0, j, team))
                else:
                    labels["human"].append(FrameLabel(stamp, ABSENT, ABSENT, 1.0, j, team))
            if a_r < 0:
                break
            state = mdp.team_step(state, (a_r, a_h if a_h >= 0 else int(mdp.Action.NoOp))).state
        return labels
