"""The calibration cell's settings: set-ups, boards, mounts and the run's knobs
(`hrcdata.sim.cells.calibration.cell` has the cell). Importing it loads no simulator.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.config import Range, knob
from hrcdata.geometry import make_transform
from hrcdata.sim.camera import CameraSpec
from hrcdata.sim.cells.sorting.config import CAMERA_NAMES, RigConfig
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
# Where the board lies in eye-in-hand: flat on the belt in front of the robot, long side along x.
TABLE_BOARD_CENTRE = (0.0, -0.08, BELT_TOP + 0.002)

# Planning limits (module docstring).
IK_POSITION_TOLERANCE_M = 1e-3
IK_ANGLE_TOLERANCE_DEG = 0.2
IMAGE_MARGIN = 0.04            # of the image size, kept clear around the board
MAX_VIEW_ANGLE_DEG = 55.0      # between the board's normal and the line of sight
VELOCITY_SHARE = 0.9           # of each joint's limit, at a smoothstep's peak (1.5 x the mean)
CANDIDATES_PER_POSE = 600
TRANSIT_MOVES = 3              # the move to the first pose for a camera takes this many moves' time
# Eye-to-hand: how far along each static camera's view the board is held (m), within
# OFF_AXIS_DEG of its optical axis (cam_robot looks over the robot's shoulder: the arm
# turns round to show it the board between the base and the camera).
VIEW_DISTANCE_M = {"cam_robot": (0.75, 1.25), "cam_human": (1.2, 1.75), "cam_overhead": (1.25, 1.7)}
OFF_AXIS_DEG = 12.0


def board_mount() -> np.ndarray:
    """T_hand_board of the eye-to-hand plate (centre on the axis, face out along +z_hand)."""
    spec = BOARDS["eye-to-hand"]
    # Board z (into the board) = -z_hand, board x = x_hand.
    R = np.diag([1.0, -1.0, -1.0])
    centre = np.array([spec.size_m[0] / 2, spec.size_m[1] / 2, 0.0])
    return make_transform(R, np.array([0.0, 0.0, BOARD_MOUNT_OFFSET_M]) - R @ centre)


@dataclass(frozen=True)
class CalibrationCellConfig(RigConfig):
    """A calibration run: the set-up, how many poses, how long each is held and how fast
    the arm moves between them, and the rig (`RigConfig`, as `record sorting` has it:
    size, rate, lenses, mount errors, sensor models)."""

    setup: str = knob("eye-to-hand", "board on the gripper seen by the static cameras, or a wrist camera "
                                     "looking at a board on the belt", choices=SETUPS)
    poses: int = knob(15, "poses per camera (eye-to-hand: for each static camera in turn)", Range(3, 200, integer=True))
    hold_frames: int = knob(3, "frames the arm is held still at each pose", Range(1, 100, integer=True))
    move_seconds: float = knob(1.0, "time of each move between poses", Range(0.2, 10.0), unit="s")

    @property
    def camera_names(self) -> tuple[str, ...]:
        return CAMERA_NAMES if self.setup == "eye-to-hand" else (WRIST_CAMERA,)

    @property
    def n_cameras(self) -> int:
        return len(self.camera_names)

    @property
    def board(self) -> BoardSpec:
        return BOARDS[self.setup]

    @property
    def n_poses(self) -> int:
        return self.poses * (len(CAMERA_NAMES) if self.setup == "eye-to-hand" else 1)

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
