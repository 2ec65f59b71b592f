"""Rigid transforms, pinhole cameras and depth conversions.

Conventions (used everywhere in hrcdata):
- A transform `T_a_b` is a 4x4 homogeneous matrix mapping points in frame b to frame a
  (p_a = T_a_b @ p_b). So `T_base_camera` places the camera in the robot base frame.
- Camera frames follow OpenCV / ROS optical frames: x right, y down, z forward.
  PyBullet / OpenGL cameras (y up, looking down -z) are converted with
  `OPENGL_TO_OPENCV`.
- Quaternions are (x, y, z, w), the ROS and PyBullet order.
- Depth is metric distance along the optical axis (z), not along the ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Right-multiplying an OpenGL camera pose by this gives the OpenCV camera pose
# (flip y and z axes); it is its own inverse.
OPENGL_TO_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])


# ----------------------------------------------------------------------------- transforms
def make_transform(rotation: np.ndarray | None = None, translation=None) -> np.ndarray:
    """4x4 transform from a 3x3 rotation matrix and a translation (defaults: identity)."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = np.asarray(rotation, dtype=float)
    if translation is not None:
        T[:3, 3] = np.asarray(translation, dtype=float)
    return T


def quat_to_matrix(q) -> np.ndarray:
    """3x3 rotation of a unit (x, y, z, w) quaternion (closed form, no normalisation:
    scipy's Rotation costs more than the whole conversion in the simulator's hot path)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_to_quat(rotation) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a 3x3 rotation matrix (Shepperd's method).

    Why not scipy's Rotation.from_matrix: it costs ~0.3 ms per call (an SVD per
    matrix), which made /tf of a 10-link arm the recorder's largest cost after compression.
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(rotation, dtype=float)[:3, :3].tolist()
    trace = m00 + m11 + m22
    # Divide by the largest of 4w², 4x², 4y², 4z² for accuracy near 180° turns.
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    norm = math.sqrt(sum(c * c for c in q))
    sign = -1.0 if q[3] < 0 else 1.0
    return tuple(sign * c / norm for c in q)


def transform_from_pose(position, quaternion_xyzw) -> np.ndarray:
    """4x4 transform from a position and an (x, y, z, w) quaternion (normalised first,
    as recordings from other tools may carry slightly non-unit ones)."""
    q = np.asarray(quaternion_xyzw, dtype=float)
    return make_transform(quat_to_matrix(q / np.linalg.norm(q)), position)


def pose_from_transform(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position [3], quaternion xyzw [4], w >= 0) of a 4x4 transform."""
    T = np.asarray(T, dtype=float)
    return T[:3, 3].copy(), np.array(matrix_to_quat(T[:3, :3]))


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform (exact, no general matrix inverse)."""
    T = np.asarray(T, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    inv = np.eye(4)
    inv[:3, :3] = R.T
    inv[:3, 3] = -R.T @ t
    return inv


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to points of shape [..., 3]."""
    points = np.asarray(points, dtype=float)
    return points @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]


# ----------------------------------------------------------------------------- cameras
@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics with optional plumb-bob distortion (k1, k2, t1, t2, k3)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not (np.isfinite([self.fx, self.fy, self.cx, self.cy]).all() and self.fx > 0 and self.fy > 0):
            raise ValueError(f"focal lengths must be positive and finite, got fx={self.fx} fy={self.fy}")
        object.__setattr__(self, "distortion", tuple(float(d) for d in self.distortion))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def P(self) -> np.ndarray:
        """3x4 projection matrix of a monocular camera, as in sensor_msgs/CameraInfo."""
        return np.hstack([self.K, np.zeros((3, 1))])

    @classmethod
    def from_K(cls, K, width: int, height: int, distortion=None) -> "CameraIntrinsics":
        K = np.asarray(K, dtype=float).reshape(3, 3)
        d = (0.0,) * 5 if distortion is None or len(distortion) == 0 else tuple(distortion)
        return cls(int(width), int(height), K[0, 0], K[1, 1], K[0, 2], K[1, 2], d)

    @classmethod
    def from_opengl_projection(cls, projection_matrix, width: int, height: int) -> "CameraIntrinsics":
        """Intrinsics of an OpenGL projection matrix as PyBullet returns it.

        PyBullet gives the 4x4 matrix as 16 floats in column-major order. With image
        rows counted from the top (OpenCV), fx = P00·W/2, fy = P11·H/2 and the
        principal point is offset from the centre by the matrix's skew terms.

        Pixel centres follow OpenCV (pixel i is centred at coordinate i), so a centred
        projection gives ((W-1)/2, (H-1)/2), what a standard OpenGL rasteriser (EGL)
        renders. PyBullet's TinyRenderer is off by (+0.5, -0.5) px from that:
        `hrcdata.sim.camera.tiny_renderer_intrinsics` applies that correction.
        """
        P = np.asarray(projection_matrix, dtype=float).reshape(4, 4, order="F")
        fx = P[0, 0] * width / 2.0
        fy = P[1, 1] * height / 2.0
        # P[0,2] and P[1,2] shift the principal point in NDC (OpenGL y points up); NDC -1
        # is the left/top edge of pixel 0, i.e. OpenCV coordinate -0.5.
        cx = (1.0 - P[0, 2]) * width / 2.0 - 0.5
        cy = (1.0 + P[1, 2]) * height / 2.0 - 0.5
        return cls(int(width), int(height), fx, fy, cx, cy)

    @property
    def distorted(self) -> bool:
        return any(d != 0.0 for d in self.distortion)

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """Pixel coordinates [..., 2] of camera-frame points [..., 3], distorted by the
        plumb-bob model (k1, k2, p1, p2, k3) where the camera has distortion."""
        p = np.asarray(points_camera, dtype=float)
        x, y = p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]
        if self.distorted:
            k1, k2, p1, p2, k3 = self.distortion
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            x, y = (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                    y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)
        return np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=-1)

    def normalised_rays(self, u, v) -> np.ndarray:
        """Undistorted normalised coordinates (x/z, y/z) [..., 2] of pixels (u, v).

        With distortion the plumb-bob model is inverted iteratively (OpenCV's
        undistortPointsIter, to 1e-12), so a pixel far off-centre is not left off by
        the few tenths of a pixel a fixed 5 iterations can leave."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        if not self.distorted:
            return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy], axis=-1)
        import cv2  # local: the core imports no OpenCV unless a camera is distorted

        pts = np.stack([u, v], axis=-1).reshape(-1, 1, 2)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        xy = cv2.undistortPointsIter(pts, self.K, np.asarray(self.distortion, float), None, None, criteria)
        return xy.reshape(*u.shape, 2)

    def deproject(self, u, v, depth) -> np.ndarray:
        """Camera-frame points [..., 3] of (distorted) pixels (u, v) with metric depth z."""
        u, v, z = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(depth, float))
        xy = self.normalised_rays(u, v)
        return np.stack([xy[..., 0] * z, xy[..., 1] * z, z], axis=-1)


def opengl_depth_to_metric(depth_buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric depth along the optical axis from an OpenGL depth buffer d in [0, 1].

    z = far·near / (far − (far − near)·d); d = 1 (nothing rendered) maps to `far`.
    """
    d = np.asarray(depth_buffer, dtype=np.float64)
    return far * near / (far - (far - near) * d)


def depth_m_to_mm_u16(depth_m: np.ndarray) -> np.ndarray:
    """REP 118 16UC1 millimetres: round to mm, 0 for missing/NaN/out-of-range depth."""
    d = np.asarray(depth_m, dtype=np.float64)
    mm = np.where(np.isfinite(d) & (d > 0), np.rint(d * 1000.0), 0.0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


def depth_mm_u16_to_m(depth_mm: np.ndarray) -> np.ndarray:
    """Metres as float32 from 16UC1 millimetres; 0 (no depth) becomes NaN."""
    d = np.asarray(depth_mm).astype(np.float32) / 1000.0
    d[np.asarray(depth_mm) == 0] = np.nan
    return d
