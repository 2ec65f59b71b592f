"""The collaborative onion-sorting cell (seed Fig. 6.4) in PyBullet, with exact ground truth.

A conveyor carries onions along +x between a Franka Panda (y < 0, facing +y) and a
kinematic human proxy (y > 0, facing -y), each with a bin for blemished onions at its
side. Both follow the scripted expert of `hrcdata.sorting` through one motion
primitive per abstract action (Noop, Detect, Pick, Inspect, PlaceOnConveyor,
PlaceInBin). Three RGB-D cameras: `cam_robot` behind the robot looking past it at the
human, `cam_human` behind the human looking over its shoulder at the robot,
`cam_overhead` above the belt. Onions are textured meshes (`hrcdata.sim.onions`).

Ground truth is derived from the simulator state every frame, never replayed from a
script. An agent's observed local state: the end-effector location is the last named
region the hand was in (belt, own bin, in front of the face/camera, home; hands in
transit keep the last one), the onion location is where the onion in focus is (on
the belt, or carried: in front / at home with the hand), the prediction is the
agent's current belief (set by what it saw on detection and on inspection), and the
interaction flag says that both agents contend for the belt
(`hrcdata.sorting.is_interaction`): each agent is judged by where it is headed, an
agent between actions by its observed state (`contends_for_belt`), an agent in an
action by that action (a Pick until its onion is grasped and lifted off the belt, a
PlaceOnConveyor until the release). In an interaction the robot yields (Noop) unless
it is already at the belt finishing a grasp; the human's hand then waits above the
belt until the robot's has left (at most HUMAN_GATE_MAX_S), so the two hands never
reach into the belt together. An agent that finds no reachable onion keeps detecting
(looking from home); that contends for nothing, so the other agent works on.

Frames: world z up, metres. /tf_static: world -> panda_link0 (robot base) and world ->
<cam>_color_optical_frame (OpenCV). /tf: panda_link0 -> each Panda link.
Time: tick k has stamp_ns = round(k * 1e9 / fps), starting at 0.

Ground truth of a tick (`SimTick.groundtruth`, JSON-serialisable):
- "cameras": name -> {"T_world_camera": 4x4, "K": 3x3, "width", "height",
  "observes": the agents it is meant to see (cam_robot: human, cam_human: robot,
  cam_overhead: both), "occlusion": share of those agents' keypoints hidden by
  something nearer (passer-by, the other agent, ...), "occlusion_by_agent":
  {agent: share or None when out of view}, "passerby_pixel_fraction"}.
- "objects": per onion {"id", "class": "onion", "blemished", "blemish_direction" (unit
  vector in the onion's frame towards the middle of its blemish, the side it faces;
  None when unblemished), "position", "orientation_xyzw", "status"}; status is on_belt
  | held_by_robot | held_by_human | returned_to_belt (inspected Good, put back) |
  in_robot_bin | in_human_bin.
- "agents": "robot" / "human" -> per frame the MDP step it is in:
  "state" / "state_index": the decision state, i.e. the observed local state at the
  tick its current action started, held unchanged until its next decision (so every
  frame's (state, action) is a valid pair, `hrcdata.sorting.is_valid_action`, and the
  states of consecutive decisions are legal transitions, `next_states`);
  "action" / "action_index" (hrcdata.sorting order): the action being executed;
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
import shutil
import tempfile
from dataclasses import dataclass, field
from typing import Callable, Iterator

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.geometry import invert_transform, quat_to_matrix
from hrcdata.frames import optical_frame  # the frame_id the recorder gives the images
from hrcdata.sim.bullet import connect_direct, pybullet
from hrcdata.sim.agents import HumanProxy, PandaArm, smoothstep
from hrcdata.sim.camera import (CameraModel, CameraSpec, DepthDegrader, DepthSensorModel, LightingSchedule,
                                make_camera_model)
from hrcdata.sim.onions import OnionShape, create_onion_body, make_onion_shape
from hrcdata.tasks.sorting import (ACTIONS, Action, Eef, LocalState, Onion, Prediction, contends_for_belt,
                             expert_policy)
from hrcdata.types import RenderedCamera, SimTick, Transform

CAMERA_NAMES = ("cam_robot", "cam_human", "cam_overhead")

# ----------------------------------------------------------------------------- layout
BELT_X = (-1.0, 1.0)
BELT_Y = (-0.2, 0.2)
BELT_TOP = 0.80
ROBOT_BASE = (0.0, -0.62, 0.72)
HUMAN_FEET = (0.0, 0.50, 0.0)
REGION_RADIUS = 0.07  # metres around the home / in-front poses
HUMAN_GATE_MAX_S = 5.0  # longest the human's hand waits above the belt for the robot's to leave
CAMERA_NEAR_M, CAMERA_FAR_M = 0.1, 6.0
# Behind each agent, high and beside it, looking over its shoulder at the other agent
# and the belt in front of that one (seed Fig. 6.4): cam_human over the human's left
# shoulder (its right hand works the belt), cam_robot past the robot's base; and
# straight down on the belt (image x along the belt). With the 48° default field of
# view an onion is ~12 px across at 320x240 (~9 px at the former 58°), and both
# agents stay in view.
CAMERA_SPECS = (
    CameraSpec("cam_robot", (-0.95, -1.20, 2.05), (0.0, 0.30, 1.00), near=CAMERA_NEAR_M, far=CAMERA_FAR_M),
    CameraSpec("cam_human", (0.95, 0.95, 2.15), (-0.05, -0.40, 1.00), near=CAMERA_NEAR_M, far=CAMERA_FAR_M),
    CameraSpec("cam_overhead", (0.0, 0.0, 2.70), (0.0, 0.0, BELT_TOP), up=(0.0, 1.0, 0.0), near=CAMERA_NEAR_M,
               far=CAMERA_FAR_M),
)


@dataclass(frozen=True)
class AgentLayout:
    """Where one sorter's named regions and poses are (world frame)."""

    name: str
    home: tuple[float, float, float]
    in_front: tuple[float, float, float]
    bin_centre: tuple[float, float]
    bin_half: float
    bin_floor: float
    bin_top: float
    pick_x: tuple[float, float]       # belt window the hand reaches (x)
    zone_y: tuple[float, float]       # belt half this agent sorts from (y)
    place_y: float                    # where good onions go back (y)
    hand_above_onion: float           # grasp: hand centre above the onion centre
    belt_region_height: float         # hand below BELT_TOP + this over the belt = OnConveyor
    bin_region_height: float          # hand below bin_top + this over the bin = InBin
    eye: tuple[float, float, float]   # where the agent looks from when it detects
    reach_lean: float                 # torso lean when reaching the belt (human)
    bin_lean: float


ROBOT_LAYOUT = AgentLayout(
    name="robot", home=(0.0, -0.36, 1.10), in_front=(0.05, -0.40, 1.28), bin_centre=(0.45, -0.62), bin_half=0.13,
    bin_floor=0.55, bin_top=0.70, pick_x=(-0.30, 0.30), zone_y=(-0.14, 0.05), place_y=-0.08, hand_above_onion=0.0,
    belt_region_height=0.07, bin_region_height=0.08, eye=(0.0, -0.55, 1.7), reach_lean=0.0, bin_lean=0.0)
HUMAN_LAYOUT = AgentLayout(
    name="human", home=(-0.22, 0.28, 1.05), in_front=(-0.08, 0.22, 1.40), bin_centre=(-0.50, 0.42), bin_half=0.13,
    bin_floor=0.70, bin_top=0.85, pick_x=(-0.36, 0.20), zone_y=(-0.05, 0.14), place_y=0.08, hand_above_onion=0.03,
    belt_region_height=0.15, bin_region_height=0.12, eye=(0.0, 0.45, 1.6), reach_lean=0.5, bin_lean=0.2)

# Primitive segment durations in seconds, before the seeded timing jitter.
ROBOT_TIMING = dict(lift=0.3, home=1.0, look=0.4, above=0.9, down=0.6, grasp=0.3, up=0.5, to_front=0.9, rotate=1.6,
                    place_above=1.0, place_down=0.6, release=0.2, noop=0.4, wait=0.3)
HUMAN_TIMING = dict(lift=0.3, home=0.8, look=0.5, above=0.8, down=0.5, grasp=0.3, up=0.4, to_front=0.7, rotate=1.4,
                    place_above=0.8, place_down=0.5, release=0.2, noop=0.4, wait=0.3)


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class SortingCellConfig:
    """Everything that shapes an episode; every random part is drawn from the cell's seed.

    width, height, fps: camera image size and the tick rate (one render per tick).
    n_onions, blemished_fraction: the batch on the belt. belt_speed_m_s: belt speed.
    timing_jitter: each primitive segment lasts its nominal time × U(1 - j, 1 + j).
    inspection_error_rate: chance that an inspection gets the wrong verdict (0: the
        expert never errs).
    depth: the depth sensor's degradation (noise ∝ z², edge/dark/speckle holes).
    lighting_variation: 0 = fixed neutral light; 1 = full seeded range of light
        direction, colour and coefficients, drifting with `lighting_drift_period_s` and
        switched (ambient steps) `lighting_switch_rate_per_min` times a minute.
    passerby_rate_per_min: how often a person walks between a camera in
        `passerby_cameras` and the agents (0 = never).
    vertical_fov_deg: camera field of view (all three cameras). A narrower view renders
        more pixels of geometry, so a frame costs a little more (48° vs 58°: ~+15%).
    shadows: TinyRenderer shadows (slower).
    """

    width: int = 320
    height: int = 240
    fps: float = 10.0
    n_onions: int = 12
    blemished_fraction: float = 0.5
    belt_speed_m_s: float = 0.03
    timing_jitter: float = 0.2
    inspection_error_rate: float = 0.0
    depth: DepthSensorModel = field(default_factory=DepthSensorModel)
    lighting_variation: float = 1.0
    lighting_drift_period_s: float = 40.0
    lighting_switch_rate_per_min: float = 0.5
    passerby_rate_per_min: float = 2.0
    passerby_cameras: tuple[str, ...] = ("cam_robot", "cam_human")
    vertical_fov_deg: float = 48.0
    shadows: bool = False

    def __post_init__(self):
        def need(ok: bool, what: str):
            if not ok:
                raise ValueError(f"SortingCellConfig: {what}")

        need(isinstance(self.width, int) and isinstance(self.height, int) and 8 <= self.width <= 4096
             and 8 <= self.height <= 4096, f"width and height must be ints in [8, 4096], got {self.width}x{self.height}")
        need(0.5 <= self.fps <= 120, f"fps must be in [0.5, 120], got {self.fps}")
        need(isinstance(self.n_onions, int) and 1 <= self.n_onions <= 14,
             f"n_onions must be an int in [1, 14] (what fits on the belt), got {self.n_onions}")
        need(0.0 <= self.blemished_fraction <= 1.0, f"blemished_fraction must be in [0, 1], got {self.blemished_fraction}")
        need(0.0 <= self.belt_speed_m_s <= 0.1,
             f"belt_speed_m_s must be in [0, 0.1] (faster onions leave the reach), got {self.belt_speed_m_s}")
        need(0.0 <= self.timing_jitter < 0.9, f"timing_jitter must be in [0, 0.9), got {self.timing_jitter}")
        need(0.0 <= self.inspection_error_rate <= 1.0,
             f"inspection_error_rate must be in [0, 1], got {self.inspection_error_rate}")
        need(isinstance(self.depth, DepthSensorModel), "depth must be a DepthSensorModel")
        need(self.depth.max_range_m < CAMERA_FAR_M,
             f"depth.max_range_m must be below the cameras' far plane ({CAMERA_FAR_M} m), got {self.depth.max_range_m}")
        need(0.0 <= self.lighting_variation <= 1.0, f"lighting_variation must be in [0, 1], got {self.lighting_variation}")
        need(self.lighting_drift_period_s > 0, f"lighting_drift_period_s must be > 0, got {self.lighting_drift_period_s}")
        need(self.lighting_switch_rate_per_min >= 0, "lighting_switch_rate_per_min must be >= 0")
        need(self.passerby_rate_per_min >= 0, f"passerby_rate_per_min must be >= 0, got {self.passerby_rate_per_min}")
        object.__setattr__(self, "passerby_cameras", tuple(self.passerby_cameras))
        bad = [c for c in self.passerby_cameras if c not in ("cam_robot", "cam_human")]
        need(not bad, f"passerby_cameras may name cam_robot and cam_human only, got {bad}")
        need(20.0 <= self.vertical_fov_deg <= 120.0, f"vertical_fov_deg must be in [20, 120], got {self.vertical_fov_deg}")


# ----------------------------------------------------------------------------- onions
@dataclass
class OnionBody:
    index: int
    shape: OnionShape
    uid: int
    position: np.ndarray
    orientation: np.ndarray  # xyzw
    status: str = "on_belt"  # on_belt | held_by_<agent> | returned_to_belt | in_<agent>_bin
    fall_velocity: float = 0.0
    fall_floor: float | None = None

    @property
    def id(self) -> str:
        return f"onion_{self.index:02d}"

    def rest_height(self) -> float:
        """Height of the centre above the surface it lies on, in its current orientation."""
        R = quat_to_matrix(self.orientation)
        return float(-(self.shape.vertices @ R[2]).min())

    def extent_above_centre(self) -> float:
        R = quat_to_matrix(self.orientation)
        return float((self.shape.vertices @ R[2]).max())


# ----------------------------------------------------------------------------- primitives
@dataclass
class Segment:
    """Move the hand to a pose (a fixed vector or a function of the cell) in n ticks."""

    n_ticks: int
    target: Callable[[], np.ndarray] | np.ndarray
    on_end: Callable[[], None] | None = None
    release_into: int | None = None  # Eef region: release the held onion on entering it
    hold_while: Callable[[], bool] | None = None  # not started while this holds (the hand waits)
    start: np.ndarray | None = None
    tick: int = 0

    def pose_now(self) -> np.ndarray:
        return np.asarray(self.target() if callable(self.target) else self.target, float)


@dataclass
class Primitive:
    action: int
    segments: list[Segment]
    decision_id: int
    segment: int = 0

    @property
    def done(self) -> bool:
        return self.segment >= len(self.segments)


class Sorter:
    """One agent: body, named regions, memory (focus, belief, grasp) and its primitive."""

    def __init__(self, name: str, body, layout: AgentLayout, timing: dict, rng: np.random.Generator):
        self.name, self.body, self.layout, self.timing, self.rng = name, body, layout, timing, rng
        self.eef_region = int(Eef.AtHome)
        self.focus: OnionBody | None = None
        self.prediction = int(Prediction.Unknown)
        self.held = False
        self.hand_to_onion = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))  # onion pose in the hand frame
        self.pose = np.array([*layout.home, 0.0, 0.0, 0.0])
        self.primitive: Primitive | None = None
        self.decisions = 0
        # The local state at the start of the current action (the MDP's decision state).
        self.decision_state = LocalState(int(Onion.Unknown), self.eef_region, int(Prediction.Unknown), 0)
        self.decided_this_tick = False
        self.interrupted_this_tick = False

    # -- ground truth from the simulator state
    def local_state(self) -> LocalState:
        if self.focus is None:
            onion = Onion.Unknown
        elif self.held:
            onion = {int(Eef.InFront): Onion.InFront, int(Eef.AtHome): Onion.AtHome}.get(self.eef_region, Onion.OnConveyor)
        else:
            onion = Onion.OnConveyor
        return LocalState(int(onion), self.eef_region, self.prediction, 0)

    def hand_over_belt(self) -> bool:
        """The hand is physically in the belt region now (not the last-region memory)."""
        p = self.body.tcp_position()
        return (BELT_X[0] <= p[0] <= BELT_X[1] and BELT_Y[0] <= p[1] <= BELT_Y[1]
                and p[2] < BELT_TOP + self.layout.belt_region_height)

    def update_region(self):
        lay = self.layout
        p = self.body.tcp_position()
        bx, by = lay.bin_centre
        if abs(p[0] - bx) < lay.bin_half + 0.02 and abs(p[1] - by) < lay.bin_half + 0.02 and p[2] < lay.bin_top + lay.bin_region_height:
            self.eef_region = int(Eef.InBin)
        elif BELT_X[0] <= p[0] <= BELT_X[1] and BELT_Y[0] <= p[1] <= BELT_Y[1] and p[2] < BELT_TOP + lay.belt_region_height:
            self.eef_region = int(Eef.OnConveyor)
        elif np.linalg.norm(p - lay.in_front) < REGION_RADIUS:
            self.eef_region = int(Eef.InFront)
        elif np.linalg.norm(p - lay.home) < REGION_RADIUS:
            self.eef_region = int(Eef.AtHome)

    def ticks(self, key: str, fps: float, jitter: float) -> int:
        factor = self.rng.uniform(1.0 - jitter, 1.0 + jitter) if jitter > 0 else 1.0
        return max(1, int(round(self.timing[key] * factor * fps)))


# ----------------------------------------------------------------------------- the cell
class SortingCell:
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
        self._depth_seeds = dict(zip(CAMERA_NAMES, streams[1:4]))
        rng_passerby = np.random.default_rng(streams[4])
        self._rng_task = np.random.default_rng(streams[5])
        self.lighting = LightingSchedule(config.lighting_variation, config.lighting_drift_period_s,
                                         config.lighting_switch_rate_per_min, streams[6])
        self._tmpdir = tempfile.mkdtemp(prefix="hrcdata_sorting_cell_")
        self.pb = connect_direct()
        self.client = self.pb._client
        self._closed = False
        try:
            self._build_scene()
            self._build_onions()
            self._plan_passerby(rng_passerby)
            self.cameras = self._build_cameras()
            self._degraders = {name: DepthDegrader(config.depth, config.height, config.width, self._depth_seeds[name],
                                                   fx=self.cameras[name].intrinsics.fx) for name in CAMERA_NAMES}
            # Body id -> agent lookup tables for the segmentation mask (index = uid + 1, -1 = background).
            n_ids = self.pb.getNumBodies() + 1
            self._agent_id_table = {}
            for s in (self.robot, self.human):
                table = np.zeros(n_ids + 1, dtype=bool)
                table[np.asarray(s.body.body_ids) + 1] = True
                self._agent_id_table[s.name] = table
        except Exception:
            self.close()
            raise
        self.tick_index = 0
        self.time_s = 0.0
        self._last_q = np.array(self.robot.body.q)
        self._last_render_kwargs: dict[str, dict] = {}

    # -- lifecycle
    def close(self):
        if not self._closed:
            self._closed = True
            try:
                self.pb.disconnect()
            except Exception:
                pass
            shutil.rmtree(self._tmpdir, ignore_errors=True)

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
    def _box(self, half, position, color, collision=False) -> int:
        pb = self.pb
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=color, specularColor=[0.05] * 3)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half) if collision else -1
        return pb.createMultiBody(0, col, vis, position)

    def _build_scene(self):
        pb = self.pb
        self._box([3.0, 3.0, 0.01], [0, 0, -0.01], [0.55, 0.55, 0.52, 1])           # floor
        for y in (-2.3, 2.3):                                                          # walls behind the agents
            self._box([3.0, 0.02, 1.5], [0, y, 1.5], [0.80, 0.80, 0.76, 1])
        # Conveyor: frame, legs, rollers and the belt surface.
        self._box([1.05, 0.22, 0.04], [0, 0, 0.74], [0.45, 0.47, 0.50, 1])
        for x in (-0.95, 0.95):
            for y in (-0.18, 0.18):
                self._box([0.025, 0.025, 0.35], [x, y, 0.35], [0.40, 0.42, 0.45, 1])
        roller = pb.createVisualShape(pb.GEOM_CYLINDER, radius=0.04, length=0.44, rgbaColor=[0.3, 0.3, 0.32, 1])
        for x in BELT_X:
            pb.createMultiBody(0, -1, roller, [x, 0, 0.76], pb.getQuaternionFromEuler([np.pi / 2, 0, 0]))
        self.belt_uid = self._box([1.0, 0.2, 0.01], [0, 0, BELT_TOP - 0.01], [0.22, 0.30, 0.24, 1], collision=True)
        # Robot pedestal and the Panda.
        self._box([0.16, 0.16, 0.36], [ROBOT_BASE[0], ROBOT_BASE[1], 0.36], [0.30, 0.30, 0.34, 1])
        robot_arm = PandaArm(pb, self.client, ROBOT_BASE, base_yaw=np.pi / 2, workdir=self._tmpdir)
        human_body = HumanProxy(pb, self.client, HUMAN_FEET, facing_yaw=-np.pi / 2)
        # Bins (open boxes) on stands beside each agent.
        self.bin_uids = {}
        for lay, color in ((ROBOT_LAYOUT, [0.15, 0.25, 0.55, 1]), (HUMAN_LAYOUT, [0.20, 0.45, 0.25, 1])):
            bx, by = lay.bin_centre
            h = lay.bin_half
            wall_h = (lay.bin_top - lay.bin_floor) / 2
            zc = lay.bin_floor + wall_h
            ids = [self._box([h, h, 0.005], [bx, by, lay.bin_floor], color)]
            for dx, dy, half in ((h, 0, [0.005, h, wall_h]), (-h, 0, [0.005, h, wall_h]),
                                 (0, h, [h, 0.005, wall_h]), (0, -h, [h, 0.005, wall_h])):
                ids.append(self._box(half, [bx + dx, by + dy, zc], color))
            ids.append(self._box([0.05, 0.05, lay.bin_floor / 2], [bx, by, lay.bin_floor / 2], [0.35, 0.35, 0.35, 1]))
            self.bin_uids[lay.name] = tuple(ids)
        jitter_rng = self._rng_task
        self.robot = Sorter("robot", robot_arm, ROBOT_LAYOUT, ROBOT_TIMING, np.random.default_rng(jitter_rng.integers(2**63)))
        self.human = Sorter("human", human_body, HUMAN_LAYOUT, HUMAN_TIMING, np.random.default_rng(jitter_rng.integers(2**63)))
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

    def _plan_passerby(self, rng: np.random.Generator):
        pb = self.pb
        shirt = [*rng.uniform(0.1, 0.9, size=3), 1.0]
        body_vis = pb.createVisualShape(pb.GEOM_CAPSULE, radius=0.19, length=1.2, rgbaColor=shirt)
        head_vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.11, rgbaColor=[0.8, 0.65, 0.5, 1])
        self.passerby_uid = pb.createMultiBody(0, -1, body_vis, [30, 30, -10])
        self.passerby_head_uid = pb.createMultiBody(0, -1, head_vis, [30, 30, -10])
        self._passerby_walks = []
        rate = self.config.passerby_rate_per_min / 60.0
        t = 0.0
        cams = self.config.passerby_cameras
        while rate > 0 and cams:
            t += rng.exponential(1.0 / rate)
            if t > 3600.0:
                break
            speed = rng.uniform(0.9, 1.4)
            distance = rng.uniform(0.45, 1.2)
            # Walk across the whole view at that distance (half the view is ~0.8 m per metre).
            walk = dict(camera=cams[rng.integers(len(cams))], start=t, speed=speed, distance=distance,
                        direction=float(rng.choice([-1.0, 1.0])), half_length=0.8 * distance + 0.45)
            walk["end"] = t + 2 * walk["half_length"] / speed
            self._passerby_walks.append(walk)
            t = walk["end"]

    def _build_cameras(self) -> dict[str, CameraModel]:
        cfg = self.config
        specs = [dataclasses.replace(spec, vertical_fov_deg=cfg.vertical_fov_deg) for spec in CAMERA_SPECS]
        return {s.name: make_camera_model(self.pb, s, cfg.width, cfg.height, self.client) for s in specs}

    # -- public API
    def static_transforms(self) -> tuple[Transform, ...]:
        out = [Transform("world", PandaArm.BASE_FRAME, self.robot.body.T_world_base.copy())]
        for name, cam in self.cameras.items():
            out.append(Transform("world", optical_frame(name), cam.T_world_camera.copy()))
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
            self._place_passerby(0.0)
        truth = self._task_truth()
        self._advance()
        return truth

    def render_reference(self) -> dict[str, tuple]:
        """One bare getCameraImage per camera with this cell's size, renderer, flags,
        matrices and light: the cost reference for the recorder's benchmark."""
        out = {}
        for name, cam in self.cameras.items():
            kwargs = self._last_render_kwargs.get(name) or self._render_kwargs(self.lighting.at(self.time_s))
            out[name] = self.pb.getCameraImage(cam.width, cam.height, cam.view_matrix, cam.projection_matrix, **kwargs)
        return out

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

    @staticmethod
    def _contends(s: Sorter) -> bool:
        """Whether the agent is headed into the belt (`hrcdata.sorting.contends_for_belt`).

        Between actions (and while yielding in Noop) that is read from its observed state.
        During an action it is the action that says where the hand goes: a Pick contends
        until the onion is grasped and lifted off the belt, a PlaceOnConveyor until the
        onion is released; Detect, Inspect and PlaceInBin never do. (The observed state
        alone would mislead: a hand carrying a Good onion to the front for inspection is
        observed InFront/Good, yet is not about to put it back.)
        """
        prim = s.primitive
        if prim is None or prim.done or prim.action == Action.Noop:
            return contends_for_belt(s.local_state())
        if prim.action == Action.Pick:
            return not s.held or s.hand_over_belt()
        if prim.action == Action.PlaceOnConveyor:
            return s.held
        return False

    def _interaction(self) -> int:
        return int(self._contends(self.robot) and self._contends(self.human))

    def _decide(self):
        # The human first: it has priority, and its new action is what the robot yields to.
        for sorter in (self.human, self.robot):
            sorter.decided_this_tick = False
            current = sorter.primitive
            state = sorter.local_state().with_interaction(self._interaction())
            # The robot yields to the human: an interaction cuts its primitive short, except
            # mid-grasp at the belt (onion and gripper on the conveyor), where finishing the
            # pick is what clears the shared region (the human's hand waits, `_belt_gate`).
            mid_grasp = state.onion == Onion.OnConveyor and state.eef == Eef.OnConveyor
            preempt = (sorter is self.robot and state.interaction and current is not None and not current.done
                       and current.action != Action.Noop and not mid_grasp)
            sorter.interrupted_this_tick = bool(preempt)
            if current is None or current.done or preempt:
                action = expert_policy(state, sorter.name)
                sorter.decision_state = state
                sorter.primitive = self._make_primitive(sorter, action)
                sorter.decided_this_tick = True

    def _make_primitive(self, s: Sorter, action: int) -> Primitive:
        cfg = self.config
        fps, j = cfg.fps, cfg.timing_jitter
        lay = s.layout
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

            def lead():
                # Where the hand grasps: the robot's TCP at the onion's centre; the human's
                # palm on top of it. Re-evaluated every tick, so the hand follows the belt.
                above = onion.extent_above_centre() + lay.hand_above_onion if lay.hand_above_onion > 0 else 0.0
                return onion.position + [0.0, 0.0, above]

            segs.append(Segment(T("above"), lambda: np.array([*(lead() + [0, 0, 0.15]), 0, 0, lay.reach_lean])))
            segs.append(Segment(T("down"), lambda: np.array([*lead(), 0, 0, lay.reach_lean]),
                                hold_while=self._belt_gate(s)))
            segs.append(Segment(T("grasp"), lambda: np.array([*lead(), 0, 0, lay.reach_lean]), on_end=lambda: self._grasp(s)))
            segs.append(Segment(T("up"), lambda: np.array([*(s.pose[:3] * [1, 1, 0] + [0, 0, BELT_TOP + 0.25]), 0, 0, lay.reach_lean / 2])))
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
            spot = np.array([x, lay.place_y, 0.0])

            def place_height():
                return BELT_TOP + self._held_centre_to_bottom(s) + 0.003 + self._hand_above_held(s)

            segs.append(Segment(T("place_above"), lambda: np.array([spot[0], spot[1], place_height() + 0.15, 0, 0, lay.reach_lean])))
            segs.append(Segment(T("place_down"), lambda: np.array([spot[0], spot[1], place_height(), 0, 0, lay.reach_lean]),
                                release_into=int(Eef.OnConveyor), hold_while=self._belt_gate(s)))
            segs.append(Segment(T("release"), lambda: s.pose.copy(), on_end=lambda: self._release(s, "belt")))
        elif action == Action.PlaceInBin:
            bx, by = lay.bin_centre
            drop = lay.bin_top + lay.bin_region_height - 0.04
            segs.append(Segment(T("place_above"), np.array([bx, by, drop + 0.2, 0, 0, lay.bin_lean])))
            segs.append(Segment(T("place_down"), np.array([bx, by, drop, 0, 0, lay.bin_lean]), release_into=int(Eef.InBin)))
            segs.append(Segment(T("release"), lambda: s.pose.copy(), on_end=lambda: self._release(s, "bin")))
        else:
            raise ValueError(f"unknown action {action}")
        return Primitive(int(action), segs, s.decisions)

    def _belt_gate(self, s: Sorter) -> Callable[[], bool] | None:
        """The human's hand waits above the belt while the robot's hand is down on it.

        The robot yields to the human in an interaction, except when it is already at
        the belt finishing a grasp (see `_decide`); the human then waits for the robot's
        hand to leave, so the two never reach into the belt at once. The wait is capped
        (HUMAN_GATE_MAX_S) so that no state can hold the human forever.
        """
        if s is not self.human:
            return None
        waited = [0]
        limit = int(round(HUMAN_GATE_MAX_S * self.config.fps))

        def robot_at_belt() -> bool:
            waited[0] += 1
            return waited[0] <= limit and self.robot.hand_over_belt()

        return robot_at_belt

    # -- events
    def _finish_detect(self, s: Sorter):
        onion = self._choose_onion(s)
        if onion is None:
            # Nothing reachable yet: keep looking (the action stays Detect).
            s.primitive.segments.append(Segment(s.ticks("wait", self.config.fps, 0.0), s.pose.copy(),
                                                on_end=lambda: self._finish_detect(s)))
            return
        s.focus = onion
        s.prediction = int(Prediction.Bad if self._blemish_visible(onion, s.layout.eye) else Prediction.Good)

    def _choose_onion(self, s: Sorter) -> OnionBody | None:
        lay, v = s.layout, self.config.belt_speed_m_s
        other = self.human if s is self.robot else self.robot
        reach_time = (s.timing["above"] + s.timing["down"]) * (1 + self.config.timing_jitter)
        best = None
        for o in self.onions:
            if o.status != "on_belt" or o is other.focus:
                continue
            if not lay.zone_y[0] <= o.position[1] <= lay.zone_y[1]:
                continue
            x_at_grasp = o.position[0] + v * reach_time
            latest = o.position[0] + v * (reach_time + 2.5)  # and time to wait out an interaction
            if x_at_grasp < lay.pick_x[0] or latest > lay.pick_x[1]:
                continue
            if best is None or o.position[0] > best.position[0]:
                best = o
        return best

    def _blemish_visible(self, onion: OnionBody, eye) -> bool:
        if not onion.shape.blemished:
            return False
        d = quat_to_matrix(onion.orientation) @ np.asarray(onion.shape.blemish_direction)
        to_eye = np.asarray(eye) - onion.position
        return float(d @ (to_eye / np.linalg.norm(to_eye))) > 0.3

    def _finish_inspect(self, s: Sorter):
        truth = s.focus.shape.blemished
        if self.config.inspection_error_rate > 0 and self._inspect_rng.random() < self.config.inspection_error_rate:
            truth = not truth
        s.prediction = int(Prediction.Bad if truth else Prediction.Good)

    def _grasp(self, s: Sorter):
        onion = s.focus
        s.body.set_gripper(True)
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

    def _release(self, s: Sorter, where: str):
        if not s.held:
            return
        onion = s.focus
        s.held = False
        s.body.set_gripper(False)
        if where == "belt":
            onion.status = "returned_to_belt"
            onion.position[2] = BELT_TOP + onion.rest_height()
        else:
            onion.status = f"in_{s.name}_bin"
            onion.fall_floor = s.layout.bin_floor + onion.rest_height()
            onion.fall_velocity = 0.0
        self._apply_onion(onion)
        s.focus = None
        s.prediction = int(Prediction.Unknown)

    # -- world update
    def _advance(self):
        dt = 1.0 / self.config.fps
        v = self.config.belt_speed_m_s
        for o in self.onions:
            moved = False
            if o.status in ("on_belt", "returned_to_belt") and v > 0:
                o.position[0] += v * dt
                if o.position[0] > BELT_X[1] - 0.04:
                    if any(o is s.focus for s in (self.robot, self.human)):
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
            self._advance_primitive(s)
        for s in (self.human, self.robot):
            if s.held:
                position, orientation = self.pb.multiplyTransforms(*s.body.hand_pose(), *s.hand_to_onion)
                s.focus.position, s.focus.orientation = np.array(position), np.array(orientation)
                self._apply_onion(s.focus)
        self._place_passerby(self.time_s + dt)
        q = np.array(self.robot.body.q)
        self._robot_velocity = (q - self._last_q) * self.config.fps
        self._last_q = q
        self.tick_index += 1
        self.time_s = self.tick_index / self.config.fps

    def _advance_primitive(self, s: Sorter):
        prim = s.primitive
        if prim is None or prim.done:
            return
        seg = prim.segments[prim.segment]
        if seg.start is None:
            if seg.hold_while is not None and seg.hold_while():
                return
            seg.start = s.pose.copy()
        seg.tick += 1
        w = smoothstep(seg.tick / seg.n_ticks)
        s.pose = seg.start + (seg.pose_now() - seg.start) * w
        s.body.set_pose(s.pose)
        s.update_region()
        if seg.release_into is not None and s.held and s.eef_region == seg.release_into:
            self._release(s, "belt" if seg.release_into == Eef.OnConveyor else "bin")
        if seg.tick >= seg.n_ticks:
            prim.segment += 1
            if seg.on_end is not None:
                seg.on_end()

    def _place_passerby(self, t: float):
        pos = np.array([30.0, 30.0, -10.0])
        for walk in self._passerby_walks:
            if walk["start"] <= t <= walk["end"]:
                spec = self.cameras[walk["camera"]].spec
                eye, target = np.array(spec.eye), np.array(spec.target)
                f = (target - eye) * [1, 1, 0]
                f /= np.linalg.norm(f)
                lateral = np.array([-f[1], f[0], 0.0])
                along = walk["direction"] * (-walk["half_length"] + walk["speed"] * (t - walk["start"]))
                pos = eye * [1, 1, 0] + f * walk["distance"] + lateral * along + [0, 0, 0.79]
                break
            if walk["start"] > t:
                break
        self.pb.resetBasePositionAndOrientation(self.passerby_uid, pos.tolist(), [0, 0, 0, 1])
        self.pb.resetBasePositionAndOrientation(self.passerby_head_uid, (pos + [0, 0, 0.92]).tolist(), [0, 0, 0, 1])
        self._passerby_position = pos

    # -- rendering and ground truth
    def _render_kwargs(self, lighting) -> dict:
        return dict(renderer=pybullet.ER_TINY_RENDERER, shadow=int(self.config.shadows), **lighting.kwargs())

    def _record(self) -> SimTick:
        if self.tick_index == 0:
            self._place_passerby(0.0)
            self._robot_velocity = np.zeros_like(self._last_q)
        lighting = self.lighting.at(self.time_s)
        kwargs = self._render_kwargs(lighting)
        cameras, cam_truth = {}, {}
        agents_points = {"robot": self.robot.body.keypoints(), "human": self.human.body.keypoints()}
        observes = {"cam_robot": ("human",), "cam_human": ("robot",), "cam_overhead": ("robot", "human")}
        for name, cam in self.cameras.items():
            self._last_render_kwargs[name] = kwargs
            _, _, rgba, depth_buffer, seg = self.pb.getCameraImage(cam.width, cam.height, cam.view_matrix,
                                                                   cam.projection_matrix, **kwargs)
            # cv2's RGBA -> RGB is ~40x faster than a numpy strided copy.
            color = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4), cv2.COLOR_RGBA2RGB)
            depth_buffer = np.asarray(depth_buffer, dtype=np.float32).reshape(cam.height, cam.width)
            seg = np.asarray(seg).reshape(cam.height, cam.width)
            # Metric depth; nothing rendered (d = 1) reads `far`, beyond the sensor's range.
            near, far = np.float32(cam.spec.near), np.float32(cam.spec.far)
            z = (far * near) / (far - (far - near) * depth_buffer)
            depth_mm = self._degraders[name](z, color)
            cameras[name] = RenderedCamera(name, color, depth_mm, cam.intrinsics, cam.T_world_camera.copy())
            by_agent = {a: self._occluded_fraction(cam, z, seg, agents_points[a], self._agent_id_table[a]) for a in agents_points}
            seen = [by_agent[a] for a in observes[name] if by_agent[a] is not None]
            passerby_px = int(np.count_nonzero((seg == self.passerby_uid) | (seg == self.passerby_head_uid)))
            cam_truth[name] = {
                "T_world_camera": cam.T_world_camera.tolist(), "K": cam.intrinsics.K.tolist(),
                "width": cam.width, "height": cam.height,
                "occlusion": float(np.mean(seen)) if seen else 0.0,
                "occlusion_by_agent": by_agent, "observes": list(observes[name]),
                "passerby_pixel_fraction": passerby_px / float(cam.width * cam.height),
            }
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

    @staticmethod
    def _occluded_fraction(cam: CameraModel, z: np.ndarray, seg: np.ndarray, points: np.ndarray,
                           is_agent_body: np.ndarray) -> float | None:
        """Share of the agent's keypoints in view that something else hides (None: none in view).

        A keypoint is hidden when the pixel it projects to shows another body that is
        more than 3 cm nearer than the keypoint.
        """
        p_cam = (points - cam.T_world_camera[:3, 3]) @ cam.T_world_camera[:3, :3]
        in_front = p_cam[:, 2] > cam.spec.near
        if not in_front.any():
            return None
        uv = cam.intrinsics.project(p_cam[in_front])
        u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        inside = (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        if not inside.any():
            return None
        u, v, depth = u[inside], v[inside], p_cam[in_front][inside, 2]
        seen_ids = seg[v, u]
        nearer = z[v, u] < depth - 0.03  # the background reads the far plane
        hidden = nearer & ~is_agent_body[seen_ids + 1]
        return float(np.count_nonzero(hidden)) / len(hidden)
