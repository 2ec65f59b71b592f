"""`AssemblyCell`: the collaborative table-assembly bench (thesis 7.1.1, 7.3.2, Fig. 7.2 /
7.6) in PyBullet.

A bench with the table's parts (`config.PARTS`: a base, two leg-supports, two legs, as
textured trimesh boxes carrying AprilTag 36h11 tags, `parts`; eight screws in a tray),
the Franka Panda on the bench's far edge, and the kinematic human proxy with its glove
(`hrcdata.sim.agents.HumanProxy`), who waits outside the cell until called: the call
lamp on the bench's corner lights, the human walks in to the bench, takes part, and
walks out again (`call_human`, `dismiss_human`). A tag on a post just outside the
workspace shows for a moment after each finished step (the thesis's rig had the
participant show it, 7.3.2); otherwise its plate lies face down. Three RGB-D cameras
(`config.CAMERA_SPECS`) with the sorting rig's D435-grade colour and depth models, its
lenses and mount errors (`hrcdata.sim.rig`).

The task's team drives the bodies (`run`; `expert.TaskDriver`, motions in `motions`):
the subtasks' order drawn per episode from the seed (or the pilot study's task1 /
task2), each joint step of `hrcdata.tasks.assembly` played as one motion per agent in
the team; the robot picks and places the parts and calls the human for each screwing,
the human walks in, screws while the robot holds, places parts in parallel or waits,
and walks out once it has nothing to do.

Ground truth is derived from the simulator state every frame. Of a tick
(`SimTick.groundtruth`, JSON-serialisable):
- "cameras": the rig's truth per camera (`hrcdata.sim.rig`), "objects" there being the
  parts (id = part name: visible, pixels, box);
- "parts": per part {"id", "kind", "position", "orientation_xyzw" (the part frame of
  `config.PartSpec`, at the box's centre), "T_world_part" (4x4), "state" (in_stock |
  held_by_robot | held_by_human | placed | screwed; the base: fixed), "screws_in"};
- "screws": per screw {"id", "position", "orientation_xyzw", "state" (in_tray |
  held_by_robot | held_by_human | screwed), "joint" (the part it fastens, None before),
  "site" (which of the part's `config.SCREW_SITES`)};
- "team": "members" (the agents in the task's team: the robot always, the human from
  the step it is called in until the step it leaves), "team_id" (the oDec-MDP's c,
  `hrcdata.tasks.assembly.team_id`), "human_presence" (outside | walking_in | present |
  walking_out), "lamp_on", "completion_tag_shown";
- "task" (driven only): "order" (the episode's subtasks), "done", "step" (joint steps
  so far), "finished";
- "agents": per agent "hand_position" (the human's also "feet") and, driven, the task's
  view (`expert.TaskDriver`): "in_team", "state" {task_name, task_status, collab},
  "state_index", "action", "action_index", "decision", "decision_id", "focus_part";
- "lighting", "time_s".

Frames: /tf_static world -> panda_link0 and world -> <cam>_color_optical_frame (the
published, nominal mount); /tf panda_link0 -> each Panda link; /joint_states.
Time: tick k has stamp_ns = round(k * 1e9 / fps).
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.frames import WORLD_FRAME, optical_frame
from hrcdata.geometry import invert_transform, matrix_to_quat, quat_to_matrix
from hrcdata.sim.agents import HumanProxy, PandaArm, quat_about
from hrcdata.sim.cells.assembly.bench import DROPOUT, build_bench, completion_plate_pose, set_lamp, tray_slots
from hrcdata.sim.cells.assembly.config import (BASE_POSE, CAMERA_NAMES, COMPLETION_TAG_ID, COMPLETION_TAG_M, HUMAN_WAIT,
                                               HUMAN_WORK, N_SCREWS, PARTS, ROBOT_BASE, STOCK_POSES,
                                               AssemblyCellConfig, tag_layout)
from hrcdata.sim.cells.assembly.expert import TaskDriver
from hrcdata.sim.cells.assembly.parts import create_part_body, create_screw_body, create_tag_plate
from hrcdata.sim.lighting import LightingSchedule
from hrcdata.sim.rig import Rig, WatchedAgent, draw_rig_errors, register_panda
from hrcdata.sim.scene import Scene, SceneOwner
from hrcdata.tasks.assembly import STUDY_ORDERS
from hrcdata.types import SimTick, Transform

PART_STATES = ("fixed", "in_stock", "held_by_robot", "held_by_human", "placed", "screwed")
SCREW_STATES = ("in_tray", "held_by_human", "screwed")
PRESENCE = ("outside", "walking_in", "present", "walking_out")


class Collaborator(HumanProxy):
    """The human proxy that can stand anywhere: `stand_at` moves its feet (and turns it),
    so it can walk in and out of the cell (a glide: the legs do not swing); it leans
    over the bench as far as a reach needs (`lean_to_reach`)."""

    MAX_LEAN = 0.9

    def lean_to_reach(self, palm) -> float:
        """The least forward lean (radians, in steps of 0.05) at which the right arm
        reaches a palm position, with the hand as `set_pose` holds it."""
        palm = np.asarray(palm, float)
        R_hand = quat_to_matrix(self.hand_orientation(0.0, 0.0))
        wrist = palm - R_hand[:, 0] * self.WRIST_TO_PALM + R_hand[:, 2] * 0.01
        for lean in np.arange(0.0, self.MAX_LEAN + 1e-9, 0.05):
            q, hip = self._torso_frame(lean)
            shoulder = hip + quat_to_matrix(q) @ [0.0, -0.2, 0.48]
            if np.linalg.norm(wrist - shoulder) <= self.UPPER_ARM + self.FOREARM - 0.01:
                return float(lean)
        return self.MAX_LEAN

    def stand_at(self, position, facing_yaw: float) -> None:
        self.position = np.asarray(position, float)
        self.facing_yaw = float(facing_yaw)
        self._yaw = quat_to_matrix(quat_about(2, self.facing_yaw))
        for k, leg in enumerate(self.legs):
            foot = self.position + self._yaw @ [0.0, 0.1 * (1 - 2 * k), 0.0]
            self.pb.resetBasePositionAndOrientation(leg, (foot + [0, 0, 0.46]).tolist(), [0, 0, 0, 1],
                                                    physicsClientId=self.client)
        self.set_pose(np.array([*self.home_guess(), 0.0, 0.0, 0.0]))


@dataclasses.dataclass
class PartBody:
    spec: object
    uid: int
    T_world: np.ndarray
    state: str
    screws_in: int = 0
    T_start: np.ndarray | None = None   # where it started (in the stock area): a ResetTask puts it back


@dataclasses.dataclass
class ScrewBody:
    index: int
    uid: int
    position: np.ndarray
    orientation: np.ndarray
    state: str = "in_tray"
    joint: str | None = None
    site: int | None = None


def _yaw_of(from_point, to_point) -> float:
    d = np.subtract(to_point, from_point)
    return float(np.arctan2(d[1], d[0]))


class AssemblyCell(SceneOwner):
    """The assembly cell (module docstring) on its own PyBullet DIRECT client.

        with AssemblyCell(AssemblyCellConfig(), seed=0) as cell:
            static = cell.static_transforms()
            for tick in cell.run(seconds=2.0): ...

    Everything random comes from `seed` (the parts' stock poses, sensor noise per
    camera, light) and, for the rig's lenses and mount errors, `config.rig_seed`.
    """

    def __init__(self, config: AssemblyCellConfig | None = None, seed: int = 0):
        self.config = config = config or AssemblyCellConfig()
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.seed = int(seed)
        self.camera_names = tuple(spec.name for spec in config.camera_specs)
        streams = np.random.SeedSequence(self.seed).spawn(4 + len(CAMERA_NAMES))
        self._rng_layout = np.random.default_rng(streams[0])
        self.lighting = LightingSchedule(config.lighting_variation, config.lighting_drift_period_s,
                                         config.lighting_switch_rate_per_min, streams[1])
        sensor_seeds = dict(zip(CAMERA_NAMES, streams[4:]))
        self.scene = Scene(prefix="hrcdata_assembly_cell_")
        self.pb, self.client = self.scene.pb, self.scene.client
        try:
            self.bench = build_bench(self.scene)
            dt = 1.0 / config.fps
            self.robot = PandaArm(self.pb, self.client, ROBOT_BASE, base_yaw=np.pi / 2, workdir=self.scene.tmpdir, dt=dt)
            self.human = Collaborator(self.pb, self.client, HUMAN_WAIT, facing_yaw=_yaw_of(HUMAN_WAIT, HUMAN_WORK), dt=dt)
            self._build_parts()
            self.completion_plate = create_tag_plate(self.pb, self.client, COMPLETION_TAG_ID, COMPLETION_TAG_M,
                                                     self.scene.tmpdir, "completion_tag")
            self.rig = self._build_rig(sensor_seeds)
        except Exception:
            self.close()
            raise
        self.cameras = self.rig.cameras
        self.tick_index = 0
        self.time_s = 0.0
        self.lamp_on = False
        self.presence = "outside"
        self._completion_until = -1.0
        self._last_q = np.array(self.robot.q)
        self._robot_velocity = np.zeros_like(self._last_q)
        self._episode_planned = False
        self._show_completion(False)
        self._driving = None
        # The task's team drives the bodies in `run` (the order drawn from the seed unless a preset).
        self.driver = TaskDriver(self, order=STUDY_ORDERS.get(config.order), rng=np.random.default_rng(streams[2]))

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # -- scene
    def _build_parts(self):
        cfg, rng = self.config, self._rng_layout
        self.parts: dict[str, PartBody] = {}
        for spec in PARTS:
            uid = create_part_body(self.pb, self.client, spec, self.scene.tmpdir, np.random.default_rng(rng.integers(2**63)))
            if spec.kind == "base":
                T, state = BASE_POSE.copy(), "fixed"
            else:
                T = STOCK_POSES[spec.name].copy()
                T[:2, 3] += rng.uniform(-1, 1, 2) * cfg.stock_jitter_m
                T[:3, :3] = Rotation.from_euler("z", rng.uniform(-1, 1) * cfg.stock_jitter_deg,
                                                degrees=True).as_matrix() @ T[:3, :3]
                state = "in_stock"
            self.parts[spec.name] = PartBody(spec, uid, T, state, T_start=T.copy())
            self._apply_part(self.parts[spec.name])
        self.screws = []
        for k, slot in enumerate(tray_slots(N_SCREWS)):
            uid = create_screw_body(self.pb, self.client, self.scene.tmpdir, k)
            screw = ScrewBody(k, uid, slot.copy(), np.array([0.0, 0.0, 0.0, 1.0]))
            self.screws.append(screw)
            self.pb.resetBasePositionAndOrientation(uid, screw.position.tolist(), screw.orientation.tolist(),
                                                    physicsClientId=self.client)

    def _build_rig(self, sensor_seeds) -> Rig:
        cfg = self.config
        # In the full rig's order: camera k's lens and mount do not depend on which are rendered.
        distortions, errors = draw_rig_errors(cfg.rig_seed, CAMERA_NAMES, cfg.lens_distortion, cfg.mount_error_m,
                                              cfg.mount_error_deg)
        rig = Rig(self.pb, cfg.camera_specs, cfg.width, cfg.height, depth=cfg.depth, color=cfg.color, fps=cfg.fps,
                  seeds=sensor_seeds, distortions=distortions, mount_errors=errors, client=self.client,
                  shadows=cfg.shadows)
        register_panda(rig, self.robot)
        human = self.human
        for uid in human.body_ids:
            rig.register("glove" if uid in human.glove_ids else "human", uid, mover=True)
        for name, part in self.parts.items():
            rig.register(f"part:{name}", part.uid, mover=part.spec.kind != "base")
        for screw in self.screws:
            rig.register("static", screw.uid)
        for material, uids in self.bench.surfaces.items():
            for uid in uids:
                rig.register("static", uid, dropout=DROPOUT.get(material, 0.0))
        return rig

    def _apply_part(self, part: PartBody) -> None:
        self.pb.resetBasePositionAndOrientation(part.uid, part.T_world[:3, 3].tolist(),
                                                list(matrix_to_quat(part.T_world[:3, :3])), physicsClientId=self.client)

    def _show_completion(self, shown: bool) -> None:
        position, q = completion_plate_pose(shown)
        self.pb.resetBasePositionAndOrientation(self.completion_plate, position, q, physicsClientId=self.client)
        self._completion_shown = shown

    # -- what drivers move (the expert's motion primitives, tests, benchmarks)
    def set_part_pose(self, name: str, T_world_part: np.ndarray, state: str | None = None) -> None:
        """Put part `name` at a pose (4x4, world), optionally with a new state."""
        part = self.parts[name]
        if part.spec.kind == "base":
            raise ValueError("the base is fixed in the assembly area")
        if state is not None and state not in PART_STATES:
            raise ValueError(f"part state must be one of {', '.join(PART_STATES)}, got {state!r}")
        part.T_world = np.asarray(T_world_part, float).copy()
        if state is not None:
            part.state = state
        self._apply_part(part)

    def set_screw_pose(self, index: int, T_world_screw: np.ndarray, state: str | None = None) -> None:
        """Put screw `index` at a pose (4x4, world), optionally with a new state."""
        screw = self.screws[index]
        if state is not None and state not in SCREW_STATES:
            raise ValueError(f"screw state must be one of {', '.join(SCREW_STATES)}, got {state!r}")
        screw.position = np.asarray(T_world_screw, float)[:3, 3].copy()
        screw.orientation = np.asarray(matrix_to_quat(np.asarray(T_world_screw)[:3, :3]))
        if state is not None:
            screw.state = state
        self.pb.resetBasePositionAndOrientation(screw.uid, screw.position.tolist(), screw.orientation.tolist(),
                                                physicsClientId=self.client)

    def drive_screw(self, index: int, part: str, site: int, T_world_screw: np.ndarray) -> None:
        """Screw `index` is in at `site` of `part`; with both in, the part is screwed."""
        self.set_screw_pose(index, T_world_screw, "screwed")
        screw, body = self.screws[index], self.parts[part]
        screw.joint, screw.site = part, int(site)
        body.screws_in += 1
        if body.screws_in >= 2:
            body.state = "screwed"

    def call_human(self) -> None:
        """Light the lamp: the human walks in (from the next tick on)."""
        self.lamp_on = True
        set_lamp(self.scene, self.bench, True)
        if self.presence in ("outside", "walking_out"):
            self.presence = "walking_in"

    def answer_call(self) -> None:
        """The call is answered: the lamp goes dark (the human stays)."""
        self.lamp_on = False
        set_lamp(self.scene, self.bench, False)

    def dismiss_human(self) -> None:
        """The human walks out of the cell (the lamp goes dark)."""
        self.lamp_on = False
        set_lamp(self.scene, self.bench, False)
        if self.presence in ("present", "walking_in"):
            self.presence = "walking_out"

    def signal_completion(self) -> None:
        """Show the completion tag for `config.completion_signal_s`."""
        self._completion_until = self.time_s + self.config.completion_signal_s
        self._show_completion(True)

    @property
    def team(self) -> tuple[str, ...]:
        return ("robot", "human") if self.presence == "present" else ("robot",)

    def _walk(self, dt: float) -> None:
        if self.presence not in ("walking_in", "walking_out"):
            return
        goal = np.asarray(HUMAN_WORK if self.presence == "walking_in" else HUMAN_WAIT, float)
        here = self.human.position
        step = goal - here
        distance = float(np.linalg.norm(step[:2]))
        reach = self.config.human_walk_speed_m_s * dt
        if distance <= reach:
            # Arrived: at the bench it faces the robot across it; outside it faces the cell.
            yaw = _yaw_of(HUMAN_WORK, BASE_POSE[:3, 3]) if self.presence == "walking_in" else _yaw_of(HUMAN_WAIT, HUMAN_WORK)
            self.human.stand_at(goal, yaw)
            self.presence = "present" if self.presence == "walking_in" else "outside"
        else:
            self.human.stand_at(here + step * (reach / distance), _yaw_of(here, goal))

    # -- public API
    def static_transforms(self) -> tuple[Transform, ...]:
        """/tf_static: the robot base, and each camera where the rig believes it is."""
        out = [Transform(WORLD_FRAME, PandaArm.BASE_FRAME, self.robot.T_world_base.copy())]
        for name in self.cameras:
            out.append(Transform(WORLD_FRAME, optical_frame(name), self.rig.published_pose(name)))
        return tuple(out)

    @staticmethod
    def tag_layout() -> dict:
        """The parts' tag layout (`config.tag_layout`): what a rig measures, not truth."""
        return tag_layout()

    def run(self, seconds: float, driver: Callable[["AssemblyCell"], None] | None = None) -> Iterator[SimTick]:
        """Yield ticks at cfg.fps for `seconds` of simulated time; `driver(cell)` is
        called at the start of every tick (default: `self.driver`, the task's scripted
        expert team; a test's script)."""
        driver = self.driver if driver is None else driver
        if not seconds >= 0:
            raise ValueError(f"seconds must be >= 0, got {seconds}")
        n = int(round(seconds * self.config.fps))
        if not self._episode_planned and n > 0:
            self._episode_planned = True
            self.lighting.guarantee_switches(self.time_s, self.time_s + n / self.config.fps,
                                             self.config.lighting_switches_per_episode)
        return (self.step(driver) for _ in range(n))

    def step(self, driver: Callable[["AssemblyCell"], None] | None = None) -> SimTick:
        """One tick; `driver(cell)` first (none: the scene stays as it is)."""
        if driver is not None:
            driver(self)
            if hasattr(driver, "truth"):
                self._driving = driver
        tick = self._record()
        self._advance()
        return tick

    def render_reference(self) -> dict[str, tuple]:
        """One bare getCameraImage per camera (the recorder benchmark's reference)."""
        return self.rig.render_reference(self.lighting.at(self.time_s).kwargs())

    # -- world update and truth
    def _advance(self) -> None:
        dt = 1.0 / self.config.fps
        self._walk(dt)
        self.robot.step_fingers()
        self.human.step_fingers()
        if self._completion_shown and self.time_s + dt >= self._completion_until:
            self._show_completion(False)
        q = np.array(self.robot.q)
        self._robot_velocity = (q - self._last_q) * self.config.fps
        self._last_q = q
        self.tick_index += 1
        self.time_s = self.tick_index / self.config.fps

    def _record(self) -> SimTick:
        lighting = self.lighting.at(self.time_s)
        robot = self.robot
        links = robot.link_transforms()
        agents = {"robot": WatchedAgent(np.array([T[:3, 3] for T in links.values()]), ("robot", "gripper")),
                  "human": WatchedAgent(self.human.keypoints(), ("human", "glove"))}
        objects = [(name, f"part:{name}", None) for name in self.parts]
        cameras, cam_truth = self.rig.render(lighting.kwargs(), agents, objects)
        base_inv = invert_transform(robot.T_world_base)
        tf = tuple(Transform(PandaArm.BASE_FRAME, link, base_inv @ T) for link, T in links.items())
        light = {**dataclasses.asdict(lighting), "lamp_on": self.lighting.lamp_on(self.time_s)}
        return SimTick(
            stamp_ns=int(round(self.tick_index * 1e9 / self.config.fps)),
            cameras=cameras, tf=tf, joint_names=PandaArm.JOINT_NAMES,
            joint_positions=tuple(float(q) for q in robot.q),
            joint_velocities=tuple(float(v) for v in self._robot_velocity),
            groundtruth={"cameras": cam_truth, **self.task_truth(), "lighting": light})

    def task_truth(self) -> dict:
        """The parts', screws', team's and agents' ground truth now, and "time_s"."""
        parts = []
        for name, p in self.parts.items():
            position, orientation = p.T_world[:3, 3], matrix_to_quat(p.T_world[:3, :3])
            parts.append({"id": name, "kind": p.spec.kind, "position": position.tolist(),
                          "orientation_xyzw": list(orientation), "T_world_part": p.T_world.tolist(),
                          "state": p.state, "screws_in": p.screws_in})
        screws = [{"id": f"screw_{s.index}", "position": s.position.tolist(),
                   "orientation_xyzw": [float(v) for v in s.orientation], "state": s.state, "joint": s.joint,
                   "site": s.site} for s in self.screws]
        agents = {"robot": {"hand_position": self.robot.tcp_position().tolist()},
                  "human": {"hand_position": self.human.tcp_position().tolist(), "feet": self.human.position.tolist()}}
        team = {"members": list(self.team), "team_id": 3 if self.presence == "present" else 1}
        out = {"parts": parts, "screws": screws}
        if self._driving is not None:  # the task's state: the team, each agent's local state and action
            driven = self._driving.truth()
            for agent, truth in driven["agents"].items():
                agents[agent].update(truth)
            team = {"members": driven["members"], "team_id": driven["team_id"]}
            out["task"] = driven["task"]
        team.update(human_presence=self.presence, lamp_on=self.lamp_on, completion_tag_shown=self._completion_shown)
        return {**out, "team": team, "agents": agents, "time_s": self.time_s}

    def T_world_part(self, name: str) -> np.ndarray:
        return self.parts[name].T_world.copy()

    def T_world_base(self) -> np.ndarray:
        return self.robot.T_world_base.copy()
