"""The assembly cell's settings and fixed layout: the bench, the parts and their tags,
where each part starts and where it goes, the cameras, the lamp and the completion tag.
Importing it loads no simulator.

Frames: world z up, metres. The bench top is at BENCH_TOP; the Panda stands on the
bench's far edge (y < 0) facing +y, the human works from the near side (y > 0), at the
stock area's corner facing the base (HUMAN_WORK: clear of cam_front's line of sight to
the base, its right hand towards the stock), and waits outside the cell by the door
(HUMAN_WAIT) until the lamp calls it in.

The parts are the thesis's table (7.1.1, Fig. 7.2c / 7.6): a base (the table top, lying
upside down in the assembly area: it never moves), two leg-supports screwed across it,
two legs screwed into the supports, and eight screws (two per joint) in a tray. Each
part but the screws is a box with AprilTag 36h11 tags on the faces the cameras see
(`PartSpec.tags`); a screw is too small to carry one. Tag ids are dealt out in part
order, face order (`tag_layout`), so every part and face has ids of its own; the
completion tag (`COMPLETION_TAG_ID`) stands on a post just outside the workspace.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.config import Range, knob
from hrcdata.sim.camera import CameraSpec
from hrcdata.sim.rig_config import CAMERA_FAR_M, CAMERA_NEAR_M, RigConfig

if False:  # typing only
    from hrcdata.rigs.spec import RigSpec

TAG_FAMILY = "DICT_APRILTAG_36h11"
BENCH_TOP = 0.75
BENCH_CENTRE = (0.0, 0.0)
BENCH_HALF = (0.60, 0.40)
ROOM_X, ROOM_Y, ROOM_HEIGHT = (-2.5, 2.5), (-2.0, 2.5), 3.0
ROBOT_BASE = (0.0, -0.46, BENCH_TOP)
HUMAN_WORK = (-0.22, 0.62, 0.0)     # feet, at the bench's near edge, facing the base
HUMAN_WAIT = (-1.20, 2.00, 0.0)     # feet, outside the cell by the door, facing it
LAMP = (0.56, 0.36, BENCH_TOP)      # the call lamp's post on the bench's corner
LAMP_HEIGHT = 0.42
COMPLETION_TAG_ID = 200
COMPLETION_TAG_M = 0.06
COMPLETION_POST = (0.72, -0.22)     # beside the bench, outside the workspace
FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
# A face's frame, as a camera outside it sees its texture: (normal, right, down), right x
# down = -normal (the camera's z looks into the face).
FACE_AXES = {
    "+z": ((0, 0, 1), (1, 0, 0), (0, -1, 0)), "-z": ((0, 0, -1), (1, 0, 0), (0, 1, 0)),
    "+x": ((1, 0, 0), (0, 1, 0), (0, 0, -1)), "-x": ((-1, 0, 0), (0, -1, 0), (0, 0, -1)),
    "+y": ((0, 1, 0), (-1, 0, 0), (0, 0, -1)), "-y": ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
}


@dataclass(frozen=True)
class TagPlacement:
    """A tag on a face: its centre (metres along the face's right and down axes from
    the face's centre) and the edge of its black square (the corners a detector finds)."""

    face: str
    centre: tuple[float, float]
    size_m: float


@dataclass(frozen=True)
class PartSpec:
    """A box-shaped part: half extents (part frame at the box's centre) and its tags."""

    name: str
    kind: str                         # base | support | leg
    half: tuple[float, float, float]
    tags: tuple[TagPlacement, ...]
    color: tuple[float, float, float] = (0.78, 0.62, 0.43)   # light wood


def _row(face: str, n: int, pitch: float, size: float, along: int = 1) -> tuple[TagPlacement, ...]:
    """n tags of `size` in a row along the face's right (along=0) or down (1) axis."""
    offsets = (np.arange(n) - (n - 1) / 2) * pitch
    return tuple(TagPlacement(face, (float(o), 0.0) if along == 0 else (0.0, float(o)), size) for o in offsets)


# 30 x 20 x 2.5 cm; four tags in the strip between the supports' goal spots.
BASE = PartSpec("base", "base", (0.15, 0.10, 0.0125), tuple(
    TagPlacement("+z", (sx * 0.035, sy * 0.048), 0.055) for sy in (-1, 1) for sx in (-1, 1)))


def _support(name: str) -> PartSpec:
    # 6 x 18 x 4.5 cm: two tags on top either side of where the leg stands, two on each long side.
    return PartSpec(name, "support", (0.03, 0.09, 0.0225),
                    _row("+z", 2, 0.11, 0.05) + _row("+x", 2, 0.11, 0.035, along=0) + _row("-x", 2, 0.11, 0.035, along=0))


def _leg(name: str) -> PartSpec:
    # 6 x 6 x 30 cm, standing: three tags up each long face, one on the top end.
    long_faces = sum((_row(f, 3, 0.095, 0.05) for f in ("+x", "-x", "+y", "-y")), ())
    return PartSpec(name, "leg", (0.03, 0.03, 0.15), long_faces + (TagPlacement("+z", (0.0, 0.0), 0.05),))


PARTS = (BASE, _support("support_1"), _support("support_2"), _leg("leg_1"), _leg("leg_2"))
PART_NAMES = tuple(p.name for p in PARTS)
N_SCREWS = 8
SCREW_RADIUS_M, SCREW_LENGTH_M = 0.004, 0.03
SCREW_TRAY = (-0.14, 0.30)           # centre of the screw tray: within both agents' reach
SCREW_TRAY_HALF = (0.06, 0.035, 0.012)


def tag_ids() -> dict[tuple[str, int], int]:
    """(part, index of the tag in its PartSpec.tags) -> tag id, dealt out in part order."""
    out, next_id = {}, 0
    for part in PARTS:
        for k in range(len(part.tags)):
            out[(part.name, k)] = next_id
            next_id += 1
    if next_id > COMPLETION_TAG_ID:
        raise ValueError("the parts' tags run into the completion tag's id")
    return out


def tag_corners(part: PartSpec, tag: TagPlacement) -> np.ndarray:
    """[4, 3] the tag's corners in the part frame, in OpenCV's aruco order (the marker
    image's top-left, top-right, bottom-right, bottom-left)."""
    n, r, d = (np.asarray(a, float) for a in FACE_AXES[tag.face])
    half = np.asarray(part.half)
    centre = n * half[np.argmax(np.abs(n))] + r * tag.centre[0] + d * tag.centre[1]
    s = tag.size_m / 2
    return np.stack([centre - s * r - s * d, centre + s * r - s * d, centre + s * r + s * d, centre - s * r + s * d])


def tag_layout() -> dict:
    """The tags as a rig measures them when it sticks them on: per part, per tag id, the
    four corners in the part frame (the JSON `hrcdata.perception.tag_layout.TagLayout`
    reads), plus the completion tag's id."""
    ids = tag_ids()
    parts = {}
    for part in PARTS:
        parts[part.name] = {str(ids[(part.name, k)]): np.round(tag_corners(part, t), 6).tolist()
                            for k, t in enumerate(part.tags)}
    return {"family": TAG_FAMILY, "frame": "part", "parts": parts, "completion_tag": COMPLETION_TAG_ID}


# -- where parts are and go (world frame; the base never moves)
def _pose(x, y, z, yaw_deg=0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    T[:3, 3] = (x, y, z)
    return T


BASE_POSE = _pose(0.12, 0.06, BENCH_TOP + BASE.half[2])
_SUPPORT_Z = BENCH_TOP + 2 * BASE.half[2] + 0.0225
_LEG_Z_ON_SUPPORT = BENCH_TOP + 2 * BASE.half[2] + 0.045 + 0.15
GOAL_POSES = {
    "support_1": _pose(0.12 - 0.10, 0.06, _SUPPORT_Z), "support_2": _pose(0.12 + 0.10, 0.06, _SUPPORT_Z),
    "leg_1": _pose(0.12 - 0.10, 0.06, _LEG_Z_ON_SUPPORT), "leg_2": _pose(0.12 + 0.10, 0.06, _LEG_Z_ON_SUPPORT),
}
# The stock area on the robot's left: supports lying flat, legs standing.
STOCK_POSES = {
    "support_1": _pose(-0.42, 0.14, BENCH_TOP + 0.0225), "support_2": _pose(-0.30, 0.14, BENCH_TOP + 0.0225),
    "leg_1": _pose(-0.44, -0.02, BENCH_TOP + 0.15), "leg_2": _pose(-0.30, -0.02, BENCH_TOP + 0.15),
}

# Where each part's two screws go in (part frame): toe-screwed at 45° downwards through
# the face towards the human, in the strip no tag covers (a support's +y end face, a
# leg's +y face below its lowest tag), into the base or the support below. Per screw:
# (entry point on the face, unit axis from the head into the hole).
_TOE = (0.0, -np.sqrt(0.5), -np.sqrt(0.5))
SCREW_SITES = {
    **{name: (((-0.015, 0.09, 0.0), _TOE), ((0.015, 0.09, 0.0), _TOE)) for name in ("support_1", "support_2")},
    **{name: (((-0.015, 0.03, -0.138), _TOE), ((0.015, 0.03, -0.138), _TOE)) for name in ("leg_1", "leg_2")},
}
SCREW_HEAD_HALF_M = 0.002            # half the head's thickness: a driven screw's head sits on the face
# Where the agents' hands rest between actions (world): the Panda's TCP over its side of
# the bench, its survey pose over the stock; the human's from its own stance.
ROBOT_HOME = (0.0, -0.16, 1.08)
ROBOT_SURVEY = (-0.24, 0.02, 1.12)

# D435 colour imagers, 42° vertical field of view, ~1.1-1.2 m from the parts: cam_front
# from the human's side over the bench at the robot, cam_side from the robot's right,
# cam_overhead above the stock and assembly areas, 22° off vertical: a camera that
# looks straight down sees the parts' tags face on, where a tag's tilt is least sure
# (a 20 px tag's corners fix it to ~10°, its depth to ~3°).
SIDE_FOV_DEG = 42.0
CAMERA_SPECS = (
    CameraSpec("cam_front", (0.30, 0.92, 1.50), (-0.05, -0.02, BENCH_TOP), vertical_fov_deg=SIDE_FOV_DEG,
               near=CAMERA_NEAR_M, far=CAMERA_FAR_M, observes=("robot",)),
    CameraSpec("cam_side", (1.02, -0.28, 1.42), (-0.05, 0.04, BENCH_TOP), vertical_fov_deg=SIDE_FOV_DEG,
               near=CAMERA_NEAR_M, far=CAMERA_FAR_M, observes=("human",)),
    CameraSpec("cam_overhead", (-0.32, 0.34, 1.72), (-0.10, 0.04, BENCH_TOP), up=(0.0, 1.0, 0.0),
               vertical_fov_deg=SIDE_FOV_DEG, near=CAMERA_NEAR_M, far=CAMERA_FAR_M, observes=("robot", "human")),
)
CAMERA_NAMES = tuple(spec.name for spec in CAMERA_SPECS)


ORDERS = ("random", "task1", "task2")


@dataclass(frozen=True)
class AssemblyCellConfig(RigConfig):
    """Everything that shapes an assembly episode; every random part is drawn from the
    cell's seed, except the rig's own errors (`rig_seed`: lenses and mount errors, as
    in the sorting rig, `RigConfig`).

    The parts start in the stock area, each off its nominal spot by up to
    `stock_jitter_m` and turned by up to `stock_jitter_deg` about the vertical. The light
    varies as in the sorting cell (`lighting_*`). The human waits outside the cell until
    called and walks at `human_walk_speed_m_s`; the completion tag shows for
    `completion_signal_s` after each of the human's steps. The task's scripted expert
    drives both agents (`expert`), the subtasks in `order`; a decision's motion takes
    `robot_step_s` (the robot) or `human_step_s` (the human), and a joint step lasts
    until both have played theirs (and a called human has walked in).
    """

    stock_jitter_m: float = knob(0.015, "how far each part starts from its nominal stock spot", Range(0.0, 0.04),
                                 unit="m")
    stock_jitter_deg: float = knob(12.0, "how far each part starts turned about the vertical", Range(0.0, 45.0),
                                   unit="°")
    human_walk_speed_m_s: float = knob(1.0, "the human's walking speed in and out of the cell", Range(0.2, 2.5),
                                       unit="m/s")
    completion_signal_s: float = knob(1.0, "how long the completion tag shows after a finished step",
                                      Range(0.0, 10.0), unit="s")
    order: str = knob("random", "the order of the subtasks: random (drawn per episode from the seed), or the "
                      "pilot study's task1 or task2 (thesis 7.3.2)", choices=ORDERS)
    robot_step_s: float = knob(2.5, "how long one of the robot's decisions takes to play (a pick, a place, a hold)",
                               Range(0.2, 60.0), unit="s")
    human_step_s: float = knob(2.0, "how long one of the human's decisions takes to play (a pick, a place, a screw)",
                               Range(0.2, 60.0), unit="s")
    lighting_variation: float = knob(1.0, "0 = fixed light, 1 = full seeded variation", Range(0.0, 1.0))
    lighting_drift_period_s: float = knob(40.0, "period of the slow light drift", Range(0.0, None, lo_open=True),
                                          unit="s")
    lighting_switch_rate_per_min: float = knob(0.5, "room-lamp switches per minute", Range(0.0), unit="/min")
    lighting_switches_per_episode: int = knob(0, "room-lamp switches every episode has at least",
                                              Range(0, 20, integer=True), cli="--lighting-switches")
    shadows: bool = knob(False, "TinyRenderer shadows (slower)")
    cameras: str = knob("all", "the cameras rendered and recorded: all, or a comma list of " + ", ".join(CAMERA_NAMES))

    @property
    def n_cameras(self) -> int:
        return len(self.camera_specs)

    @property
    def camera_specs(self) -> tuple[CameraSpec, ...]:
        if self.cameras == "all":
            return CAMERA_SPECS
        wanted = {c.strip() for c in self.cameras.split(",")}
        return tuple(spec for spec in CAMERA_SPECS if spec.name in wanted)

    def __post_init__(self):
        super().__post_init__()
        if self.cameras != "all":
            named = [c.strip() for c in self.cameras.split(",") if c.strip()]
            if not named or any(c not in CAMERA_NAMES for c in named):
                from hrcdata.config import KnobError
                f = next(f for f in dataclasses.fields(self) if f.name == "cameras")
                raise KnobError(type(self).__name__, f, self.cameras, "all or a comma list of " + ", ".join(CAMERA_NAMES))


def assembly_rig(config: AssemblyCellConfig) -> "RigSpec":
    """The `RigSpec` of the cell as `config` sets it up (with the defaults it is
    `hrcdata/rigs/assembly-cell.yaml`): which camera faces which agent, the Panda's TCP
    and fingers, the glove, the workspace (the bench top up to above a standing leg),
    and the task's parameters the cell sets (the motion timing of a decision, the
    human's walk)."""
    from hrcdata.frames import WORLD_FRAME
    from hrcdata.rigs.spec import AgentRig, CameraRole, RigSpec, Workspace
    from hrcdata.sim.agents import PandaArm

    cameras = {spec.name: CameraRole(spec.observes[0] if len(spec.observes) == 1 else None)
               for spec in config.camera_specs}
    (x0, x1), (y0, y1) = ((BENCH_CENTRE[0] - BENCH_HALF[0], BENCH_CENTRE[0] + BENCH_HALF[0]),
                          (BENCH_CENTRE[1] - BENCH_HALF[1], BENCH_CENTRE[1] + BENCH_HALF[1]))
    return RigSpec(
        name="assembly-cell", task="assembly", cameras=cameras,
        agents={"robot": AgentRig(hand_frame=PandaArm.LINK_NAMES[PandaArm.TCP_LINK],
                                  gripper_joints=PandaArm.JOINT_NAMES[-2:]),
                "human": AgentRig(hand_label="glove")},
        base_frame=PandaArm.BASE_FRAME, world_frame=WORLD_FRAME,
        workspace=Workspace(WORLD_FRAME, (x0, y0, BENCH_TOP - 0.05), (x1, y1, BENCH_TOP + 0.60)),
        task_parameters={"robot_step_s": config.robot_step_s, "human_step_s": config.human_step_s,
                         "human_walk_s": human_walk_seconds(config)})


def human_walk_seconds(config: AssemblyCellConfig) -> float:
    """How long the human takes from the waiting spot to the bench (or back)."""
    return round(float(np.hypot(HUMAN_WORK[0] - HUMAN_WAIT[0], HUMAN_WORK[1] - HUMAN_WAIT[1]))
                 / config.human_walk_speed_m_s, 2)


def recording_records(config: AssemblyCellConfig) -> dict[str, dict[str, str]]:
    """The MCAP metadata records an assembly recording carries besides the rig: the tag
    layout (`hrcdata.rigs.spec.TAGS_RECORD`, read back by
    `hrcdata.perception.tag_layout.tag_layout_from_metadata`)."""
    import json

    from hrcdata.rigs.spec import TAGS_RECORD

    return {TAGS_RECORD: {"layout": json.dumps(tag_layout(), sort_keys=True)}}
