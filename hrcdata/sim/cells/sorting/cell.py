"""`SortingCell`: the collaborative onion-sorting cell (thesis Fig. 6.4) in PyBullet.

A conveyor carries onions along +x between a Franka Panda (y < 0, facing +y) and a
kinematic human proxy (y > 0, facing -y), each with a bin for blemished onions at its
side. Both follow the scripted expert of `hrcdata.tasks.sorting` through one motion
primitive per abstract action (`actions`), under the protocol of
`hrcdata.tasks.sorting.protocol` (the robot yields to the human at the belt). Three
RGB-D cameras (`config.CAMERA_SPECS`): `cam_robot` behind the robot looking past it at
the human, `cam_human` behind the human looking over its shoulder at the robot,
`cam_overhead` above the belt. Onions are textured meshes (`hrcdata.sim.onions`).

Ground truth is derived from the simulator state every frame, never replayed from a
script. An agent that finds no reachable onion keeps detecting (looking from home);
that contends for nothing, so the other agent works on.

Frames: world z up, metres. /tf_static: world -> panda_link0 (robot base) and world ->
<cam>_color_optical_frame (OpenCV). /tf: panda_link0 -> each Panda link.
Time: tick k has stamp_ns = round(k * 1e9 / fps), starting at 0.

Ground truth of a tick (`SimTick.groundtruth`, JSON-serialisable):
- "cameras": name -> the rig's truth (`hrcdata.sim.rig`): "T_world_camera", "K",
  "width", "height", "observes", "occlusion", "occlusion_by_agent",
  "passerby_pixel_fraction".
- "objects": per onion {"id", "class": "onion", "blemished", "blemish_direction" (unit
  vector in the onion's frame towards the middle of its blemish, the side it faces;
  None when unblemished), "position", "orientation_xyzw", "status"}; status is on_belt
  | held_by_robot | held_by_human | returned_to_belt (inspected Good, put back) |
  in_robot_bin | in_human_bin.
- "agents": "robot" / "human" -> per frame the MDP step it is in:
  "state" / "state_index": the decision state, i.e. the observed local state at the
  tick its current action started, held unchanged until its next decision (so every
  frame's (state, action) is a valid pair, `is_valid_action`, and the states of
  consecutive decisions are legal transitions, `next_states`);
  "action" / "action_index" (`hrcdata.tasks.sorting` order): the action being executed;
  "observed_state" / "observed_state_index": the instantaneous local state of this
  frame (regions as the simulator sees them before this tick's motion, and the
  interaction flag now), which changes part-way through an action; "decision": a new
  action started at this tick (its action = expert_policy(state)); "interrupted": the
  robot cut its previous action short to yield; "decision_id", "focus_onion",
  "hand_position". Each agent's decision state carries the interaction flag of its
  own decision tick, so the two agents' "state" flags can differ in a frame; their
  "observed_state" flags never do.
- "lighting": the getCameraImage light of this tick; "time_s".
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.frames import WORLD_FRAME, optical_frame
from hrcdata.geometry import invert_transform
from hrcdata.sim.agents import HumanProxy, PandaArm
from hrcdata.sim.camera import LightingSchedule
from hrcdata.sim.cells.sorting.actions import SortingActions
from hrcdata.sim.cells.sorting.config import (CAMERA_NAMES, CAMERA_SPECS, HUMAN_FEET, HUMAN_MOTION, ROBOT_BASE,
                                              ROBOT_MOTION, SortingCellConfig)
from hrcdata.sim.cells.sorting.sorter import OnionBody, Sorter
from hrcdata.sim.occluders import Passerby
from hrcdata.sim.onions import create_onion_body, make_onion_shape
from hrcdata.sim.rig import Rig, WatchedAgent
from hrcdata.sim.scene import Scene
from hrcdata.tasks.sorting import protocol
from hrcdata.tasks.sorting.mdp import ACTIONS, Action, LocalState, Prediction, expert_policy
from hrcdata.tasks.sorting.regions import BELT_TOP, BELT_X, HUMAN_REGIONS, ROBOT_REGIONS
from hrcdata.types import SimTick, Transform


class SortingCell(SortingActions):
    """The sorting cell (see the module docstring) on its own PyBullet DIRECT client.

        with SortingCell(SortingCellConfig(width=320, height=240), seed=0) as cell:
            static = cell.static_transforms()
            for tick in cell.run(seconds=5.0):   # SimTick at cfg.fps
                ...
            reference = cell.render_reference()  # bare getCameraImage per camera

    `run` continues the episode where the last call stopped. Everything random comes
    from `seed` (independent streams for layout, timing, depth noise per camera,
    lighting, passer-by), so a seed gives the same bytes on every run.
    """

    camera_names = CAMERA_NAMES

    def __init__(self, config: SortingCellConfig | None = None, seed: int = 0):
        self.config = config = config or SortingCellConfig()
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.seed = int(seed)
        streams = np.random.SeedSequence(self.seed).spawn(8)
        self._rng_layout = np.random.default_rng(streams[0])
        depth_seeds = dict(zip(CAMERA_NAMES, streams[1:4]))
        rng_passerby = np.random.default_rng(streams[4])
        self._rng_task = np.random.default_rng(streams[5])
        self.lighting = LightingSchedule(config.lighting_variation, config.lighting_drift_period_s,
                                         config.lighting_switch_rate_per_min, streams[6])
        self.scene = Scene(prefix="hrcdata_sorting_cell_")
        self.pb, self.client, self._tmpdir = self.scene.pb, self.scene.client, self.scene.tmpdir
        try:
            self._build_scene()
            self._build_onions()
            specs = tuple(dataclasses.replace(s, vertical_fov_deg=config.vertical_fov_deg) for s in CAMERA_SPECS)
            by_name = {s.name: s for s in specs}
            self.passerby = Passerby(self.pb, rng_passerby, config.passerby_rate_per_min,
                                     [by_name[name] for name in config.passerby_cameras])
            self.rig = Rig(self.pb, specs, config.width, config.height, config.depth, depth_seeds, self.client,
                           shadows=config.shadows)
            self._agent_tables = {s.name: self.rig.body_table(s.body.body_ids) for s in (self.robot, self.human)}
        except Exception:
            self.close()
            raise
        self.cameras = self.rig.cameras
        self.tick_index = 0
        self.time_s = 0.0
        self._last_q = np.array(self.robot.body.q)

    # -- lifecycle
    def close(self):
        self.scene.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # -- scene
    def _build_scene(self):
        pb, box = self.pb, self.scene.box
        box([3.0, 3.0, 0.01], [0, 0, -0.01], [0.55, 0.55, 0.52, 1])           # floor
        for y in (-2.3, 2.3):                                                  # walls behind the agents
            box([3.0, 0.02, 1.5], [0, y, 1.5], [0.80, 0.80, 0.76, 1])
        # Conveyor: frame, legs, rollers and the belt surface.
        box([1.05, 0.22, 0.04], [0, 0, 0.74], [0.45, 0.47, 0.50, 1])
        for x in (-0.95, 0.95):
            for y in (-0.18, 0.18):
                box([0.025, 0.025, 0.35], [x, y, 0.35], [0.40, 0.42, 0.45, 1])
        roller = pb.createVisualShape(pb.GEOM_CYLINDER, radius=0.04, length=0.44, rgbaColor=[0.3, 0.3, 0.32, 1])
        for x in BELT_X:
            pb.createMultiBody(0, -1, roller, [x, 0, 0.76], pb.getQuaternionFromEuler([np.pi / 2, 0, 0]))
        self.belt_uid = box([1.0, 0.2, 0.01], [0, 0, BELT_TOP - 0.01], [0.22, 0.30, 0.24, 1], collision=True)
        # Robot pedestal and the Panda.
        box([0.16, 0.16, 0.36], [ROBOT_BASE[0], ROBOT_BASE[1], 0.36], [0.30, 0.30, 0.34, 1])
        robot_arm = PandaArm(pb, self.client, ROBOT_BASE, base_yaw=np.pi / 2, workdir=self._tmpdir)
        human_body = HumanProxy(pb, self.client, HUMAN_FEET, facing_yaw=-np.pi / 2)
        # Bins (open boxes) on stands beside each agent.
        self.bin_uids = {}
        for lay, color in ((ROBOT_REGIONS, [0.15, 0.25, 0.55, 1]), (HUMAN_REGIONS, [0.20, 0.45, 0.25, 1])):
            bx, by = lay.bin_centre
            h = lay.bin_half
            wall_h = (lay.bin_top - lay.bin_floor) / 2
            zc = lay.bin_floor + wall_h
            ids = [box([h, h, 0.005], [bx, by, lay.bin_floor], color)]
            for dx, dy, half in ((h, 0, [0.005, h, wall_h]), (-h, 0, [0.005, h, wall_h]),
                                 (0, h, [h, 0.005, wall_h]), (0, -h, [h, 0.005, wall_h])):
                ids.append(box(half, [bx + dx, by + dy, zc], color))
            ids.append(box([0.05, 0.05, lay.bin_floor / 2], [bx, by, lay.bin_floor / 2], [0.35, 0.35, 0.35, 1]))
            self.bin_uids[lay.name] = tuple(ids)
        jitter_rng = self._rng_task
        self.robot = Sorter("robot", robot_arm, ROBOT_REGIONS, ROBOT_MOTION,
                            np.random.default_rng(jitter_rng.integers(2**63)))
        self.human = Sorter("human", human_body, HUMAN_REGIONS, HUMAN_MOTION,
                            np.random.default_rng(jitter_rng.integers(2**63)))
        self._inspect_rng = np.random.default_rng(jitter_rng.integers(2**63))
        self._rng_belt = np.random.default_rng(jitter_rng.integers(2**63))
        for s in (self.robot, self.human):
            s.body.set_pose(s.pose)
            s.update_region()

    def _build_onions(self):
        cfg, rng = self.config, self._rng_layout
        n = cfg.n_onions
        n_bad = int(round(cfg.blemished_fraction * n))
        blemished = np.zeros(n, dtype=bool)
        blemished[rng.choice(n, size=n_bad, replace=False)] = True
        slots = np.linspace(BELT_X[0] + 0.08, BELT_X[1] - 0.08, 14)
        xs = np.sort(rng.choice(slots, size=n, replace=False)) + rng.uniform(-0.02, 0.02, size=n)
        self.onions: list[OnionBody] = []
        for i in range(n):
            shape = make_onion_shape(self._tmpdir, i, bool(blemished[i]), rng)
            uid = create_onion_body(self.pb, shape, self.client)
            y = rng.choice([-1, 1]) * rng.uniform(0.035, 0.12)
            onion = OnionBody(i, shape, uid, np.array([xs[i], y, 0.0]), Rotation.random(random_state=rng).as_quat())
            onion.position[2] = BELT_TOP + onion.rest_height()
            self.onions.append(onion)
            self._apply_onion(onion)

    def _apply_onion(self, onion: OnionBody):
        self.pb.resetBasePositionAndOrientation(onion.uid, onion.position.tolist(), onion.orientation.tolist())

    # -- public API
    def static_transforms(self) -> tuple[Transform, ...]:
        out = [Transform(WORLD_FRAME, PandaArm.BASE_FRAME, self.robot.body.T_world_base.copy())]
        for name, cam in self.cameras.items():
            out.append(Transform(WORLD_FRAME, optical_frame(name), cam.T_world_camera.copy()))
        return tuple(out)

    def run(self, seconds: float) -> Iterator[SimTick]:
        """Yield ticks at cfg.fps for `seconds` of simulated time (continues the episode)."""
        return self._repeat(seconds, self.step)

    def run_task(self, seconds: float) -> Iterator[dict]:
        """Like `run`, without rendering: yields each tick's {"agents", "objects", "time_s"}
        ground truth only (the same episode `run` would give: rendering draws nothing
        random). For policy studies and tests, ~10x faster than rendering tiny images."""
        return self._repeat(seconds, self._step_task)

    def _repeat(self, seconds: float, step: Callable[[], object]) -> Iterator:
        if not seconds >= 0:
            raise ValueError(f"seconds must be >= 0, got {seconds}")
        n = int(round(seconds * self.config.fps))
        return (step() for _ in range(n))

    def _step_task(self) -> dict:
        self._decide()
        if self.tick_index == 0:
            self.passerby.place(0.0)
        truth = self._task_truth()
        self._advance()
        return truth

    def render_reference(self) -> dict[str, tuple]:
        """One bare getCameraImage per camera with this cell's size, renderer, flags,
        matrices and light: the cost reference for the recorder's benchmark."""
        return self.rig.render_reference(self.lighting.at(self.time_s).kwargs())

    # -- one tick
    def step(self) -> SimTick:
        """Decide, render and record the frame at the current time, then advance by 1/fps."""
        self._decide()
        tick = self._record()
        self._advance()
        return tick

    def local_states(self) -> tuple[LocalState, LocalState]:
        """(robot, human) observed local states now, with the current interaction flag."""
        flag = self._interaction()
        return self.robot.local_state().with_interaction(flag), self.human.local_state().with_interaction(flag)

    def _interaction(self) -> int:
        return int(self.robot.contends() and self.human.contends())

    def _decide(self):
        # The human first: it has priority, and its new action is what the robot yields to.
        for sorter in (self.human, self.robot):
            sorter.decided_this_tick = False
            current = sorter.primitive
            state = sorter.local_state().with_interaction(self._interaction())
            preempt = sorter is self.robot and protocol.robot_yields(state, sorter.action_under_way())
            sorter.interrupted_this_tick = bool(preempt)
            if current is None or current.done or preempt:
                action = expert_policy(state, sorter.name)
                sorter.decision_state = state
                sorter.primitive = self._make_primitive(sorter, action)
                sorter.decided_this_tick = True

    # -- world update
    def _advance(self):
        dt = 1.0 / self.config.fps
        v = self.config.belt_speed_m_s
        for o in self.onions:
            moved = False
            if o.status in ("on_belt", "returned_to_belt") and v > 0:
                o.position[0] += v * dt
                if o.position[0] > BELT_X[1] - 0.04:
                    for s in (self.robot, self.human):  # carried out of reach: lost from focus
                        if s.focus is o:
                            s.focus, s.prediction = None, int(Prediction.Unknown)
                    # The belt end feeds back to its start: the onion arrives as a new one.
                    o.position[0] = BELT_X[0] + 0.04
                    o.position[1] = self._rng_belt.choice([-1, 1]) * self._rng_belt.uniform(0.035, 0.12)
                    o.orientation = Rotation.random(random_state=self._rng_belt).as_quat()
                    o.position[2] = BELT_TOP + o.rest_height()
                    o.status = "on_belt"
                moved = True
            elif o.fall_floor is not None:
                o.fall_velocity += 9.81 * dt
                o.position[2] = max(o.fall_floor, o.position[2] - o.fall_velocity * dt)
                if o.position[2] <= o.fall_floor:
                    o.fall_floor = None
                moved = True
            if moved:
                self._apply_onion(o)
        for s in (self.human, self.robot):
            if s.primitive is not None:
                s.primitive.advance(s.pose, s.move_to)
        for s in (self.human, self.robot):
            if s.held:
                position, orientation = self.pb.multiplyTransforms(*s.body.hand_pose(), *s.hand_to_onion)
                s.focus.position, s.focus.orientation = np.array(position), np.array(orientation)
                self._apply_onion(s.focus)
        self.passerby.place(self.time_s + dt)
        q = np.array(self.robot.body.q)
        self._robot_velocity = (q - self._last_q) * self.config.fps
        self._last_q = q
        self.tick_index += 1
        self.time_s = self.tick_index / self.config.fps

    # -- rendering and ground truth
    def _record(self) -> SimTick:
        if self.tick_index == 0:
            self.passerby.place(0.0)
            self._robot_velocity = np.zeros_like(self._last_q)
        lighting = self.lighting.at(self.time_s)
        agents = {"robot": WatchedAgent(self.robot.body.keypoints(), self._agent_tables["robot"]),
                  "human": WatchedAgent(self.human.body.keypoints(), self._agent_tables["human"])}
        cameras, cam_truth = self.rig.render(lighting.kwargs(), agents, self.passerby.uids)
        robot = self.robot.body
        base_inv = invert_transform(robot.T_world_base)
        tf = tuple(Transform(PandaArm.BASE_FRAME, link, base_inv @ T) for link, T in robot.link_transforms().items())
        return SimTick(
            stamp_ns=int(round(self.tick_index * 1e9 / self.config.fps)),
            cameras=cameras, tf=tf, joint_names=PandaArm.JOINT_NAMES,
            joint_positions=tuple(float(q) for q in robot.q), joint_velocities=tuple(float(v) for v in self._robot_velocity),
            groundtruth={"cameras": cam_truth, **self._task_truth(), "lighting": dataclasses.asdict(lighting)},
        )

    def _task_truth(self) -> dict:
        """The "agents" and "objects" ground truth of this tick, and "time_s"."""
        robot_state, human_state = self.local_states()
        agents = {}
        for s, observed in ((self.robot, robot_state), (self.human, human_state)):
            action = s.primitive.action if s.primitive is not None else int(Action.Noop)
            state = s.decision_state
            agents[s.name] = {
                "state": state.names(), "state_index": state.index, "action": ACTIONS[action], "action_index": action,
                "observed_state": observed.names(), "observed_state_index": observed.index,
                "decision": bool(s.decided_this_tick), "interrupted": bool(s.interrupted_this_tick),
                "decision_id": s.primitive.decision_id if s.primitive else 0,
                "focus_onion": s.focus.id if s.focus is not None else None,
                "hand_position": s.body.tcp_position().tolist(),
            }
        objects = [{"id": o.id, "class": "onion", "blemished": bool(o.shape.blemished),
                    "blemish_direction": list(o.shape.blemish_direction) if o.shape.blemished else None,
                    "position": o.position.tolist(), "orientation_xyzw": o.orientation.tolist(), "status": o.status}
                   for o in self.onions]
        return {"agents": agents, "objects": objects, "time_s": self.time_s}
