"""Synthetic hand-eye scenes with a known answer, for tests and benchmarks.

`synthetic_hand_eye_scene(setup, n_poses, seed)` places a camera and a board as a
calibration session would: eye-in-hand, the wrist camera looks at a board on the table
from a spread of viewpoints 0.35-0.6 m away; eye-to-hand, the gripper holds the board
0.7-1.1 m in front of a fixed camera, facing it within ±35°. It returns the true X and
Y and the exact pose pairs; noise on the observations is added by whoever uses it
(projected corners + PnP, or rendered images, see tools/bench_handeye.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.calibration.handeye import PosePair, check_setup
from hrcdata.geometry import invert_transform, make_transform


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_camera of an OpenCV camera (z forward, y down) at `eye` looking at `target`."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:  # looking along `up`: any perpendicular will do
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.stack([x, y, z], axis=1), eye)


def _random_turn(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(axis * np.radians(rng.uniform(0, max_deg))).as_matrix()


@dataclass(frozen=True)
class HandEyeScene:
    """A calibration session with its true answer: X, Y as in `hrcdata.calibration.handeye`."""

    setup: str
    X: np.ndarray              # T_gripper_camera (eye-in-hand) or T_base_camera (eye-to-hand)
    Y: np.ndarray              # T_base_target (eye-in-hand) or T_gripper_target (eye-to-hand)
    pairs: tuple[PosePair, ...]
    board_centre: np.ndarray   # the board's centre in the target frame

    @property
    def T_camera_target(self) -> list[np.ndarray]:
        return [p.T_camera_target for p in self.pairs]


def synthetic_hand_eye_scene(setup: str, n_poses: int, seed: int, board_size_m=(0.21, 0.15)) -> HandEyeScene:
    """Exact pose pairs of a plausible calibration session (see module docstring).

    The target frame is the board's: origin at one corner, x and y along its edges,
    z into the board (OpenCV's ChArUco convention), so the camera sees it facing -z.
    """
    check_setup(setup)
    rng = np.random.default_rng(seed)
    centre = np.array([board_size_m[0] / 2, board_size_m[1] / 2, 0.0])
    # A camera in front of the board looks along the board's +z (into it).
    pairs = []
    if setup == "eye-in-hand":
        # Camera 6 cm beside and 4 cm ahead of the flange, turned ~20° about two axes.
        X = make_transform(Rotation.from_euler("xyz", [12, -8, 90], degrees=True).as_matrix(), [0.06, -0.015, 0.04])
        # Board flat on the table, 0.5 m in front of the robot (its z points down).
        Y = make_transform(Rotation.from_euler("x", 180, degrees=True).as_matrix(), [0.5, -0.1, 0.02])
        board_centre_base = Y[:3, :3] @ centre + Y[:3, 3]
        for _ in range(n_poses):
            # Viewpoint on a cap above the board: up to 40° off vertical, 0.35-0.6 m away.
            tilt, azimuth, distance = np.radians(rng.uniform(5, 40)), rng.uniform(-np.pi, np.pi), rng.uniform(0.35, 0.6)
            eye = board_centre_base + distance * np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth),
                                                           np.cos(tilt)])
            aim = board_centre_base + rng.normal(scale=0.02, size=3)
            T_base_camera = look_at(eye, aim, up=(1.0, 0.0, 0.0))
            # Random roll about the optical axis, as the wrist turns.
            roll = Rotation.from_rotvec([0, 0, np.radians(rng.uniform(-60, 60))]).as_matrix()
            T_base_camera[:3, :3] = T_base_camera[:3, :3] @ roll
            pairs.append(PosePair(T_base_camera @ invert_transform(X), invert_transform(T_base_camera) @ Y))
    else:
        # Fixed camera 1.3 m from the robot, 0.9 m up, looking at the workspace.
        X = look_at([1.2, 0.6, 0.9], [0.45, 0.0, 0.35])
        # Board on a bracket 8 cm past the flange, turned so it faces along the flange's z.
        Y = make_transform(Rotation.from_euler("xyz", [5, 180, 10], degrees=True).as_matrix(), [0.02, -0.01, 0.08])
        Y[:3, 3] -= Y[:3, :3] @ centre  # bracket holds the board at its centre
        for _ in range(n_poses):
            # Board 0.7-1.1 m in front of the camera, within the view, facing it ±35°.
            p_cam = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), rng.uniform(0.7, 1.1)])
            # Facing the camera: board z along the optical axis, then tilted and turned in plane.
            R_cam_board = Rotation.from_rotvec([0, 0, np.radians(rng.uniform(-90, 90))]).as_matrix()
            R_cam_board = _random_turn(rng, 35.0) @ R_cam_board
            T_camera_target = make_transform(R_cam_board, p_cam - R_cam_board @ centre)
            T_base_target = X @ T_camera_target
            pairs.append(PosePair(T_base_target @ invert_transform(Y), T_camera_target))
    return HandEyeScene(setup, X, Y, tuple(pairs), centre)


def pose_error(T_estimate: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(rotation error in degrees, translation error in metres) between two transforms.

    The angle is that of the nearest rotation to the relative one: a true pose from a
    renderer's float32 view matrix is orthonormal only to ~1e-7, which through the
    trace (arccos near 1) blurs angles below ~0.02 degrees (a 0.0095 degree error read 0)."""
    D = invert_transform(T_true) @ np.asarray(T_estimate)
    angle = float(np.degrees(Rotation.from_matrix(D[:3, :3]).magnitude()))
    return angle, float(np.linalg.norm(np.asarray(T_estimate)[:3, 3] - T_true[:3, 3]))
