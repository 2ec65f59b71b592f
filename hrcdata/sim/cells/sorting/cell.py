"""`SortingCell`: the collaborative onion-sorting cell (thesis Fig. 6.4) in PyBullet.

A conveyor carries onions along +x between a Franka Panda (y < 0, facing +y) and a
kinematic human proxy (y > 0, facing -y), each with a bin for blemished onions at its
side, in a closed room (`room`). Onions arrive under the feed hood at the belt's start
and leave under the exit hood at its end; a body that comes round again is a new
onion with a new id. Every placement (the layout, an onion put back on the belt, one
dropped into a bin, one fed in) is searched collision-free (`hrcdata.sim.placement`),
the Panda's fingers close until they touch the onion, and the human's gloved hand
closes its fingers around it (`hrcdata.sim.hand`). Both follow the scripted expert of `hrcdata.tasks.sorting` through one motion
primitive per abstract action (`actions`), under the protocol of
`hrcdata.tasks.sorting.protocol` (the robot yields to the human at the belt). The
robot's decisions can come from elsewhere (`robot_policy`: a learned policy in the
closed loop, `hrcdata.irl.closed_loop`); the human's are always the expert's. Three
RGB-D cameras (`config.CAMERA_SPECS`, D435-like sensor models in `hrcdata.sim.rig`):
`cam_robot` behind the robot looking past it at the human, `cam_human` behind the
human looking over its shoulder at the robot, `cam_overhead` above the belt. Onions
are textured meshes (`hrcdata.sim.onions`). What gets between a camera and the work
(`hrcdata.sim.occluders`): the other agent's arm, a passer-by walking across the side
cameras' views and, once an episode, standing on a step in front of cam_robot for
`passerby_stop_s`, blinding it to the human's hands; and, with `screen_camera`, a
board that hides part of one camera's view.

Ground truth is derived from the simulator state every frame, never replayed from a
script. An agent that finds no reachable onion keeps detecting (looking from home);
that contends for nothing, so the other agent works on.

Frames: world z up, metres. /tf_static: world -> panda_link0 (robot base) and world ->
<cam>_color_optical_frame (OpenCV), the camera's nominal mount (the true pose with the
rig's mount error; the truth is in "cameras"). /tf: panda_link0 -> each Panda link.
Time: tick k has stamp_ns = round(k * 1e9 / fps), starting at 0.

Ground truth of a tick (`SimTick.groundtruth`, JSON-serialisable):
- "cameras": name -> the rig's truth (`hrcdata.sim.rig`): "T_world_camera" (true),
  "T_world_camera_published", "K", "D", "width", "height", "exposure", "observes",
  "occlusion", "occlusion_by_agent", "passerby_pixel_fraction", "bodies" (robot,
  gripper, human, glove, passerby: visible, pixels, box, keypoints_in_frame) and
  "objects" (per onion in the cell: id, visible, pixels, box, blemish_pixels,
  blemish_visible), all in the published image.
- "objects": per onion in the cell {"id", "class": "onion", "body" (the mesh: a body
  that comes round again keeps it under a new id), "blemished", "blemish_direction"
  (unit vector in the onion's frame towards the middle of its blemish, the side it
  faces; None when unblemished), "position", "orientation_xyzw", "status"}; status is
  on_belt | held_by_robot | held_by_human | returned_to_belt (inspected Good, put
  back) | in_robot_bin | in_human_bin. An onion that has left under the exit hood is
  no longer listed.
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
- "lighting": the getCameraImage light of this tick, and "lamp_on"; "time_s".
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Iterator, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.frames import WORLD_FRAME, optical_frame
from hrcdata.geometry import invert_transform
from hrcdata.sim.agents import HumanProxy, PandaArm
from hrcdata.sim.cells.sorting.actions import SortingActions
from hrcdata.sim.cells.sorting.config import (CAMERA_NAMES, CAMERA_SPECS, HUMAN_FEET, HUMAN_MOTION,
                                              PASSERBY_CORRIDORS, ROBOT_BASE, ROBOT_MOTION,
                                              SortingCellConfig)
from hrcdata.sim.cells.sorting.room import DROPOUT, build_room
from hrcdata.sim.cells.sorting.sorter import BELT_CLEARANCE, LANE_Y, OnionBody, Sorter, onion_id, placed_onions
from hrcdata.sim.lighting import LightingSchedule
from hrcdata.sim.occluders import Passerby, screen_box, step_box
from hrcdata.sim.onions import create_onion_body, make_onion_shape
from hrcdata.sim.placement import Placer
from hrcdata.sim.rig import Rig, WatchedAgent, draw_rig_errors
from hrcdata.sim.scene import Scene, SceneOwner
from hrcdata.tasks.sorting import protocol
from hrcdata.tasks.sorting.mdp import (ACTIONS, N_ACTIONS, Action, LocalState, Prediction, expert_policy,
                                       is_valid_action)
from hrcdata.tasks.sorting.regions import BELT_TOP, EXIT_X, FEED_X, HOOD_INNER_X, HUMAN_REGIONS, ROBOT_REGIONS
from hrcdata.types import SimTick, Transform

# A robot decision in place of the expert's: (observed local state, cell) -> action index.
RobotPolicy = Callable[[LocalState, "SortingCell"], int]


class RobotSenses(Protocol):
    """What the robot reads off the world, in place of the simulator's truth (the
    closed loop with perception: `hrcdata.perception.robot_senses`). `watch` is called
    at the start of every tick, before any decision; `choose_onion` at the end of each
    of the robot's Detects (the onion body to pick, or None to keep looking, and its
    prediction); `inspect_verdict` at the end of its Inspects (the prediction);
    `human_contends` whenever the robot contends for the belt itself (its interaction
    flag: both contend). What the robot knows of itself stays the simulator's."""

    def watch(self, cell: "SortingCell") -> None: ...

    def choose_onion(self, cell: "SortingCell", sorter: Sorter) -> tuple[OnionBody | None, int | None]: ...

    def inspect_verdict(self, cell: "SortingCell", sorter: Sorter) -> int: ...

    def human_contends(self, cell: "SortingCell") -> bool: ...


class SortingCell(SceneOwner, SortingActions):
    """The sorting cell (see the module docstring) on its own PyBullet DIRECT client.

        with SortingCell(SortingCellConfig(width=320, height=240), seed=0) as cell:
            static = cell.static_transforms()
            for tick in cell.run(seconds=5.0):   # SimTick at cfg.fps
                ...
            reference = cell.render_reference()  # bare getCameraImage per camera

    `run` continues the episode where the last call stopped; the first call's span is
    the episode the per-episode guarantees (a lamp switch, a passer-by) hold for.
    Everything random comes from `seed` (independent streams for layout, timing,
    sensor noise per camera, lighting, passer-by) and, for the rig's mount errors and
    lenses, from `config.rig_seed`, so a seed gives the same bytes on every run.
    """

    camera_names = CAMERA_NAMES

    def __init__(self, config: SortingCellConfig | None = None, seed: int = 0,
                 robot_policy: RobotPolicy | None = None, robot_senses: RobotSenses | None = None):
        self.config = config = config or SortingCellConfig()
        self.camera_names = tuple(spec.name for spec in config.camera_specs)
        # None: the scripted expert decides for the robot. Otherwise called at every robot
        # decision tick with the robot's observed local state (interaction flag set) and
        # the cell; an action not valid in that state is counted
        # (`robot.invalid_actions`) and replaced by Noop, so any policy can drive the arm.
        self.robot_policy = robot_policy
        # None: the robot reads which onion to pick, its blemish and the human's contention
        # off the simulator's truth; otherwise off `robot_senses` (`RobotSenses`).
        self.robot_senses = robot_senses
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.seed = int(seed)
        streams = np.random.SeedSequence(self.seed).spawn(8)
        self._rng_layout = np.random.default_rng(streams[0])
        sensor_seeds = dict(zip(CAMERA_NAMES, streams[1:4]))
        rng_passerby = np.random.default_rng(streams[4])
        self._rng_task = np.random.default_rng(streams[5])
        self.lighting = LightingSchedule(config.lighting_variation, config.lighting_drift_period_s,
                                         config.lighting_switch_rate_per_min, streams[6])
        self.scene = Scene(prefix="hrcdata_sorting_cell_")
        self.pb, self.client, self._tmpdir = self.scene.pb, self.scene.client, self.scene.tmpdir
        self.placer = Placer(self.pb, self.client)
        try:
            self.room = build_room(self.scene)
            self._build_screen()
            self._build_agents()
            self._build_onions()
            by_name = {s.name: s for s in CAMERA_SPECS}
            self.passerby = Passerby(self.pb, rng_passerby, config.passerby_rate_per_min,
                                     [by_name[name] for name in config.passerby_cameras], PASSERBY_CORRIDORS)
            self._build_steps()
            self.rig = self._build_rig(sensor_seeds)
        except Exception:
            self.close()
            raise
        self.cameras = self.rig.cameras
        self.tick_index = 0
        self.time_s = 0.0
        self._episode_planned = False
        self._last_q = np.array(self.robot.body.q)

    # -- lifecycle (close and `with` come from SceneOwner)
    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # -- scene
    def _build_agents(self):
        dt = 1.0 / self.config.fps
        robot_arm = PandaArm(self.pb, self.client, ROBOT_BASE, base_yaw=np.pi / 2, workdir=self._tmpdir, dt=dt)
        human_body = HumanProxy(self.pb, self.client, HUMAN_FEET, facing_yaw=-np.pi / 2, dt=dt)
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

    def _build_steps(self):
        """The step in front of each camera a passer-by may stop at (when stops can happen)."""
        cfg = self.config
        if cfg.passerby_stop_s <= 0 or cfg.passerby_crossings_per_episode <= 0:
            return
        for camera in cfg.passerby_stop_cameras:
            if camera in self.passerby.cameras:
                half, centre = step_box(*self.passerby.stop_spot(camera))
                self.room.surfaces.setdefault("step", []).append(self.scene.box(half, centre, [0.45, 0.36, 0.25, 1.0]))

    def _build_screen(self):
        """The board in front of `screen_camera` (config), if any: a surface without depth
        dropouts that hides part of the camera's view (`occluders.screen_box`)."""
        cfg = self.config
        if not cfg.screen_camera or cfg.screen_share <= 0:
            return
        spec = {s.name: s for s in CAMERA_SPECS}[cfg.screen_camera]
        half, centre, orientation = screen_box(spec, cfg.width / cfg.height, cfg.screen_side, cfg.screen_share)
        self.room.surfaces.setdefault("screen", []).append(
            self.scene.box(half, centre, [0.32, 0.30, 0.27, 1.0], orientation=orientation))

    def _build_onions(self):
        cfg, rng = self.config, self._rng_layout
        n = cfg.n_onions
        n_bad = int(round(cfg.blemished_fraction * n))
        blemished = np.zeros(n, dtype=bool)
        blemished[rng.choice(n, size=n_bad, replace=False)] = True
        self.onions: list[OnionBody] = []
        for i in range(n):
            shape = make_onion_shape(self._tmpdir, i, bool(blemished[i]), rng)
            uid = create_onion_body(self.pb, shape, self.client)
            self.onions.append(OnionBody(i, shape, uid, np.array([0.0, 0.0, -5.0 - i]), np.array([0.0, 0.0, 0.0, 1.0])))
        self._next_onion = n
        self._feed_queue: list[OnionBody] = []
        # The first layout: onions spread over the open belt, each placed clear of the others.
        for onion in self.onions:
            placed = []
            for _ in range(200):
                x = rng.uniform(-HOOD_INNER_X + 0.06, HOOD_INNER_X - 0.06)
                pose = self._belt_pose(onion, x, rng)
                if self.placer.clearance_at(onion, *pose, placed_onions(self.onions), limit=BELT_CLEARANCE) >= BELT_CLEARANCE:
                    placed = pose
                    break
            if not placed:
                raise RuntimeError(f"no free spot on the belt for onion {onion.index}; use fewer onions")
            onion.position, onion.orientation = placed
            self._apply_onion(onion)

    def _belt_pose(self, onion: OnionBody, x: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A random pose lying on the belt at x, in one of the two lanes."""
        orientation = Rotation.random(random_state=rng).as_quat()
        y = rng.choice([-1, 1]) * rng.uniform(*LANE_Y)
        saved = onion.orientation
        onion.orientation = orientation
        z = BELT_TOP + onion.rest_height()
        onion.orientation = saved
        return np.array([x, y, z]), orientation

    def _build_rig(self, sensor_seeds) -> Rig:
        cfg = self.config
        # In a fixed order: camera k's lens and mount are the same for every episode.
        distortions, errors = draw_rig_errors(cfg.rig_seed, CAMERA_NAMES, cfg.lens_distortion, cfg.mount_error_m,
                                              cfg.mount_error_deg)
        rig = Rig(self.pb, cfg.camera_specs, cfg.width, cfg.height, depth=cfg.depth, color=cfg.color, fps=cfg.fps,
                  seeds=sensor_seeds, distortions=distortions, mount_errors=errors, client=self.client,
                  shadows=cfg.shadows)
        arm = self.robot.body
        rig.register("robot", arm.uid, links=[-1])
        for link in range(arm.HAND_LINK):
            rig.register("robot", arm.uid, links=[link], mover=True, motion_link=link)
        rig.register("gripper", arm.uid, links=[arm.HAND_LINK, *arm.FINGER_LINKS, arm.TCP_LINK], mover=True,
                     motion_link=arm.HAND_LINK)
        human = self.human.body
        for uid in human.body_ids:
            rig.register("glove" if uid in human.glove_ids else "human", uid, mover=uid not in human.legs)
        for uid in self.passerby.uids:
            rig.register("passerby", uid, mover=True)
        for onion in self.onions:
            rig.register(f"onion:{onion.index}", onion.uid, links=[-1], mover=True)
            if onion.shape.blemished:
                rig.register(f"blemish:{onion.index}", onion.uid, links=[0], mover=True)
        for material, uids in self.room.surfaces.items():
            for uid in uids:
                rig.register("static", uid, dropout=DROPOUT.get(material, 0.0))
        return rig

    def _apply_onion(self, onion: OnionBody):
        self.pb.resetBasePositionAndOrientation(onion.uid, onion.position.tolist(), onion.orientation.tolist())

    # -- public API
    def static_transforms(self) -> tuple[Transform, ...]:
        """/tf_static: the robot base, and each camera where the rig believes it is."""
        out = [Transform(WORLD_FRAME, PandaArm.BASE_FRAME, self.robot.body.T_world_base.copy())]
        for name in self.cameras:
            out.append(Transform(WORLD_FRAME, optical_frame(name), self.rig.published_pose(name)))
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
        if not self._episode_planned and n > 0:
            # The per-episode guarantees, over the span of the first call (the recorder's episode).
            self._episode_planned = True
            t0, t1 = self.time_s, self.time_s + n / self.config.fps
            self.lighting.guarantee_switches(t0, t1, self.config.lighting_switches_per_episode)
            self.passerby.guarantee_crossings(t0, t1, self.config.passerby_crossings_per_episode,
                                              self.config.passerby_stop_s, self.config.passerby_stop_cameras)
        return (step() for _ in range(n))

    def _step_task(self) -> dict:
        self._decide()
        if self.tick_index == 0:
            self.passerby.place(0.0)
        truth = self._task_truth()
        self._advance()
        return truth

    def snapshot(self, camera: str):
        """`Rig.snapshot` of one camera now, in this tick's light: a frame for the robot's
        own perception inside the loop (`robot_senses`), not for recordings."""
        return self.rig.snapshot(camera, self.lighting.at(self.time_s).kwargs())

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

    def _robot_interaction(self) -> int:
        """The robot's interaction flag as it senses it (the truth without senses)."""
        if self.robot_senses is None:
            return self._interaction()
        return int(self.robot.contends() and self.robot_senses.human_contends(self))

    def _decide(self):
        if self.robot_senses is not None:
            self.robot_senses.watch(self)
        # The human first: it has priority, and its new action is what the robot yields to.
        for sorter in (self.human, self.robot):
            sorter.decided_this_tick = False
            current = sorter.primitive
            flag = self._robot_interaction() if sorter is self.robot else self._interaction()
            state = sorter.local_state().with_interaction(flag)
            preempt = sorter is self.robot and protocol.robot_yields(
                state, sorter.action_under_way(), decided_in_interaction=bool(sorter.decision_state.interaction))
            sorter.interrupted_this_tick = bool(preempt)
            if current is None or current.done or preempt:
                action = self._decision(sorter, state)
                sorter.decision_state = state
                sorter.primitive = self._make_primitive(sorter, action)
                sorter.decided_this_tick = True

    def _decision(self, sorter: Sorter, state: LocalState) -> int:
        """The action `sorter` starts in `state` (the typed cell adds its signals here)."""
        return self._robot_decision(state) if sorter is self.robot else expert_policy(state, sorter.name)

    def _robot_decision(self, state: LocalState) -> int:
        if self.robot_policy is None:
            return expert_policy(state, "robot")
        action = self.robot_policy(state, self)
        if isinstance(action, bool) or int(action) != action or not 0 <= action < N_ACTIONS:
            raise ValueError(f"robot_policy returned {action!r}, not an action index in [0, {N_ACTIONS})")
        if not is_valid_action(state, int(action)):
            self.robot.invalid_actions += 1
            return int(Action.Noop)
        return int(action)

    # -- world update
    def _advance(self):
        dt = 1.0 / self.config.fps
        v = self.config.belt_speed_m_s
        for o in self.onions:
            moved = False
            if not o.present:
                continue
            if o.status in ("on_belt", "returned_to_belt") and v > 0:
                o.position[0] += v * dt
                if o.position[0] > EXIT_X:
                    self._leave_belt(o)
                    continue
                moved = True
            elif o.fall_floor is not None:
                o.fall_velocity += 9.81 * dt
                o.position[2] = max(o.fall_floor, o.position[2] - o.fall_velocity * dt)
                if o.position[2] <= o.fall_floor:
                    o.fall_floor = None
                moved = True
            if moved:
                self._apply_onion(o)
        self._feed()
        for s in (self.human, self.robot):
            if s.primitive is not None:
                s.primitive.advance(s.pose, s.move_to)
            s.body.step_fingers()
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

    def _leave_belt(self, onion: OnionBody):
        """Under the exit hood the onion leaves the cell; its body waits to be fed in again."""
        for s in (self.robot, self.human):  # carried out of reach: lost from focus
            if s.focus is onion:
                s.focus, s.prediction = None, int(Prediction.Unknown)
        onion.present = False
        onion.position = np.array([0.0, 0.0, -5.0 - onion.index])
        self._apply_onion(onion)
        self._feed_queue.append(onion)

    def _feed(self):
        """Feed the first waiting body in under the feed hood, as a new onion, once there
        is room for it there."""
        if not self._feed_queue:
            return
        onion = self._feed_queue[0]
        pose = self._belt_pose(onion, FEED_X, self._rng_belt)
        if self.placer.clearance_at(onion, *pose, placed_onions(self.onions), limit=BELT_CLEARANCE) < BELT_CLEARANCE:
            return  # try again next tick, with a new pose
        self._feed_queue.pop(0)
        onion.position, onion.orientation = pose
        onion.status, onion.present, onion.fall_floor = "on_belt", True, None
        onion.id = onion_id(self._next_onion)
        self._next_onion += 1
        self._apply_onion(onion)

    # -- rendering and ground truth
    def _record(self) -> SimTick:
        if self.tick_index == 0:
            self.passerby.place(0.0)
            self._robot_velocity = np.zeros_like(self._last_q)
        lighting = self.lighting.at(self.time_s)
        robot = self.robot.body
        links = robot.link_transforms()  # once per tick: the keypoints and /tf
        agents = {"robot": WatchedAgent(np.array([T[:3, 3] for T in links.values()]), ("robot", "gripper")),
                  "human": WatchedAgent(self.human.body.keypoints(), ("human", "glove"))}
        objects = [(o.id, f"onion:{o.index}", f"blemish:{o.index}" if o.shape.blemished else None)
                   for o in self.onions if o.present]
        cameras, cam_truth = self.rig.render(lighting.kwargs(), agents, objects)
        base_inv = invert_transform(robot.T_world_base)
        tf = tuple(Transform(PandaArm.BASE_FRAME, link, base_inv @ T) for link, T in links.items())
        light = {**dataclasses.asdict(lighting), "lamp_on": self.lighting.lamp_on(self.time_s)}
        return SimTick(
            stamp_ns=int(round(self.tick_index * 1e9 / self.config.fps)),
            cameras=cameras, tf=tf, joint_names=PandaArm.JOINT_NAMES,
            joint_positions=tuple(float(q) for q in robot.q), joint_velocities=tuple(float(v) for v in self._robot_velocity),
            groundtruth={"cameras": cam_truth, **self._task_truth(), "lighting": light},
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
        objects = [{"id": o.id, "class": "onion", "body": o.index, "blemished": bool(o.shape.blemished),
                    "blemish_direction": list(o.shape.blemish_direction) if o.shape.blemished else None,
                    "position": o.position.tolist(), "orientation_xyzw": o.orientation.tolist(), "status": o.status}
                   for o in self.onions if o.present]
        return {"agents": agents, "objects": objects, "time_s": self.time_s}

