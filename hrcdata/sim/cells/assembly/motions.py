"""The assembly cell's motions: each of the task's eight actions played by the Panda or
the human proxy as timed hand segments (`hrcdata.sim.primitives`), with what the action
does to the parts and screws.

An action's motion is built when it is decided, from the effect the task's rules give it
(`Effect`, worked out by the driver from `hrcdata.tasks.assembly.team_step` before the
step is played), so what the bodies do is what the task says happens:
- pick: to above the part, down, close the gripper (or the glove) on it, lift; the part
  is carried from then on (`HandState.carrying`, it keeps its pose in the hand);
- place: to above the part's goal on the base, down while the part is eased onto its
  goal pose, release, up (the part "placed");
- hold (HoldInPlace): the hand closes on the placed part and stays; a later action
  other than holding the same part first lets go and lifts;
- screw (ScrewIn that drives a screw): a screw from the tray, carried to the part's next
  screw site (`config.SCREW_SITES`), turned onto its axis at the entry and driven in;
  both in, the part is "screwed"; a ScrewIn that drives nothing reaches for the part;
- call (CallAgent): the robot goes to above the part to be screwed and waits (the lamp
  is the driver's); the human's CallAgent calls nobody: it raises its hand;
- put back (ResetTask with a part in hand): the part goes back to its start pose in the
  stock area ("in_stock"); without one, the hand goes to rest;
- choose (ChooseTask): the hand goes over the stock area and back, a look;
- rest (NoOp, or an action that does nothing in its state): the hand to its rest pose.

Pose vectors are [x, y, z, twist, tilt, lean] (`hrcdata.sim.agents`; the Panda ignores
the lean). Every duration is a share of the agent's step (`config.robot_step_s`,
`human_step_s`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.geometry import invert_transform, transform_from_pose
from hrcdata.sim.cells.assembly.config import (GOAL_POSES, ROBOT_HOME, ROBOT_SURVEY, SCREW_HEAD_HALF_M, SCREW_LENGTH_M,
                                               SCREW_SITES)
from hrcdata.sim.primitives import Primitive, Segment, smoothstep

LIFT_M = 0.12           # above a grasp or a goal before going down
HUMAN_PALM_ABOVE = 0.018  # the glove's palm centre above the top it closes on


@dataclass(frozen=True)
class Effect:
    """What one agent's action does (module docstring): kind and its object."""

    kind: str                 # pick | place | hold | screw | reach | call | wave | put_back | choose | rest
    part: str | None = None
    site: int = 0             # screw: which of the part's two sites


@dataclass
class HandState:
    """One agent's hand as the motions drive it."""

    name: str
    body: object
    pose: np.ndarray
    carrying: tuple | None = None        # ("part", name, T_hand_obj) or ("screw", index, T_hand_obj)
    holding: str | None = None           # the placed part it holds in place
    primitive: Primitive | None = None
    blends: list = field(default_factory=list)

    def move_to(self, pose: np.ndarray) -> None:
        self.pose = np.asarray(pose, float).copy()
        self.body.set_pose(self.pose)


def split_ticks(n: int, shares) -> list[int]:
    """n ticks shared out in proportion to `shares`, at least one each."""
    shares = np.asarray(shares, float)
    n = max(int(n), len(shares))
    ticks = np.maximum(1, np.floor(shares / shares.sum() * n)).astype(int)
    ticks[int(np.argmax(shares))] += n - int(ticks.sum())
    return [int(t) for t in ticks]


def _interp_T(T0: np.ndarray, T1: np.ndarray, w: float) -> np.ndarray:
    R = Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]]))
    delta = (R[0].inv() * R[1]).as_rotvec()
    out = np.eye(4)
    out[:3, :3] = (R[0] * Rotation.from_rotvec(delta * w)).as_matrix()
    out[:3, 3] = T0[:3, 3] + (T1[:3, 3] - T0[:3, 3]) * w
    return out


def screw_pose(part_T: np.ndarray, part: str, site: int, driven: float) -> np.ndarray:
    """World pose (4x4, the screw's frame at its middle, +z towards its head) of a
    screw at `site` of `part`, `driven` 0 (its tip at the face) .. 1 (its head on it)."""
    entry, axis = (np.asarray(v, float) for v in SCREW_SITES[part][site])
    head_out = -axis
    centre_in = entry + (SCREW_HEAD_HALF_M - SCREW_LENGTH_M / 2) * head_out
    centre_out = entry + (SCREW_LENGTH_M / 2) * head_out
    centre = centre_out + (centre_in - centre_out) * driven
    z = head_out
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = centre
    return part_T @ T


class AssemblyMotions:
    """Builds and plays the agents' motions in `cell` (an `AssemblyCell`)."""

    def __init__(self, cell):
        self.cell = cell
        self.hands = {"robot": HandState("robot", cell.robot, self.rest_pose("robot")),
                      "human": HandState("human", cell.human, self.rest_pose("human"))}

    # -- poses
    def rest_pose(self, agent: str) -> np.ndarray:
        if agent == "robot":
            return np.array([*ROBOT_HOME, 0.0, 0.0, 0.0])
        return np.array([*self.cell.human.home_guess(), 0.0, 0.0, 0.0])

    def _pose(self, agent: str, position, twist: float = 0.0, tilt: float = 0.0) -> np.ndarray:
        position = np.asarray(position, float)
        lean = self.cell.human.lean_to_reach(position) if agent == "human" else 0.0
        return np.array([*position, twist, tilt, lean])

    def _robot_twist(self, axis_world) -> float:
        """The twist that closes the Panda's fingers along `axis_world` (the nearer of the two)."""
        robot = self.cell.robot
        a0, a1 = robot.closing_axis(0.0), robot.closing_axis(0.5)
        yaw0 = np.arctan2(a0[1], a0[0])
        sign = np.sign(np.sin(np.arctan2(a1[1], a1[0]) - yaw0)) or 1.0
        delta = (np.arctan2(axis_world[1], axis_world[0]) - yaw0) * sign
        return float((delta + np.pi / 2) % np.pi - np.pi / 2)

    def grasp_point(self, agent: str, part: str, T: np.ndarray | None = None) -> np.ndarray:
        """Where the hand goes to take (or hold) `part` at pose T (default: where it is)."""
        spec = self.cell.parts[part].spec
        T = self.cell.parts[part].T_world if T is None else T
        half_z = spec.half[2]
        if agent == "robot":  # the fingertips a little below the top, the pads on the part's sides
            return T[:3, 3] + T[:3, 2] * (half_z - min(0.02, 0.9 * half_z))
        return T[:3, 3] + T[:3, 2] * half_z + [0.0, 0.0, HUMAN_PALM_ABOVE]

    def _grasp_pose(self, agent: str, part: str, T=None, above: float = 0.0) -> np.ndarray:
        T = self.cell.parts[part].T_world if T is None else T
        twist = self._robot_twist(T[:3, 0]) if agent == "robot" else 0.0
        return self._pose(agent, self.grasp_point(agent, part, T) + [0.0, 0.0, above], twist)

    # -- attachment and release
    def _grasp(self, hand: HandState, kind: str, key, uid: int, T_obj: np.ndarray) -> None:
        hand.body.close_on(uid)
        hand.carrying = (kind, key, invert_transform(hand.body.hand_transform()) @ T_obj)
        if kind == "part":
            self.cell.set_part_pose(key, T_obj, f"held_by_{hand.name}")
        else:
            self.cell.set_screw_pose(key, T_obj, "held_by_" + hand.name)

    def _blend(self, hand: HandState, n: int, target_T, on_end) -> Segment:
        """A segment's on_tick that eases what the hand carries from where it is onto
        target_T() over the segment's n ticks (it is no longer carried), then on_end."""
        state = {"k": 0, "T0": None, "what": None}

        def tick():
            if state["what"] is None:
                state["what"] = hand.carrying[:2]
                hand.carrying = None
                state["T0"] = self._object_T(*state["what"])
            state["k"] += 1
            T = _interp_T(state["T0"], target_T(), smoothstep(state["k"] / n))
            self._set_object(*state["what"], T)
            if state["k"] >= n:
                on_end(*state["what"])
        return tick

    def _object_T(self, kind: str, key) -> np.ndarray:
        if kind == "part":
            return self.cell.parts[key].T_world.copy()
        s = self.cell.screws[key]
        return transform_from_pose(s.position, s.orientation)

    def _set_object(self, kind: str, key, T: np.ndarray, state: str | None = None) -> None:
        if kind == "part":
            self.cell.set_part_pose(key, T, state)
        else:
            self.cell.set_screw_pose(key, T, state)

    def follow(self, hand: HandState) -> None:
        """What the hand carries moves with it (after the hand has moved this tick)."""
        if hand.carrying is not None:
            kind, key, T_hand_obj = hand.carrying
            self._set_object(kind, key, hand.body.hand_transform() @ T_hand_obj)

    # -- building an action's motion
    def build(self, agent: str, action: int, effect: Effect, n_ticks: int, decision_id: int) -> Primitive:
        hand = self.hands[agent]
        segments: list[Segment] = []
        if hand.holding is not None and not (effect.kind == "hold" and effect.part == hand.holding):
            # Let go of the part held in place and lift off it first.
            up = hand.pose.copy()
            up[2] += 0.06
            segments += [Segment(1, hand.pose.copy(), on_end=self._let_go(hand)), Segment(max(1, n_ticks // 6), up)]
            n_ticks = max(1, n_ticks - 1 - max(1, n_ticks // 6))
        segments += getattr(self, f"_{effect.kind}")(hand, effect, n_ticks)
        return Primitive(int(action), segments, decision_id)

    def _let_go(self, hand: HandState):
        def release():
            hand.holding = None
            hand.body.release()
        return release

    def _rest(self, hand, effect, n):
        return [Segment(n, self.rest_pose(hand.name))]

    def _choose(self, hand, effect, n):
        a, b = split_ticks(n, (1, 1))
        look = np.asarray(ROBOT_SURVEY if hand.name == "robot" else (-0.16, 0.20, 0.98))
        return [Segment(a, self._pose(hand.name, look)), Segment(b, self.rest_pose(hand.name))]

    def _pick(self, hand, effect, n):
        part = self.cell.parts[effect.part]
        if hand.name == "robot":
            hand.body.preshape_grasp(part.spec.half[0])
        else:
            hand.body.preshape_grasp(0.0)
        above, down = self._grasp_pose(hand.name, effect.part, above=LIFT_M), self._grasp_pose(hand.name, effect.part)
        t = split_ticks(n, (4, 2.5, 1, 2.5))
        grasp = lambda: self._grasp(hand, "part", effect.part, part.uid, part.T_world)  # noqa: E731
        return [Segment(t[0], above), Segment(t[1], down, on_end=grasp), Segment(t[2], down), Segment(t[3], above)]

    def _place_at(self, hand, effect, n, T_goal: np.ndarray, state: str, lift_first: bool = False):
        """Carry the part to T_goal, ease it on, release, lift (place and put back)."""
        name = hand.carrying[1]
        T_now = self.cell.parts[name].T_world
        # The hand's goal: where the grasp point lands with the part on its goal pose.
        grasp_in_part = invert_transform(T_now) @ np.r_[hand.body.hand_transform()[:3, 3], 1.0]
        target = (T_goal @ grasp_in_part)[:3]
        twist = hand.pose[3]
        if hand.name == "robot":  # turn the hand (and the part in it) onto the goal's yaw
            yaw_turn = np.arctan2(T_goal[1, 0], T_goal[0, 0]) - np.arctan2(T_now[1, 0], T_now[0, 0])
            twist = hand.pose[3] + self._twist_turn(yaw_turn)
        above = self._pose(hand.name, target + [0.0, 0.0, LIFT_M], twist)
        down = self._pose(hand.name, target, twist)
        t = split_ticks(n, (4.5, 3, 2.5))

        def placed(kind, name):
            self.cell.set_part_pose(name, T_goal, state)
            hand.body.release()
        ease = self._blend(hand, t[1], lambda: T_goal, placed)
        return [Segment(t[0], above), Segment(t[1], down, on_tick=ease), Segment(t[2], above)]

    def _twist_turn(self, yaw_turn: float) -> float:
        """The change of the Panda's twist that turns its hand (and what it holds) by yaw_turn."""
        robot = self.cell.robot
        a0, a1 = robot.closing_axis(0.0), robot.closing_axis(0.5)
        sign = np.sign(np.sin(np.arctan2(a1[1], a1[0]) - np.arctan2(a0[1], a0[0]))) or 1.0
        return float(((yaw_turn + np.pi) % (2 * np.pi) - np.pi) * sign)

    def _place(self, hand, effect, n):
        return self._place_at(hand, effect, n, GOAL_POSES[effect.part], "placed")

    def _put_back(self, hand, effect, n):
        if hand.carrying is None:
            return self._rest(hand, effect, n)
        name = hand.carrying[1]
        return self._place_at(hand, effect, n, self.cell.parts[name].T_start, "in_stock")

    def _hold(self, hand, effect, n):
        if hand.holding == effect.part:
            return [Segment(n, hand.pose.copy())]
        part = self.cell.parts[effect.part]
        hand.body.preshape_grasp(part.spec.half[0])
        above, down = self._grasp_pose(hand.name, effect.part, above=0.08), self._grasp_pose(hand.name, effect.part)

        def close():
            hand.body.close_on(part.uid)
            hand.holding = effect.part
        t = split_ticks(n, (4, 3, 3))
        return [Segment(t[0], above), Segment(t[1], down, on_end=close), Segment(t[2], down)]

    def _call(self, hand, effect, n):
        if hand.name == "human":
            return self._wave(hand, effect, n)
        above = self._grasp_pose("robot", effect.part, above=LIFT_M)
        a, b = split_ticks(n, (1, 1))
        return [Segment(a, above), Segment(b, above)]

    def _wave(self, hand, effect, n):
        rest = self.rest_pose(hand.name)
        up = rest + [0.0, 0.0, 0.35, 0.0, 0.0, 0.0]
        a, b = split_ticks(n, (1, 1))
        return [Segment(a, up), Segment(b, rest)]

    def _reach(self, hand, effect, n):
        a, b = split_ticks(n, (1, 1))
        return [Segment(a, self._grasp_pose(hand.name, effect.part, above=0.05)), Segment(b, self.rest_pose(hand.name))]

    def _hand_at_head(self, agent: str, T_screw: np.ndarray) -> np.ndarray:
        """The hand's pose that drives a screw at T_screw: the Panda's fingers round its
        head, tilted onto its axis; the glove's palm over it."""
        head_out = T_screw[:3, 2]
        head = T_screw[:3, 3] + head_out * SCREW_LENGTH_M / 2
        if agent == "robot":
            tilt = float(np.arctan2(-head_out[1], head_out[2]))
            return self._pose(agent, head + head_out * 0.004, 0.0, tilt)
        return self._pose(agent, head + head_out * 0.02 + [0.0, 0.0, 0.02])

    def _screw(self, hand, effect, n):
        cell = self.cell
        free = [s.index for s in cell.screws if s.state == "in_tray"]
        if not free:
            raise RuntimeError("the screw tray is empty")  # eight screws, eight sites: cannot happen
        k = free[0]
        screw = cell.screws[k]
        T_tray = transform_from_pose(screw.position, screw.orientation)
        head = screw.position + [0.0, 0.0, SCREW_LENGTH_M / 2]
        over = HUMAN_PALM_ABOVE if hand.name == "human" else 0.002
        take = self._pose(hand.name, head + [0.0, 0.0, over])
        above_tray = take + [0.0, 0.0, 0.10, 0.0, 0.0, 0.0]
        part = cell.parts[effect.part]
        T_entry = screw_pose(part.T_world, effect.part, effect.site, 0.0)
        T_in = screw_pose(part.T_world, effect.part, effect.site, 1.0)
        at_entry = self._hand_at_head(hand.name, T_entry)
        t = split_ticks(n, (1.5, 1, 2, 3, 1.5))
        hand.body.preshape_grasp(0.008)
        grasp = lambda: self._grasp(hand, "screw", k, screw.uid, T_tray)  # noqa: E731
        drive = {"k": 0}

        def driving():
            drive["k"] += 1
            w = smoothstep(drive["k"] / t[3])
            cell.set_screw_pose(k, screw_pose(part.T_world, effect.part, effect.site, w))
            if drive["k"] >= t[3]:
                cell.drive_screw(k, effect.part, effect.site, T_in)
                hand.body.release()

        def hand_on_head():
            return self._hand_at_head(hand.name, screw_pose(part.T_world, effect.part, effect.site,
                                                            smoothstep(min(drive["k"] + 1, t[3]) / t[3])))
        onto_axis = self._blend(hand, t[2], lambda: T_entry, lambda *_: None)
        return [Segment(t[0], take, on_end=grasp), Segment(t[1], above_tray), Segment(t[2], at_entry, on_tick=onto_axis),
                Segment(t[3], hand_on_head, on_tick=driving), Segment(t[4], self.rest_pose(hand.name))]

    def tick(self, agent: str) -> None:
        """One tick of the agent's motion, and what it carries with it."""
        hand = self.hands[agent]
        if hand.primitive is not None and not hand.primitive.done:
            hand.primitive.advance(hand.pose, hand.move_to)
        self.follow(hand)

    def done(self, agent: str) -> bool:
        p = self.hands[agent].primitive
        return p is None or p.done


__all__ = ["AssemblyMotions", "Effect", "HandState", "screw_pose", "split_ticks"]
