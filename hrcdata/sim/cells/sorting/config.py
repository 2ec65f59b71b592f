"""The sorting cell's settings and fixed layout: config knobs, body placement, cameras,
motion style and primitive timing. The task's regions are in `hrcdata.tasks.sorting.regions`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hrcdata.config import Range, check_knobs, knob
from hrcdata.sim.camera import CameraSpec, DepthSensorModel
from hrcdata.sim.occluders import can_be_crossed
from hrcdata.tasks.sorting.regions import BELT_TOP

ROBOT_BASE = (0.0, -0.62, 0.72)
HUMAN_FEET = (0.0, 0.50, 0.0)
CAMERA_NEAR_M, CAMERA_FAR_M = 0.1, 6.0
# Behind each agent, high and beside it, looking over its shoulder at the other agent
# and the belt in front of that one (thesis Fig. 6.4): cam_human over the human's left
# shoulder (its right hand works the belt), cam_robot past the robot's base; and
# straight down on the belt (image x along the belt). With the 48° default field of
# view an onion is ~12 px across at 320x240 (~9 px at the former 58°), and both
# agents stay in view.
CAMERA_SPECS = (
    CameraSpec("cam_robot", (-0.95, -1.20, 2.05), (0.0, 0.30, 1.00), near=CAMERA_NEAR_M, far=CAMERA_FAR_M,
               observes=("human",)),
    CameraSpec("cam_human", (0.95, 0.95, 2.15), (-0.05, -0.40, 1.00), near=CAMERA_NEAR_M, far=CAMERA_FAR_M,
               observes=("robot",)),
    CameraSpec("cam_overhead", (0.0, 0.0, 2.70), (0.0, 0.0, BELT_TOP), up=(0.0, 1.0, 0.0), near=CAMERA_NEAR_M,
               far=CAMERA_FAR_M, observes=("robot", "human")),
)
CAMERA_NAMES = tuple(spec.name for spec in CAMERA_SPECS)
# Cameras a passer-by can walk across (those that look partly sideways).
CROSSABLE_CAMERAS = tuple(spec.name for spec in CAMERA_SPECS if can_be_crossed(spec))


@dataclass(frozen=True)
class AgentMotion:
    """How one sorter's body moves through the primitives (not part of the task rules)."""

    hand_above_onion: float           # grasp: hand centre above the onion centre
    reach_lean: float                 # torso lean when reaching the belt (human)
    bin_lean: float
    timing: dict                      # primitive segment durations in seconds, before jitter


ROBOT_MOTION = AgentMotion(hand_above_onion=0.0, reach_lean=0.0, bin_lean=0.0, timing=dict(
    lift=0.3, home=1.0, look=0.4, above=0.9, down=0.6, grasp=0.3, up=0.5, to_front=0.9, rotate=1.6,
    place_above=1.0, place_down=0.6, release=0.2, noop=0.4, wait=0.3))
HUMAN_MOTION = AgentMotion(hand_above_onion=0.03, reach_lean=0.5, bin_lean=0.2, timing=dict(
    lift=0.3, home=0.8, look=0.5, above=0.8, down=0.5, grasp=0.3, up=0.4, to_front=0.7, rotate=1.4,
    place_above=0.8, place_down=0.5, release=0.2, noop=0.4, wait=0.3))


@dataclass(frozen=True)
class SortingCellConfig:
    """Everything that shapes an episode; every random part is drawn from the cell's seed.

    `depth` is the depth sensor's degradation (`DepthSensorModel`: noise ∝ z²,
    edge/dark/speckle holes). `lighting_variation` 0 = fixed neutral light; 1 = the full
    seeded range of light direction, colour and coefficients, drifting with
    `lighting_drift_period_s` and switched (ambient steps) `lighting_switch_rate_per_min`
    times a minute. A narrower field of view renders more pixels of geometry, so a frame
    costs a little more (48° vs 58°: ~+15 %).
    """

    width: int = knob(320, "image width of every camera", Range(8, 4096, integer=True), unit="px")
    height: int = knob(240, "image height of every camera", Range(8, 4096, integer=True), unit="px")
    fps: float = knob(10.0, "camera frame rate (recording ticks per second)", Range(0.5, 120), unit="Hz")
    n_onions: int = knob(12, "onions on the belt (what fits on it)", Range(1, 14, integer=True), cli="--onions")
    blemished_fraction: float = knob(0.5, "share of blemished onions", Range(0.0, 1.0))
    belt_speed_m_s: float = knob(0.03, "conveyor belt speed (faster onions leave the reach)", Range(0.0, 0.1),
                                 unit="m/s", cli="--belt-speed")
    timing_jitter: float = knob(0.2, "each primitive segment lasts its nominal time × U(1 − j, 1 + j)",
                                Range(0.0, 0.9, hi_open=True))
    inspection_error_rate: float = knob(0.0, "chance that an inspection gets the wrong verdict (0: the expert "
                                             "never errs)", Range(0.0, 1.0))
    depth: DepthSensorModel = field(default_factory=DepthSensorModel)
    lighting_variation: float = knob(1.0, "0 = fixed light, 1 = full seeded variation", Range(0.0, 1.0))
    lighting_drift_period_s: float = knob(40.0, "period of the slow light drift", Range(0.0, None, lo_open=True),
                                          unit="s")
    lighting_switch_rate_per_min: float = knob(0.5, "lamp switches (ambient steps) per minute", Range(0.0),
                                               unit="/min")
    passerby_rate_per_min: float = knob(2.0, "people walking past cam_robot / cam_human per minute (0 = never)",
                                        Range(0.0), unit="/min", cli="--passerby-rate")
    passerby_cameras: tuple[str, ...] = ("cam_robot", "cam_human")
    vertical_fov_deg: float = knob(48.0, "vertical field of view of every camera", Range(20.0, 120.0), unit="°")
    shadows: bool = knob(False, "TinyRenderer shadows (slower)")

    @property
    def n_cameras(self) -> int:
        return len(CAMERA_SPECS)

    def __post_init__(self):
        check_knobs(self)
        if not isinstance(self.depth, DepthSensorModel):
            raise ValueError("SortingCellConfig: depth must be a DepthSensorModel")
        if self.depth.max_range_m >= CAMERA_FAR_M:
            raise ValueError(f"SortingCellConfig: depth.max_range_m must be below the cameras' far plane "
                             f"({CAMERA_FAR_M} m), got {self.depth.max_range_m}")
        object.__setattr__(self, "passerby_cameras", tuple(self.passerby_cameras))
        bad = [c for c in self.passerby_cameras if c not in CROSSABLE_CAMERAS]
        if bad:
            raise ValueError(f"SortingCellConfig: passerby_cameras may name {' and '.join(CROSSABLE_CAMERAS)} only, "
                             f"got {bad}")
