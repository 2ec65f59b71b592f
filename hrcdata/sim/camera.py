"""Simulated cameras: PyBullet TinyRenderer intrinsics and OpenCV poses.

The published intrinsics are what TinyRenderer really does, not the textbook OpenGL
mapping: a point on the optical axis lands at pixel (W/2, H/2 - 1) (measured; see
tests/test_geometry.py), which is (+0.5, -0.5) px from the OpenGL pixel-centre principal
point ((W-1)/2, (H-1)/2) that `CameraIntrinsics.from_opengl_projection` returns.

A camera with lens distortion publishes K (its field of view) with D, and renders
with a slightly wider pinhole `render_intrinsics` that the rig warps into the
distorted image (`hrcdata.sim.lens`). The sensor models are in `color` and `depth`,
the light in `lighting`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hrcdata.geometry import OPENGL_TO_OPENCV, CameraIntrinsics, invert_transform
from hrcdata.sim.lens import PLUMB_BOB_ZERO, render_focal_scale

# (du, dv) to add to the OpenGL principal point for TinyRenderer (see module docstring).
TINY_RENDERER_PRINCIPAL_POINT_OFFSET = (0.5, -0.5)


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera placed by eye / target / up (world frame, metres); `observes`
    names the agents it is mounted to see (its occlusion ground truth is about them)."""

    name: str
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    vertical_fov_deg: float = 58.0
    near: float = 0.1
    far: float = 6.0
    observes: tuple[str, ...] = ()

    def __post_init__(self):
        if not 1.0 < self.vertical_fov_deg < 170.0:
            raise ValueError(f"{self.name}: vertical_fov_deg must be in (1, 170), got {self.vertical_fov_deg}")
        if not 0 < self.near < self.far:
            raise ValueError(f"{self.name}: need 0 < near < far, got near={self.near} far={self.far}")
        forward = np.subtract(self.target, self.eye)
        if np.linalg.norm(forward) < 1e-6 or np.linalg.norm(np.cross(forward, self.up)) < 1e-6:
            raise ValueError(f"{self.name}: eye, target and up must span a frame (target != eye, up not along the view)")


@dataclass(frozen=True)
class CameraModel:
    """Matrices for getCameraImage plus the matching OpenCV intrinsics and pose.

    intrinsics: what the camera publishes (K and D of its images); render_intrinsics:
    the pinhole getCameraImage renders with (equal to intrinsics without distortion).
    """

    spec: CameraSpec
    width: int
    height: int
    view_matrix: tuple[float, ...]        # 16 floats, column-major, world -> OpenGL camera
    projection_matrix: tuple[float, ...]  # 16 floats, column-major, of the render
    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray            # OpenCV optical frame in the world
    render_intrinsics: CameraIntrinsics | None = None

    def __post_init__(self):
        if self.render_intrinsics is None:
            object.__setattr__(self, "render_intrinsics", self.intrinsics)


def tiny_renderer_intrinsics(projection_matrix, width: int, height: int) -> CameraIntrinsics:
    """Intrinsics of what ER_TINY_RENDERER renders with this projection matrix."""
    k = CameraIntrinsics.from_opengl_projection(projection_matrix, width, height)
    du, dv = TINY_RENDERER_PRINCIPAL_POINT_OFFSET
    return dataclasses.replace(k, cx=k.cx + du, cy=k.cy + dv)


def opencv_pose_from_view_matrix(view_matrix) -> np.ndarray:
    """T_world_camera (OpenCV optical frame) from PyBullet's column-major view matrix."""
    T_gl_world = np.asarray(view_matrix, dtype=float).reshape(4, 4, order="F")
    return invert_transform(T_gl_world) @ OPENGL_TO_OPENCV


def make_camera_model(pb, spec: CameraSpec, width: int, height: int, client: int,
                      distortion=PLUMB_BOB_ZERO) -> CameraModel:
    """The camera of `spec` at this size; with `distortion` (plumb-bob k1, k2, p1, p2,
    k3) it publishes K of spec's field of view with D and renders a wider pinhole."""
    view = tuple(pb.computeViewMatrix(spec.eye, spec.target, spec.up, physicsClientId=client))
    proj = tuple(pb.computeProjectionMatrixFOV(spec.vertical_fov_deg, width / height, spec.near, spec.far,
                                               physicsClientId=client))
    pinhole = tiny_renderer_intrinsics(proj, width, height)
    T = opencv_pose_from_view_matrix(view)
    if not np.any(distortion):
        return CameraModel(spec, width, height, view, proj, pinhole, T)
    published = dataclasses.replace(pinhole, distortion=tuple(float(d) for d in distortion))
    scale = render_focal_scale(pinhole.K, distortion, width, height)
    fov = 2.0 * np.degrees(np.arctan(np.tan(np.radians(spec.vertical_fov_deg) / 2.0) / scale))
    render_proj = tuple(pb.computeProjectionMatrixFOV(fov, width / height, spec.near, spec.far, physicsClientId=client))
    return CameraModel(spec, width, height, view, render_proj, published, T,
                       tiny_renderer_intrinsics(render_proj, width, height))


