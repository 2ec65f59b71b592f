"""`CalibrationCell`: a hand-eye calibration run in a cell's room and rig (the sorting
cell's, or the assembly cell's: `config.CalibrationRig`, picked by the config class).

The Panda moves through a planned spread of poses, each held still for
`hold_frames` frames, and the cameras record it:

- eye-to-hand: a ChArUco board on a plate at the flange (`BOARD_MOUNT`, its printed
  face along the hand's approach axis) is turned towards each static camera of the
  rig in turn (`poses` poses per camera, tilted 12-35° off the line of sight
  about random axes and rolled in plane), so every camera sees it in its own poses;
- eye-in-hand: a camera on the wrist (`cam_wrist`, D435-like, `WRIST_CAMERA_MOUNT` on
  panda_hand) looks at a board lying on the work surface (the sorting belt, the
  assembly bench) from a cap of viewpoints 0.33-0.55 m away, up to 35° off vertical.

The static cameras are the rig's cell's (`CalibrationRig.camera_specs`, e.g.
`sorting.config.CAMERA_SPECS`) with the same lenses and mount errors for the same
`rig_seed` (`hrcdata.sim.rig.draw_rig_errors`; the wrist camera's are drawn after
them), in that cell's static scene (`CalibrationRig.scene`) with the Panda where it
stands there. Every pose is planned before the first
frame: a candidate is kept only where the IK reaches it exactly (1 mm, 0.2°), the move
from the previous pose keeps within the Panda's joint velocity limits (a smoothstep in
joint space over `move_seconds`), the whole board lies in the camera's image with a
margin, faces it, and no ray from the camera to it meets the robot first.

The board (`BoardSpec`, one per set-up in `BOARDS`) is a textured quad drawn with
OpenCV's `CharucoBoard.generateImage`, with a white margin, in OpenCV's board frame
(origin at the printed top-left corner, x along the columns, y along the rows, z into
the board; its face is seen from -z).

Frames and topics are those of the rig's cell: /tf_static world -> panda_link0 and
world -> <cam>_color_optical_frame for a static camera (its published, nominal pose),
panda_hand -> cam_wrist_color_optical_frame for the wrist camera (nominal mount);
/tf panda_link0 -> each Panda link; /joint_states. Ground truth: "cameras" (the rig's
truth per camera, plus "T_base_camera" and, on the wrist, "T_gripper_camera" and
"gripper_frame"), "board" (its spec, true "T_world_board" and which camera each pose
was planned for) and "pose" ({"index", "still"}: the planned pose and whether the arm
is held at it). A calibration reads none of /groundtruth.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from dataclasses import dataclass
from typing import Iterator

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from hrcdata.errors import BadInputError
from hrcdata.frames import WORLD_FRAME, optical_frame
from hrcdata.geometry import OPENGL_TO_OPENCV, invert_transform, make_transform, matrix_to_quat, transform_from_pose
from hrcdata.sim.agents import PandaArm
from hrcdata.sim.cells.calibration.config import (BOARD_CLEARANCE_M, BOARD_MARGIN_M, BOARDS, CANDIDATES_PER_POSE,
                                                  GRIPPER_FRAME, IK_ANGLE_TOLERANCE_DEG, IK_POSITION_TOLERANCE_M,
                                                  IMAGE_MARGIN, MAX_VIEW_ANGLE_DEG, OFF_AXIS_DEG, VELOCITY_SHARE,
                                                  WRIST_CAMERA, WRIST_CAMERA_MOUNT, WRIST_CAMERA_SPEC, BoardSpec,
                                                  CalibrationCellConfig, CalibrationRig, board_mount)
from hrcdata.sim.lens import project_points
from hrcdata.sim.lighting import NEUTRAL_LIGHTING
from hrcdata.sim.rig import Rig, WatchedAgent, draw_rig_errors, register_panda
from hrcdata.sim.scene import Scene, SceneOwner
from hrcdata.types import SimTick, Transform


def write_board_body(pb, client: int, spec: BoardSpec, directory: str, pixels_per_m: float = 4000.0) -> int:
    """A textured quad of the board (with its white margin) in the board frame; mass 0,
    with a thin box as collision shape (for the planner's line-of-sight rays)."""
    square_px = int(np.ceil(spec.square_m * pixels_per_m))
    ppm = square_px / spec.square_m
    image = spec.board().generateImage((spec.squares_x * square_px, spec.squares_y * square_px), marginSize=0,
                                       borderBits=1)
    pad = int(round(BOARD_MARGIN_M * ppm))
    image = cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    texture_path = os.path.join(directory, "charuco_board.png")
    cv2.imwrite(texture_path, image)
    w, h = spec.size_m
    x0, y0, x1, y1 = -pad / ppm, -pad / ppm, w + pad / ppm, h + pad / ppm
    mesh_path = os.path.join(directory, "charuco_board.obj")
    with open(mesh_path, "w") as f:
        # Texture v runs up the image, board y down it; the face looks along -z.
        f.write(f"v {x0} {y0} 0\nv {x1} {y0} 0\nv {x1} {y1} 0\nv {x0} {y1} 0\n"
                "vt 0 1\nvt 1 1\nvt 1 0\nvt 0 0\nvn 0 0 -1\nf 1/1/1 3/3/1 2/2/1\nf 1/1/1 4/4/1 3/3/1\n")
    visual = pb.createVisualShape(pb.GEOM_MESH, fileName=mesh_path, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    half = [(x1 - x0) / 2, (y1 - y0) / 2, 0.002]
    collision = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, collisionFramePosition=[w / 2, h / 2, 0.002],
                                        physicsClientId=client)
    uid = pb.createMultiBody(0, collision, visual, [0, 0, -5], physicsClientId=client)
    texture = pb.loadTexture(texture_path, physicsClientId=client)
    pb.changeVisualShape(uid, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    return uid


def view_matrix_of(T_world_camera: np.ndarray) -> tuple[float, ...]:
    """PyBullet's column-major view matrix of an OpenCV camera pose (inverse of
    `hrcdata.sim.camera.opencv_pose_from_view_matrix`)."""
    T_gl_world = invert_transform(np.asarray(T_world_camera, float) @ OPENGL_TO_OPENCV)
    return tuple(T_gl_world.reshape(-1, order="F").tolist())


def _look_from(eye: np.ndarray, target: np.ndarray, roll_deg: float) -> np.ndarray:
    """Rotation of an OpenCV-style frame at `eye` whose z points at `target`, rolled."""
    z = target - eye
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    return R @ Rotation.from_euler("z", roll_deg, degrees=True).as_matrix()


def _tilted(rng: np.random.Generator, direction: np.ndarray, lo_deg: float, hi_deg: float) -> np.ndarray:
    """`direction` turned by U(lo, hi) degrees about a random axis perpendicular to it."""
    axis = np.cross(direction, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(axis * np.radians(rng.uniform(lo_deg, hi_deg))).apply(direction)


@dataclass(frozen=True)
class PlannedPose:
    q: np.ndarray            # the seven arm joints
    camera: str              # the camera it is planned for
    T_world_board: np.ndarray


def build_static_scene(rig: CalibrationRig, scene: Scene):
    """(the rig's cell's static scene built on `scene`, its materials' depth dropout)."""
    module, function = rig.scene.split(":")
    module = importlib.import_module(module)
    return getattr(module, function)(scene), module.DROPOUT


class CalibrationCell(SceneOwner):
    """A calibration run (module docstring) on its own PyBullet DIRECT client.

        with CalibrationCell(CalibrationCellConfig(setup="eye-in-hand"), seed=0) as cell:
            for tick in cell.run(cell.config.seconds): ...

    `seed` draws the poses and the sensor noise; `config.rig_seed` the rig.
    """

    def __init__(self, config: CalibrationCellConfig | None = None, seed: int = 0):
        self.config = config = config or CalibrationCellConfig()
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.seed = int(seed)
        self.calibration_rig = rig = config.calibration_rig
        streams = np.random.SeedSequence(self.seed).spawn(2 + len(rig.camera_names) + 1)
        self._rng_plan = np.random.default_rng(streams[0])
        self.camera_names = config.camera_names
        self.scene = Scene(prefix="hrcdata_calibration_cell_")
        self.pb, self.client = self.scene.pb, self.scene.client
        try:
            self.room, self._dropout = build_static_scene(rig, self.scene)
            self.arm = PandaArm(self.pb, self.client, rig.robot_base, base_yaw=rig.base_yaw, workdir=self.scene.tmpdir,
                                dt=1.0 / config.fps)
            self.board_spec = config.board
            self.board_uid = write_board_body(self.pb, self.client, self.board_spec, self.scene.tmpdir)
            names = (*rig.camera_names, WRIST_CAMERA)
            distortions, errors = draw_rig_errors(config.rig_seed, names, config.lens_distortion, config.mount_error_m,
                                                  config.mount_error_deg)
            specs = rig.camera_specs if config.setup == "eye-to-hand" else (WRIST_CAMERA_SPEC,)
            seeds = dict(zip(names, streams[2:]))
            self.rig = Rig(self.pb, specs, config.width, config.height, depth=config.depth, color=config.color,
                           fps=config.fps, seeds={s.name: seeds[s.name] for s in specs},
                           distortions={s.name: distortions[s.name] for s in specs},
                           mount_errors={s.name: errors[s.name] for s in specs}, client=self.client)
            self._register_bodies()
            # The wrist camera's true mount: the published one with the mount error undone
            # (the rig's rule: published = true @ error).
            self.T_hand_camera = WRIST_CAMERA_MOUNT @ invert_transform(errors[WRIST_CAMERA])
            self.T_hand_board = board_mount()
            self.T_world_table_board = self._table_board_pose()
            self.plan = self._plan()
        except Exception:
            self.close()
            raise
        self.tick_index = 0
        self._pose_starts = np.cumsum([0] + [config.pose_move_ticks(k) + config.hold_frames
                                             for k in range(config.n_poses)])[:-1]
        self._q_last = self.arm.q[:7].copy()


    # -- scene
    def _register_bodies(self):
        rig = self.rig
        # As in the rig's cell: moving links blur with their own motion.
        register_panda(rig, self.arm)
        rig.register("board", self.board_uid, mover=self.config.setup == "eye-to-hand")
        for material, uids in self.room.surfaces.items():
            for uid in uids:
                rig.register("static", uid, dropout=self._dropout.get(material, 0.0))

    def _table_board_pose(self) -> np.ndarray:
        """The eye-in-hand board: flat on the work surface, face up (board z down), x along world x."""
        w, h = BOARDS["eye-in-hand"].size_m
        R = np.diag([1.0, -1.0, -1.0])
        return make_transform(R, np.asarray(self.calibration_rig.table_board_centre) - R @ np.array([w / 2, h / 2, 0.0]))

    def _place_board(self, T_world_board: np.ndarray) -> None:
        self.pb.resetBasePositionAndOrientation(self.board_uid, T_world_board[:3, 3].tolist(),
                                                list(matrix_to_quat(T_world_board[:3, :3])), physicsClientId=self.client)

    def _hand_transform(self) -> np.ndarray:
        s = self.pb.getLinkState(self.arm.uid, self.arm.HAND_LINK, computeForwardKinematics=True,
                                 physicsClientId=self.client)
        return transform_from_pose(s[4], s[5])

    def _board_pose_now(self) -> np.ndarray:
        if self.config.setup == "eye-in-hand":
            return self.T_world_table_board
        return self._hand_transform() @ self.T_hand_board

    def _camera_pose_now(self, name: str) -> np.ndarray:
        if name == WRIST_CAMERA:
            return self._hand_transform() @ self.T_hand_camera
        return self.rig.cameras[name].T_world_camera

    # -- planning
    def _solve_ik(self, T_world_hand: np.ndarray, seeds: list[np.ndarray]) -> np.ndarray | None:
        pb, arm = self.pb, self.arm
        position = T_world_hand[:3, 3].tolist()
        orientation = list(matrix_to_quat(T_world_hand[:3, :3]))
        for seed in seeds:
            arm.set_joints(seed)
            # PyBullet's IK starts from the current joints: a few rounds converge. (Its
            # null-space variant, with joint limits, stops short of the pose far more
            # often; the limits are checked after.)
            for _ in range(6):
                q = pb.calculateInverseKinematics(arm.uid, arm.HAND_LINK, position, orientation, maxNumIterations=200,
                                                  residualThreshold=1e-6, physicsClientId=self.client)
                arm.set_joints(q[:7])
            q = np.asarray(q[:7])
            if (q < arm.LOWER).any() or (q > arm.UPPER).any():
                continue
            reached = self._hand_transform()
            dp = np.linalg.norm(reached[:3, 3] - T_world_hand[:3, 3])
            dr = np.degrees(np.linalg.norm(Rotation.from_matrix(reached[:3, :3].T @ T_world_hand[:3, :3]).as_rotvec()))
            if dp <= IK_POSITION_TOLERANCE_M and dr <= IK_ANGLE_TOLERANCE_DEG:
                return q
        return None

    def _board_in_view(self, camera: str, T_world_camera: np.ndarray, T_world_board: np.ndarray) -> bool:
        """The whole board (with margin) in the image, facing the camera, not hidden by the robot."""
        cam = self.rig.cameras[camera]
        w, h = self.board_spec.size_m
        m = BOARD_MARGIN_M
        grid = np.array([[x, y, 0.0] for x in np.linspace(-m, w + m, 4) for y in np.linspace(-m, h + m, 3)])
        world = grid @ T_world_board[:3, :3].T + T_world_board[:3, 3]
        T_camera_world = invert_transform(T_world_camera)
        p_cam = world @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
        if (p_cam[:, 2] < cam.spec.near + 0.05).any():
            return False
        uv = project_points(p_cam, cam.intrinsics.K, cam.intrinsics.distortion)
        mu, mv = IMAGE_MARGIN * cam.width, IMAGE_MARGIN * cam.height
        if not ((uv[:, 0] > mu) & (uv[:, 0] < cam.width - mu) & (uv[:, 1] > mv) & (uv[:, 1] < cam.height - mv)).all():
            return False
        eye = T_world_camera[:3, 3]
        centre = T_world_board[:3, :3] @ np.array([w / 2, h / 2, 0.0]) + T_world_board[:3, 3]
        sight = (centre - eye) / np.linalg.norm(centre - eye)
        # The face is seen from -z: the line of sight runs along +z of the board.
        if np.degrees(np.arccos(np.clip(sight @ T_world_board[:3, 2], -1, 1))) > MAX_VIEW_ANGLE_DEG:
            return False
        if (world[:, 2] < self.calibration_rig.work_surface_z + BOARD_CLEARANCE_M).any() \
                and self.config.setup == "eye-to-hand":
            return False
        # Rays stop short of the board: anything they hit on the way hides part of it.
        ends = eye + (world - eye) * 0.995
        hits = self.pb.rayTestBatch([eye.tolist()] * len(ends), ends.tolist(), physicsClientId=self.client)
        return all(hit[0] < 0 for hit in hits)

    def _candidate(self, camera: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_hand, T_world_board) of a random pose for `camera` (module docstring)."""
        if self.config.setup == "eye-in-hand":
            board = self.T_world_table_board
            w, h = self.board_spec.size_m
            centre = board[:3, :3] @ np.array([w / 2, h / 2, 0.0]) + board[:3, 3]
            tilt, azimuth, distance = np.radians(rng.uniform(0, 35)), rng.uniform(-np.pi, np.pi), rng.uniform(0.33, 0.55)
            eye = centre + distance * np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth),
                                                np.cos(tilt)])
            T_world_camera = make_transform(_look_from(eye, centre + rng.normal(scale=0.02, size=3),
                                                       rng.uniform(-70, 70)), eye)
            return T_world_camera @ invert_transform(self.T_hand_camera), board
        T_world_camera = self.rig.cameras[camera].T_world_camera
        eye = T_world_camera[:3, 3]
        ray = _tilted(rng, T_world_camera[:3, 2], 0.0, OFF_AXIS_DEG)
        centre = eye + rng.uniform(*self.calibration_rig.view_distance_m[camera]) * ray
        facing = _tilted(rng, (eye - centre) / np.linalg.norm(eye - centre), 12.0, 35.0)
        # Board z (into it) points away from the face, i.e. against `facing`.
        R = _look_from(centre + facing, centre, rng.uniform(-45, 45))
        w, h = self.board_spec.size_m
        T_world_board = make_transform(R, centre - R @ np.array([w / 2, h / 2, 0.0]))
        return T_world_board @ invert_transform(self.T_hand_board), T_world_board

    def _facing_seed(self, target: np.ndarray) -> np.ndarray:
        """The rest pose with joint 1 turned so the arm faces `target` (at joint 1 = 0 it
        faces the base's x axis)."""
        local = invert_transform(self.arm.T_world_base)[:3, :3] @ (target - self.arm.T_world_base[:3, 3])
        q = np.asarray(self.arm.REST, float).copy()
        q[0] = np.clip(np.arctan2(local[1], local[0]), self.arm.LOWER[0] + 0.05, self.arm.UPPER[0] - 0.05)
        return q

    def _plan(self) -> tuple[PlannedPose, ...]:
        cfg, rng, arm = self.config, self._rng_plan, self.arm
        targets = [name for name in self.calibration_rig.camera_names for _ in range(cfg.poses)] if cfg.setup == "eye-to-hand" \
            else [WRIST_CAMERA] * cfg.poses
        max_step = VELOCITY_SHARE * np.asarray(arm.VELOCITY_LIMITS[:7]) * cfg.move_seconds / 1.5
        q_prev = np.asarray(arm.REST, float)
        plan = []
        for k, camera in enumerate(targets):
            for _ in range(CANDIDATES_PER_POSE):
                T_world_hand, T_world_board = self._candidate(camera, rng)
                q = self._solve_ik(T_world_hand, [q_prev, self._facing_seed(T_world_hand[:3, 3])])
                if q is None or (np.abs(q - q_prev) > max_step * cfg.pose_move_ticks(k) / cfg.move_ticks).any():
                    continue
                self._place_board(T_world_board)
                T_world_camera = self._camera_pose_now(camera)
                if self._board_in_view(camera, T_world_camera, T_world_board):
                    break
            else:
                raise BadInputError(f"calibration cell: found no reachable pose {k} for {camera} that shows the whole "
                                   f"board in {CANDIDATES_PER_POSE} tries; use a longer --move-seconds")
            plan.append(PlannedPose(q, camera, T_world_board))
            q_prev = q
        arm.set_joints(arm.REST)
        return tuple(plan)

    # -- recording
    def static_transforms(self) -> tuple[Transform, ...]:
        out = [Transform(WORLD_FRAME, PandaArm.BASE_FRAME, self.arm.T_world_base.copy())]
        for name in self.camera_names:
            if name == WRIST_CAMERA:
                out.append(Transform(GRIPPER_FRAME, optical_frame(name), WRIST_CAMERA_MOUNT.copy()))
            else:
                out.append(Transform(WORLD_FRAME, optical_frame(name), self.rig.published_pose(name)))
        return tuple(out)

    def run(self, seconds: float) -> Iterator[SimTick]:
        """Ticks of the run, at most `seconds` of it (config.seconds is all of it)."""
        if not seconds >= 0:
            raise ValueError(f"seconds must be >= 0, got {seconds}")
        n = min(int(round(seconds * self.config.fps)), self.config.n_ticks - self.tick_index)
        return (self._step() for _ in range(n))

    def _joints_at(self, tick: int) -> tuple[np.ndarray, int, bool]:
        """(q, pose index, held still) at a tick: each pose's move, then its hold."""
        cfg = self.config
        k = int(np.searchsorted(self._pose_starts, tick, side="right")) - 1
        t, move = tick - self._pose_starts[k], cfg.pose_move_ticks(k)
        q_from = self.plan[k - 1].q if k > 0 else np.asarray(self.arm.REST, float)
        if t >= move:  # held: the same joints as the tick before
            return self.plan[k].q, k, True
        s = (t + 1) / move
        w = s * s * (3.0 - 2.0 * s)
        return q_from + (self.plan[k].q - q_from) * w, k, False

    def _step(self) -> SimTick:
        cfg, arm = self.config, self.arm
        q, k, still = self._joints_at(self.tick_index)
        arm.set_joints(q)
        T_world_board = self._board_pose_now()
        self._place_board(T_world_board)
        T_world_hand = self._hand_transform()
        if WRIST_CAMERA in self.rig.cameras:
            cam = self.rig.cameras[WRIST_CAMERA]
            T = T_world_hand @ self.T_hand_camera
            self.rig.cameras[WRIST_CAMERA] = dataclasses.replace(cam, T_world_camera=T, view_matrix=view_matrix_of(T))
        links = arm.link_transforms()
        agents = {"robot": WatchedAgent(np.array([T[:3, 3] for T in links.values()]), ("robot", "gripper"))}
        cameras, truth = self.rig.render(NEUTRAL_LIGHTING.kwargs(), agents, [("board", "board", None)])
        T_base_world = invert_transform(arm.T_world_base)
        for name, entry in truth.items():
            entry["T_base_camera"] = (T_base_world @ np.asarray(entry["T_world_camera"])).tolist()
            if name == WRIST_CAMERA:
                entry["T_gripper_camera"] = self.T_hand_camera.tolist()
                entry["gripper_frame"] = GRIPPER_FRAME
        velocity = (q - self._q_last) * cfg.fps
        self._q_last = q.copy()
        tf = tuple(Transform(PandaArm.BASE_FRAME, link, T_base_world @ T) for link, T in links.items())
        tick = SimTick(
            stamp_ns=int(round(self.tick_index * 1e9 / cfg.fps)), cameras=cameras, tf=tf,
            joint_names=PandaArm.JOINT_NAMES, joint_positions=tuple(float(v) for v in arm.q),
            joint_velocities=tuple(float(v) for v in velocity) + (0.0, 0.0),
            groundtruth={"cameras": truth,
                         "board": {**self.board_spec.as_dict(), "setup": cfg.setup, "T_world_board": T_world_board.tolist(),
                                   "mounted_on": GRIPPER_FRAME if cfg.setup == "eye-to-hand" else WORLD_FRAME,
                                   "planned_for": self.plan[k].camera},
                         "pose": {"index": k, "still": bool(still)}})
        self.tick_index += 1
        return tick
