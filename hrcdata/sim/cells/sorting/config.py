"""The sorting cell's settings and fixed layout: config knobs, body placement, cameras,
motion style and primitive timing. The task's regions are in `hrcdata.tasks.sorting.regions`.
"""

from __future__ import annotations

import dataclasses

from dataclasses import dataclass

from hrcdata.config import Range, knob
from hrcdata.sim.camera import CameraSpec
from hrcdata.sim.occluders import SCREEN_SIDES, Corridor, can_be_crossed
from hrcdata.sim.rig_config import CAMERA_FAR_M, CAMERA_NEAR_M, RigConfig  # noqa: F401  (RigConfig: re-exported)
from hrcdata.tasks.sorting.regions import BELT_TOP

if False:  # typing only
    from hrcdata.rigs.spec import RigSpec

ROBOT_BASE = (0.0, -0.62, 0.72)
HUMAN_FEET = (0.0, 0.50, 0.0)
ROOM_X, ROOM_Y, ROOM_HEIGHT = (-3.0, 3.0), (-2.1, 2.1), 3.2  # walls and ceiling close it
# D435 colour imager at 640x480: 42° vertical field of view (54° across). Behind each
# agent, high and beside it, looking over its shoulder at the other agent and the belt
# in front of that one (thesis Fig. 6.4): cam_human over the human's left shoulder (its
# right hand works the belt), cam_robot past the robot's base. Both are mounted close
# enough (~1.9 m from the other agent's hands) that an onion there is >= 20 px across
# and a blemish facing the camera >= 6 px. cam_overhead looks straight down on the
# belt (image x along it) with a wider 58° lens (the D435's depth field of view),
# which keeps both agents, heads included, in view.
SIDE_FOV_DEG, OVERHEAD_FOV_DEG = 42.0, 58.0
CAMERA_SPECS = (
    CameraSpec("cam_robot", (-0.55, -1.45, 1.95), (-0.05, 0.20, 1.08), vertical_fov_deg=SIDE_FOV_DEG,
               near=CAMERA_NEAR_M, far=CAMERA_FAR_M, observes=("human",)),
    CameraSpec("cam_human", (0.75, 1.02, 2.05), (-0.12, -0.32, 0.90), vertical_fov_deg=SIDE_FOV_DEG,
               near=CAMERA_NEAR_M, far=CAMERA_FAR_M, observes=("robot",)),
    CameraSpec("cam_overhead", (0.0, 0.0, 2.90), (0.0, 0.0, BELT_TOP), up=(0.0, 1.0, 0.0),
               vertical_fov_deg=OVERHEAD_FOV_DEG, near=CAMERA_NEAR_M, far=CAMERA_FAR_M,
               observes=("robot", "human")),
)
CAMERA_NAMES = tuple(spec.name for spec in CAMERA_SPECS)
# Cameras a passer-by can walk across (those that look partly sideways), and where it
# walks for each: between the camera's mount and the agent in front of it, clear of
# the pedestal, the bins and the agents.
CROSSABLE_CAMERAS = tuple(spec.name for spec in CAMERA_SPECS if can_be_crossed(spec))
PASSERBY_CORRIDORS = {
    "cam_robot": Corridor(x_range=(-2.6, 2.6), y_range=(-1.22, -1.08)),
    "cam_human": Corridor(x_range=(-2.6, 2.6), y_range=(0.92, 1.08)),
}


@dataclass(frozen=True)
class AgentMotion:
    """How one sorter's body moves through the primitives (not part of the task rules)."""

    hand_above_onion: float           # grasp: hand centre above the onion centre
    reach_lean: float                 # torso lean when reaching the belt (human)
    bin_lean: float
    timing: dict                      # primitive segment durations in seconds, before jitter


# The robot's segments are long enough for its joint velocity limits (the inspection
# turns the wrist by 2 rad each way); the arm lags where the IK asks for more.
ROBOT_MOTION = AgentMotion(hand_above_onion=0.0, reach_lean=0.0, bin_lean=0.0, timing=dict(
    lift=0.3, home=1.0, look=0.4, above=0.9, down=0.6, grasp=0.35, up=0.5, to_front=0.9, rotate=2.4,
    place_above=1.0, place_down=0.6, release=0.3, noop=0.4, wait=0.3))
HUMAN_MOTION = AgentMotion(hand_above_onion=0.015, reach_lean=0.5, bin_lean=0.2, timing=dict(
    lift=0.3, home=0.8, look=0.5, above=0.8, down=0.5, grasp=0.3, up=0.4, to_front=0.7, rotate=1.4,
    place_above=0.8, place_down=0.5, release=0.2, noop=0.4, wait=0.3))

AGENT_MOTIONS = {"robot": ROBOT_MOTION, "human": HUMAN_MOTION}


def reach_seconds(timing: dict, jitter: float) -> float:
    """The longest an agent's hand takes from its choice to the grasp: above the onion,
    then down, each segment at its slowest under the timing jitter."""
    return (timing["above"] + timing["down"]) * (1 + jitter)


@dataclass(frozen=True)
class SortingCellConfig(RigConfig):
    """Everything that shapes an episode; every random part is drawn from the cell's seed,
    except the rig's own errors, drawn from `rig_seed`.

    Cameras: D435-like, 640x480 by default (`width`, `height`; smaller images keep
    their fields of view, so onions shrink with them). `color` and `depth` are the
    sensor models (`ColorSensorModel`: noise, exposure, blur, motion blur;
    `DepthSensorModel`: disparity noise, occlusion shadows, flying pixels, range
    fall-off, dropouts); `lens_distortion` scales each camera's lens distortion (0 =
    pinhole). The rig: each camera's mount is off its nominal pose by
    `mount_error_m` and `mount_error_deg` (in directions drawn from `rig_seed`):
    /tf_static publishes the nominal pose, the images come from the true one
    (/groundtruth/cameras); the same rig seed gives the same errors and lenses in
    every episode.

    Within an episode: `lighting_variation` 0 = fixed neutral light; 1 = the full
    seeded range of light direction, colour and coefficients, drifting with
    `lighting_drift_period_s`, and a lamp switched `lighting_switch_rate_per_min`
    times a minute and at least `lighting_switches_per_episode` times per episode; a
    passer-by crosses the side cameras `passerby_rate_per_min` times a minute and at
    least `passerby_crossings_per_episode` times per episode (an episode: one `run`
    or `run_task` call, as the recorder makes), the first guaranteed one stopping for
    `passerby_stop_s` in front of the camera, between it and the agent it faces
    (`occluders.Passerby.stop_spot`, on a step there). `screen_camera` (none by default) gets a board
    hung in front of it that hides `screen_share` of its image from its `screen_side`
    edge: a view of part of the agent only.
    """

    n_onions: int = knob(12, "onions on the belt (what fits on it)", Range(1, 14, integer=True), cli="--onions")
    blemished_fraction: float = knob(0.5, "share of blemished onions", Range(0.0, 1.0))
    belt_speed_m_s: float = knob(0.03, "conveyor belt speed (faster onions leave the reach)", Range(0.0, 0.1),
                                 unit="m/s", cli="--belt-speed")
    timing_jitter: float = knob(0.2, "each primitive segment lasts its nominal time × U(1 − j, 1 + j)",
                                Range(0.0, 0.9, hi_open=True))
    inspection_error_rate: float = knob(0.0, "chance that an inspection gets the wrong verdict (0: the expert "
                                             "never errs)", Range(0.0, 1.0))
    lighting_variation: float = knob(1.0, "0 = fixed light, 1 = full seeded variation", Range(0.0, 1.0))
    lighting_drift_period_s: float = knob(40.0, "period of the slow light drift", Range(0.0, None, lo_open=True),
                                          unit="s")
    lighting_switch_rate_per_min: float = knob(0.5, "lamp switches per minute", Range(0.0), unit="/min")
    lighting_switches_per_episode: int = knob(1, "lamp switches every episode has at least (0 = only the rate's)",
                                              Range(0, 20, integer=True), cli="--lighting-switches")
    passerby_rate_per_min: float = knob(2.0, "people walking past cam_robot / cam_human per minute (0 = never)",
                                        Range(0.0), unit="/min", cli="--passerby-rate")
    passerby_crossings_per_episode: int = knob(1, "passer-by crossings every episode has at least (0 = only the "
                                                  "rate's)", Range(0, 20, integer=True), cli="--passerby-crossings")
    passerby_stop_s: float = knob(15.0, "the first guaranteed passer-by stops this long in front of the camera it "
                                        "crosses, hiding the agent it faces (0 = walks through)", Range(0.0, 60.0),
                                  unit="s", cli="--passerby-stop")
    passerby_cameras: tuple[str, ...] = ("cam_robot", "cam_human")
    passerby_stop_cameras: tuple[str, ...] = ("cam_robot",)  # those a stop may be in front of
    screen_camera: str = knob("", "a camera with a board in front of it that hides part of its view (empty = none)",
                              choices=("", *CAMERA_NAMES))
    screen_side: str = knob("right", "the edge of the screened camera's image the board hides from",
                            choices=SCREEN_SIDES)
    screen_share: float = knob(0.4, "share of the screened camera's image (across from its edge) the board hides",
                               Range(0.0, 1.0))
    shadows: bool = knob(False, "TinyRenderer shadows (slower)")
    cameras: str = knob("all", "the cameras rendered and recorded: all, or a comma list of "
                               + ", ".join(CAMERA_NAMES) + " (extraction reads cam_robot and cam_human only)")

    @property
    def camera_specs(self) -> tuple:
        """The specs of the cameras this cell renders, in the rig's order."""
        if self.cameras == "all":
            return CAMERA_SPECS
        wanted = {c.strip() for c in self.cameras.split(",")}
        return tuple(spec for spec in CAMERA_SPECS if spec.name in wanted)

    @property
    def n_cameras(self) -> int:
        return len(self.camera_specs)

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "passerby_cameras", tuple(self.passerby_cameras))
        object.__setattr__(self, "passerby_stop_cameras", tuple(self.passerby_stop_cameras))
        stray = [c for c in self.passerby_stop_cameras if c not in CROSSABLE_CAMERAS]
        if stray:
            raise ValueError(f"SortingCellConfig: passerby_stop_cameras may name {' and '.join(CROSSABLE_CAMERAS)} "
                             f"only, got {stray}")
        if self.cameras != "all":
            named = [c.strip() for c in self.cameras.split(",") if c.strip()]
            unknown = [c for c in named if c not in CAMERA_NAMES]
            if unknown or not named:
                from hrcdata.config import KnobError
                f = next(f for f in dataclasses.fields(self) if f.name == "cameras")
                raise KnobError(type(self).__name__, f, self.cameras, "all or a comma list of " + ", ".join(CAMERA_NAMES))
        bad = [c for c in self.passerby_cameras if c not in CROSSABLE_CAMERAS]
        if bad:
            raise ValueError(f"SortingCellConfig: passerby_cameras may name {' and '.join(CROSSABLE_CAMERAS)} only, "
                             f"got {bad}")


def sorting_rig(config: SortingCellConfig) -> "RigSpec":
    """The `RigSpec` of the cell as `config` sets it up, written into every recording
    (`hrcdata.rig` metadata record): which camera faces which agent (its spec's
    `observes`), whose blemish verdict each gives (the camera nearest the direction
    from the belt's centre to the agent's eye: an agent's belief is what its own
    viewpoint showed), the Panda's TCP and fingers, the glove, the workspace (the belt's
    length, beyond the bins, to above the inspection poses) and the task's parameters
    (this config's belt speed; each agent's slowest choice-to-grasp under its jitter).
    With the defaults it is `hrcdata/rigs/sorting-cell.yaml` (a test holds them equal)."""
    import numpy as np

    from hrcdata.frames import WORLD_FRAME
    from hrcdata.rigs.spec import AgentRig, CameraRole, RigSpec, Workspace
    from hrcdata.sim.agents import PandaArm
    from hrcdata.tasks.sorting.regions import BELT_X, HUMAN_REGIONS, REGIONS, ROBOT_REGIONS

    centre = np.array([0.0, 0.0, BELT_TOP])

    def direction(p):
        d = np.asarray(p, float) - centre
        return d / np.linalg.norm(d)

    specs = config.camera_specs
    verdict = {agent: max(specs, key=lambda spec: float(direction(spec.eye) @ direction(r.eye))).name
               for agent, r in REGIONS.items()}
    cameras = {spec.name: CameraRole(spec.observes[0] if len(spec.observes) == 1 else None,
                                     tuple(a for a, c in verdict.items() if c == spec.name)) for spec in specs}
    r, h, margin = ROBOT_REGIONS, HUMAN_REGIONS, 0.1
    workspace = Workspace(WORLD_FRAME, (BELT_X[0], r.bin_centre[1] - r.bin_half - margin, r.bin_floor - margin),
                          (BELT_X[1], h.eye[1] + 2 * margin, max(h.in_front[2], r.in_front[2]) + 3 * margin))
    return RigSpec(
        name="sorting-cell", task="sorting", cameras=cameras,
        agents={"robot": AgentRig(hand_frame=PandaArm.LINK_NAMES[PandaArm.TCP_LINK],
                                  gripper_joints=PandaArm.JOINT_NAMES[-2:]),
                "human": AgentRig(hand_label="glove")},
        base_frame=PandaArm.BASE_FRAME, world_frame=WORLD_FRAME, workspace=workspace,
        task_parameters={"belt_speed_m_s": config.belt_speed_m_s,
                         "reach_s": {agent: reach_seconds(m.timing, config.timing_jitter)
                                     for agent, m in AGENT_MOTIONS.items()}})
