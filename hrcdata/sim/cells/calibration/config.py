"""The calibration cell's settings: set-ups, boards, mounts, the rigs it can calibrate
and the run's knobs (`hrcdata.sim.cells.calibration.cell` has the cell). Importing it
loads no simulator.

A rig is data (`CalibrationRig`, in `CALIBRATION_RIGS`), read off that rig's own cell
config: its static cameras, where the Panda stands, the cell's static scene, and where
the board is held or laid for its cameras. `CalibrationCellConfig` runs in the sorting
cell's rig (`record calibration`'s default); `AssemblyCalibrationCellConfig`, the same
knobs, in the assembly cell's (`record calibration --rig assembly-cell`). Each is a
registered cell of its own (`RIG_CELLS`), so the sorting run's config, and with it its
recordings' bytes, are those it always had.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.config import Range, knob
from hrcdata.geometry import make_transform
from hrcdata.sim.camera import CameraSpec
from hrcdata.sim.cells.assembly import config as assembly
from hrcdata.sim.cells.sorting import config as sorting
from hrcdata.sim.rig_config import RigConfig
from hrcdata.tasks.sorting.regions import BELT_TOP

SETUPS = ("eye-to-hand", "eye-in-hand")
GRIPPER_FRAME = "panda_hand"
WRIST_CAMERA = "cam_wrist"


@dataclass(frozen=True)
class BoardSpec:
    """A printed ChArUco board: squares across and down, their size, the marker size and
    the aruco dictionary (a cv2.aruco predefined name)."""

    squares_x: int
    squares_y: int
    square_m: float
    marker_m: float
    dictionary: str = "DICT_4X4_50"

    @property
    def size_m(self) -> tuple[float, float]:
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def board(self):
        import cv2

        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, dictionary)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


# Eye-to-hand: an A3-sized board (42 x 35 cm) so that its 5.2 cm markers stay >= 2 px a
# bit at 1.5-1.9 m in the 640x480 side cameras and the wider overhead one; eye-in-hand:
# 28 x 20 cm, filling about half the wrist camera's view at 0.45 m.
BOARDS = {"eye-to-hand": BoardSpec(6, 5, 0.07, 0.052), "eye-in-hand": BoardSpec(7, 5, 0.04, 0.03)}
BOARD_MARGIN_M = 0.015  # white paper around the pattern

# The board plate on the flange: its centre 13 cm out along the hand's approach axis
# (clear of the fingers, which reach 10.5 cm), its face looking out along that axis.
BOARD_MOUNT_OFFSET_M = 0.13
# The wrist camera on panda_hand (its nominal mount, what /tf_static says): 7 cm off the
# axis, 3 cm forward, looking along the approach axis, tilted 8° towards it.
WRIST_CAMERA_MOUNT = make_transform(Rotation.from_euler("zx", [90, -8], degrees=True).as_matrix(), [0.07, 0.0, 0.03])
WRIST_CAMERA_SPEC = CameraSpec(WRIST_CAMERA, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0),
                               vertical_fov_deg=42.0, near=0.07, far=8.0)
# Planning limits (module docstring).
IK_POSITION_TOLERANCE_M = 1e-3
IK_ANGLE_TOLERANCE_DEG = 0.2
IMAGE_MARGIN = 0.04            # of the image size, kept clear around the board
MAX_VIEW_ANGLE_DEG = 55.0      # between the board's normal and the line of sight
VELOCITY_SHARE = 0.9           # of each joint's limit, at a smoothstep's peak (1.5 x the mean)
CANDIDATES_PER_POSE = 600
TRANSIT_MOVES = 3              # the move to the first pose for a camera takes this many moves' time
OFF_AXIS_DEG = 12.0            # eye-to-hand: the board's centre within this of the camera's optical axis
BOARD_CLEARANCE_M = 0.03       # eye-to-hand: the board stays this far above the work surface


@dataclass(frozen=True)
class CalibrationRig:
    """What the calibration cell needs of a rig, read off the rig's own cell config.

    camera_specs: the static cameras (their lenses and mount errors are drawn from the
    rig seed in this order, as the rig's cell draws them); robot_base / base_yaw: where
    the Panda stands; scene: "module:function" building the cell's static scene on a
    `Scene` (an object whose `surfaces` maps a material to body ids; the module's
    `DROPOUT` gives each material's depth dropout); work_surface_z: the belt or bench
    top; view_distance_m: eye-to-hand, how far along each camera's view the board is held
    (m, within OFF_AXIS_DEG of its optical axis); table_board_centre: eye-in-hand, where
    the board lies, face up, on the work surface.
    """

    name: str
    camera_specs: tuple[CameraSpec, ...]
    robot_base: tuple[float, float, float]
    scene: str
    work_surface_z: float
    view_distance_m: dict[str, tuple[float, float]]
    table_board_centre: tuple[float, float, float]
    base_yaw: float = np.pi / 2

    def __post_init__(self):
        missing = set(self.camera_names) - set(self.view_distance_m)
        if missing:
            raise ValueError(f"calibration rig {self.name}: no view distance for {', '.join(sorted(missing))}")

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(spec.name for spec in self.camera_specs)


CALIBRATION_RIGS = {
    # cam_robot looks over the robot's shoulder: the arm turns round to show it the board
    # between the base and the camera. The eye-in-hand board lies flat on the belt in
    # front of the robot, long side along x.
    "sorting-cell": CalibrationRig(
        "sorting-cell", sorting.CAMERA_SPECS, sorting.ROBOT_BASE, "hrcdata.sim.cells.sorting.room:build_room", BELT_TOP,
        {"cam_robot": (0.75, 1.25), "cam_human": (1.2, 1.75), "cam_overhead": (1.25, 1.7)},
        (0.0, -0.08, BELT_TOP + 0.002)),
    # The assembly cameras are ~1.2-1.3 m from the Panda's base on the bench: the board
    # is held where the arm reaches along each view, above the bench; the eye-in-hand
    # board lies on the bench's assembly area.
    "assembly-cell": CalibrationRig(
        "assembly-cell", assembly.CAMERA_SPECS, assembly.ROBOT_BASE, "hrcdata.sim.cells.assembly.bench:build_bench",
        assembly.BENCH_TOP,
        {"cam_front": (0.75, 1.1), "cam_side": (0.5, 0.9), "cam_overhead": (0.6, 1.0)},
        (0.05, 0.04, assembly.BENCH_TOP + 0.002)),
}
# The registered calibration cell of each rig (`hrcdata.sim.cells.CELLS`).
RIG_CELLS = {"sorting-cell": "calibration", "assembly-cell": "assembly-calibration"}


def board_mount() -> np.ndarray:
    """T_hand_board of the eye-to-hand plate (centre on the axis, face out along +z_hand)."""
    spec = BOARDS["eye-to-hand"]
    # Board z (into the board) = -z_hand, board x = x_hand.
    R = np.diag([1.0, -1.0, -1.0])
    centre = np.array([spec.size_m[0] / 2, spec.size_m[1] / 2, 0.0])
    return make_transform(R, np.array([0.0, 0.0, BOARD_MOUNT_OFFSET_M]) - R @ centre)


@dataclass(frozen=True)
class CalibrationCellConfig(RigConfig):
    """A calibration run in the sorting cell's rig: the set-up, how many poses, how long
    each is held and how fast the arm moves between them, and the rig's knobs
    (`RigConfig`, as `record sorting` has them: size, rate, lenses, mount errors, sensor
    models)."""

    setup: str = knob("eye-to-hand", "board on the gripper seen by the static cameras, or a wrist camera "
                                     "looking at a board on the belt", choices=SETUPS)
    poses: int = knob(15, "poses per camera (eye-to-hand: for each static camera in turn)", Range(3, 200, integer=True))
    hold_frames: int = knob(3, "frames the arm is held still at each pose", Range(1, 100, integer=True))
    move_seconds: float = knob(1.0, "time of each move between poses", Range(0.2, 10.0), unit="s")

    RIG: ClassVar[str] = "sorting-cell"   # the rig it runs in (CALIBRATION_RIGS)

    @property
    def calibration_rig(self) -> CalibrationRig:
        return CALIBRATION_RIGS[self.RIG]

    @property
    def camera_names(self) -> tuple[str, ...]:
        return self.calibration_rig.camera_names if self.setup == "eye-to-hand" else (WRIST_CAMERA,)

    @property
    def n_cameras(self) -> int:
        return len(self.camera_names)

    @property
    def board(self) -> BoardSpec:
        return BOARDS[self.setup]

    @property
    def n_poses(self) -> int:
        return self.poses * len(self.camera_names)

    @property
    def move_ticks(self) -> int:
        return max(1, int(round(self.move_seconds * self.fps)))

    def pose_move_ticks(self, k: int) -> int:
        """Ticks of the move to pose k: the first pose for each camera comes after a
        transit (the arm may turn round), TRANSIT_MOVES times as long."""
        return self.move_ticks * (TRANSIT_MOVES if k % self.poses == 0 else 1)

    @property
    def n_ticks(self) -> int:
        return sum(self.pose_move_ticks(k) + self.hold_frames for k in range(self.n_poses))

    @property
    def seconds(self) -> float:
        """The run's length: every pose reached and held."""
        return self.n_ticks / self.fps


@dataclass(frozen=True)
class AssemblyCalibrationCellConfig(CalibrationCellConfig):
    """A calibration run in the assembly cell's rig (its cameras with the lenses and mount
    errors `record assembly` gives for the same `rig_seed`, the bench as the scene); the
    knobs of `CalibrationCellConfig`."""

    RIG: ClassVar[str] = "assembly-cell"
