"""The six sorting actions as motion primitives, and the events they end in.

`SortingActions` is the part of `SortingCell` that turns an abstract action of a
sorter into hand segments (`hrcdata.sim.primitives`) and carries out what the action
does to the world: Detect picks the onion to work on and reads its blemish from the
agent's eye, Pick grasps it (the Panda turns its fingers across the onion's narrowest
width, opens them just wider and closes them until they touch; the human's fingers
close around it), Inspect turns it in front of the agent's face and gives a verdict,
the two placements release it on the belt (at a free spot, found when the action
starts and carried along with the belt) or into the bin (at the spot where it lands
lowest, falling straight down onto the floor or the onions already there).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from hrcdata.geometry import quat_to_matrix
from hrcdata.sim.cells.sorting.config import reach_seconds
from hrcdata.sim.cells.sorting.room import BIN_WALL
from hrcdata.sim.cells.sorting.sorter import BELT_CLEARANCE, OnionBody, Sorter, placed_onions
from hrcdata.sim.placement import spiral_offsets
from hrcdata.sim.primitives import Primitive, Segment
from hrcdata.tasks.sorting import protocol
from hrcdata.tasks.sorting.mdp import Action, Eef, Prediction
from hrcdata.tasks.sorting.regions import BELT_TOP, in_reach

TWISTS = np.radians(np.arange(-90.0, 90.1, 5.0))  # gripper turns tried for the narrowest grasp
BIN_SPOTS = 3  # per side of the grid of drop spots tried in a bin


class SortingActions:
    """Mixin of SortingCell: needs `config`, `onions`, `robot`, `human`, `pb`, `placer`,
    `time_s`, `_inspect_rng` and `_apply_onion`."""

    def _make_primitive(self, s: Sorter, action: int) -> Primitive:
        cfg = self.config
        fps, j = cfg.fps, cfg.timing_jitter
        lay, mot = s.regions, s.motion
        s.decisions += 1
        T = lambda key: s.ticks(key, fps, j)  # noqa: E731
        here = s.pose.copy()
        segs: list[Segment] = []
        home = np.array([*lay.home, 0.0, 0.0, 0.0])
        low = s.eef_region in (Eef.OnConveyor, Eef.InBin)

        if action == Action.Noop:
            segs.append(Segment(T("noop"), here))
        elif action == Action.Detect:
            if low:
                segs.append(Segment(T("lift"), here + [0, 0, 0.15, 0, 0, 0]))
            segs.append(Segment(T("home"), home))
            segs.append(Segment(T("look"), home, on_end=lambda: self._finish_detect(s)))
        elif action == Action.Pick:
            onion = s.focus
            twist = self._grasp_twist(s, onion)

            def lead():
                # Where the hand grasps: the robot's TCP at the onion's centre; the human's
                # palm on top of it. Re-evaluated every tick, so the hand follows the belt.
                above = onion.extent_above_centre() + mot.hand_above_onion if mot.hand_above_onion > 0 else 0.0
                return onion.position + [0.0, 0.0, above]

            segs.append(Segment(T("above"), lambda: np.array([*(lead() + [0, 0, 0.15]), twist, 0, mot.reach_lean])))
            segs.append(Segment(T("down"), lambda: np.array([*lead(), twist, 0, mot.reach_lean]),
                                hold_while=self._belt_gate(s), on_end=lambda: s.body.close_on(onion.uid)))
            segs.append(Segment(T("grasp"), lambda: np.array([*(lead() + s.body.grasp_offset), twist, 0, mot.reach_lean]),
                                on_end=lambda: self._grasp(s)))
            segs.append(Segment(T("up"), lambda: np.array([*(s.pose[:3] * [1, 1, 0] + [0, 0, BELT_TOP + 0.25]), twist, 0,
                                                             mot.reach_lean / 2])))
            segs.append(Segment(T("home"), home))
        elif action == Action.Inspect:
            front = np.array([*lay.in_front, 0.0, 0.0, 0.0])
            segs.append(Segment(T("to_front"), front))
            n_rot = T("rotate")
            sign = float(self._inspect_rng.choice([-1.0, 1.0]))
            segs.append(Segment(max(1, n_rot // 2), front + [0, 0, 0, sign * 2.0, 0.7, 0]))
            segs.append(Segment(max(1, n_rot - n_rot // 2), front, on_end=lambda: self._finish_inspect(s)))
        elif action == Action.PlaceOnConveyor:
            x = float(np.clip(s.pose[0], lay.pick_x[0] + 0.08, lay.pick_x[1] - 0.08))
            spot = self._belt_spot(s, x, lay.place_y)
            t0, v = self.time_s, cfg.belt_speed_m_s

            def place_xy():  # the spot rides on the belt
                return spot[0] + v * (self.time_s - t0), spot[1]

            def place_height():
                return BELT_TOP + self._held_centre_to_bottom(s) + 0.003 + self._hand_above_held(s)

            segs.append(Segment(T("place_above"),
                                lambda: np.array([*place_xy(), place_height() + 0.15, 0, 0, mot.reach_lean])))
            segs.append(Segment(T("place_down"),
                                lambda: np.array([*place_xy(), place_height(), 0, 0, mot.reach_lean]),
                                on_tick=self._release_on_entering(s, Eef.OnConveyor, "belt"),
                                hold_while=self._belt_gate(s)))
            segs.append(Segment(T("release"), lambda: s.pose.copy(), on_end=lambda: self._release(s, "belt")))
        elif action == Action.PlaceInBin:
            bx, by = self._bin_spot(s)
            drop = lay.bin_top + lay.bin_region_height - 0.04
            segs.append(Segment(T("place_above"), np.array([bx, by, drop + 0.2, 0, 0, mot.bin_lean])))
            segs.append(Segment(T("place_down"), np.array([bx, by, drop, 0, 0, mot.bin_lean]),
                                on_tick=self._release_on_entering(s, Eef.InBin, "bin")))
            segs.append(Segment(T("release"), lambda: s.pose.copy(), on_end=lambda: self._release(s, "bin")))
        else:
            raise ValueError(f"unknown action {action}")
        return Primitive(int(action), segs, s.decisions)

    def _release_on_entering(self, s: Sorter, region: int, where: str) -> Callable[[], None]:
        """Release the held onion as soon as the hand enters `region`."""
        def check():
            if s.held and s.eef_region == region:
                self._release(s, where)
        return check

    def _belt_gate(self, s: Sorter) -> Callable[[], bool] | None:
        """The human's hand waits above the belt while the robot's hand is down on it
        (`protocol`: the robot yields to the human except mid-grasp; the wait is capped
        at HUMAN_GATE_MAX_S)."""
        if s is not self.human:
            return None
        waited = [0]
        limit = int(round(protocol.HUMAN_GATE_MAX_S * self.config.fps))

        def robot_at_belt() -> bool:
            waited[0] += 1
            return waited[0] <= limit and self.robot.hand_over_belt()

        return robot_at_belt

    # -- events
    def _finish_detect(self, s: Sorter):
        senses = self.robot_senses if s is self.robot else None
        if senses is not None:
            onion, prediction = senses.choose_onion(self, s)
        else:
            onion = self._choose_onion(s)
            prediction = None if onion is None else int(
                Prediction.Bad if self._blemish_visible(onion, s.regions.eye) else Prediction.Good)
        if onion is None:
            # Nothing reachable yet: keep looking (the action stays Detect).
            s.primitive.append(Segment(s.ticks("wait", self.config.fps, 0.0), s.pose.copy(),
                                       on_end=lambda: self._finish_detect(s)))
            return
        s.focus = onion
        s.prediction = int(prediction)

    def reachable(self, s: Sorter, position) -> bool:
        """An onion on the belt at `position` is one `s` may choose: in its half of the belt,
        and inside its reach window from when its hand gets there until it could have
        waited out an interaction."""
        return in_reach(position, s.regions, self.config.belt_speed_m_s, reach_seconds(s.timing, self.config.timing_jitter))

    def choosable(self, s: Sorter, onion: OnionBody) -> bool:
        """`onion` lies on the belt, is not the other sorter's focus (the cell gives one
        onion to one hand) and is `reachable` by `s`."""
        other = self.human if s is self.robot else self.robot
        return onion.present and onion.status == "on_belt" and onion is not other.focus and self.reachable(
            s, onion.position)

    def _choose_onion(self, s: Sorter) -> OnionBody | None:
        """The most downstream onion `s` may choose (the simulator's truth), or None."""
        best = None
        for o in self.onions:
            if self.choosable(s, o) and (best is None or o.position[0] > best.position[0]):
                best = o
        return best

    def _blemish_visible(self, onion: OnionBody, eye) -> bool:
        if not onion.shape.blemished:
            return False
        d = quat_to_matrix(onion.orientation) @ np.asarray(onion.shape.blemish_direction)
        to_eye = np.asarray(eye) - onion.position
        return float(d @ (to_eye / np.linalg.norm(to_eye))) > 0.3

    def _finish_inspect(self, s: Sorter):
        if s is self.robot and self.robot_senses is not None:
            s.prediction = int(self.robot_senses.inspect_verdict(self, s))
            return
        truth = s.focus.shape.blemished
        if self.config.inspection_error_rate > 0 and self._inspect_rng.random() < self.config.inspection_error_rate:
            truth = not truth
        s.prediction = int(Prediction.Bad if truth else Prediction.Good)

    # -- grasping and placing
    def _grasp_twist(self, s: Sorter, onion: OnionBody) -> float:
        """The robot's gripper turn across the onion's narrowest horizontal width where
        the fingers reach (the least turn within 3 mm of the narrowest); its fingers
        open to clear that width. The human's hand does not turn."""
        arm = s.body
        if s is not self.robot:
            arm.preshape_grasp(0.0)
            return 0.0
        points = onion.shape.vertices @ quat_to_matrix(onion.orientation).T
        # The fingers reach from 12 mm below the TCP to 47 mm above it.
        band = points[(points[:, 2] > -0.012) & (points[:, 2] < 0.047)]
        half = np.array([np.abs(band @ arm.closing_axis(t)).max() for t in TWISTS])
        ok = np.nonzero(half <= half.min() + 0.003)[0]
        best = ok[np.argmin(np.abs(TWISTS[ok]))]
        arm.preshape_grasp(float(half[best]))
        return float(TWISTS[best])

    def _grasp(self, s: Sorter):
        onion = s.focus
        if onion is None:  # the belt carried it under the exit hood while the hand followed: closes on nothing
            return
        s.held = True
        onion.status = f"held_by_{s.name}"
        inv_position, inv_orientation = self.pb.invertTransform(*s.body.hand_pose())
        s.hand_to_onion = self.pb.multiplyTransforms(inv_position, inv_orientation, onion.position.tolist(),
                                                     onion.orientation.tolist())

    def _held_centre_to_bottom(self, s: Sorter) -> float:
        return s.focus.rest_height() if s.focus is not None else 0.04

    def _hand_above_held(self, s: Sorter) -> float:
        if s.focus is None or not s.held:
            return 0.0
        return float(s.body.hand_transform()[2, 3] - s.focus.position[2])

    def _belt_spot(self, s: Sorter, x: float, y: float) -> np.ndarray:
        """A spot near (x, y) where the held onion, laid down now, keeps clear of the
        onions on the belt (all ride the belt together, so it stays clear)."""
        onion = s.focus
        if onion is None:
            return np.array([x, y])
        lay = s.regions
        z = BELT_TOP + onion.rest_height()
        candidates = [((x + dx, y + dy, z), onion.orientation) for dx, dy in spiral_offsets(0.03, 4)
                      if lay.pick_x[0] <= x + dx <= lay.pick_x[1] and abs(y + dy) <= 0.13 and (y + dy) * y > 0]
        found = self.placer.free_spot(onion, candidates, placed_onions(self.onions), BELT_CLEARANCE)
        return found[0][:2] if found is not None else np.array([x, y])

    def _bin_onions(self, s: Sorter) -> list[OnionBody]:
        return [o for o in self.onions if o.present and o.status == f"in_{s.name}_bin"]

    def _bin_spot(self, s: Sorter) -> tuple[float, float]:
        """Where in the bin the held onion would land lowest (bounding spheres), nearest
        the middle among equals."""
        lay, onion = s.regions, s.focus
        bx, by = lay.bin_centre
        if onion is None:
            return bx, by
        reach = lay.bin_half - BIN_WALL - onion.bounding_radius - 0.003
        floor = lay.bin_floor + onion.rest_height()
        best = None
        for dx in np.linspace(-reach, reach, BIN_SPOTS):
            for dy in np.linspace(-reach, reach, BIN_SPOTS):
                z = floor
                for other in self._bin_onions(s):
                    d = np.hypot(other.position[0] - bx - dx, other.position[1] - by - dy)
                    r = other.bounding_radius + onion.bounding_radius
                    if d < r:
                        z = max(z, other.position[2] + np.sqrt(r * r - d * d))
                key = (round(z, 4), dx * dx + dy * dy)
                if best is None or key < best[0]:
                    best = (key, (bx + dx, by + dy))
        return best[1]

    def _release(self, s: Sorter, where: str):
        if not s.held:
            return
        onion = s.focus
        s.held = False
        s.body.release()
        others = [o for o in placed_onions(self.onions) if o is not onion]
        if where == "belt":
            onion.status = "returned_to_belt"
            onion.position[2] = BELT_TOP + onion.rest_height()
            if self.placer.clearance_at(onion, onion.position, onion.orientation, others, limit=0.002) < 0.0:
                # Another onion came in the way since the spot was chosen: the nearest free one.
                candidates = [((onion.position[0] + dx, onion.position[1] + dy, onion.position[2]), onion.orientation)
                              for dx, dy in spiral_offsets(0.01, 8)]
                found = self.placer.free_spot(onion, candidates, others, 0.0)
                if found is not None:
                    onion.position = found[0]
        else:
            onion.status = f"in_{s.name}_bin"
            floor = s.regions.bin_floor + onion.rest_height()
            landing = self.placer.drop(onion, onion.position, onion.orientation, self._bin_onions(s), floor)
            onion.fall_floor = float(landing[2])
            onion.position[:2] = landing[:2]
            onion.fall_velocity = 0.0
        self._apply_onion(onion)
        s.focus = None
        s.prediction = int(Prediction.Unknown)
