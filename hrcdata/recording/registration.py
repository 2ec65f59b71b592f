"""Depth registered into the colour camera on read, where the recording did not.

A depth camera that is not the colour camera (the librealsense SDK's recordings, the
RealSense driver without `align_depth`, the Azure Kinect's raw depth) sees the scene
from elsewhere and with other intrinsics (a D435 at 640x480: depth fx ~390, colour fx
~613). Pairing its pixels with colour pixels by index would be wrong everywhere.

`DepthRegistration` maps each depth pixel into the colour image: deproject it with the
depth intrinsics at its depth, move the point with T_color_depth (the depth->colour
extrinsic; p_color = T_color_depth · p_depth), project it with the colour intrinsics.
A depth pixel covers the colour pixels between the projections of its two opposite
corners (the footprint librealsense's own alignment fills), so a depth camera of lower
resolution leaves no holes; where several depth pixels land on one colour pixel the
nearest wins (a z-buffer: the surface in front occludes what is behind it). The value
stored is the point's depth along the colour camera's optical axis; colour pixels no
depth pixel reaches are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics

# Distortion models whose coefficients OpenCV's model applies as they are (ROS's
# plumb_bob and rational_polynomial; librealsense's name for plumb-bob).
OPENCV_MODELS = {"plumb_bob", "rational_polynomial", "brown conrady", "brown_conrady", ""}
# Colour pixels one depth pixel may cover along each axis. A footprint is ~1-2 px for
# real depth cameras; only a point grazing the colour camera makes it larger, and
# filling such a smear would paint one depth over much of the image.
MAX_FOOTPRINT_PX = 8


def _check_model(intrinsics: CameraIntrinsics, model: str, what: str) -> bool:
    """True where the lens is distorted (coefficients not all zero)."""
    distorted = any(intrinsics.distortion)
    if distorted and model.strip().lower() not in OPENCV_MODELS:
        raise BadInputError(
            f"{what}: distortion model {model!r} with non-zero coefficients cannot be registered on read "
            f"(supported: plumb_bob, rational_polynomial); record aligned depth instead"
        )
    return distorted


def _rays(intrinsics: CameraIntrinsics, u: np.ndarray, v: np.ndarray, distorted: bool) -> np.ndarray:
    """Camera-frame rays [..., 3] with z = 1 through pixel coordinates (u, v)."""
    if distorted:
        import cv2

        points = np.stack([u.ravel(), v.ravel()], axis=-1).astype(np.float64).reshape(-1, 1, 2)
        normalised = cv2.undistortPoints(points, intrinsics.K, np.asarray(intrinsics.distortion, float)).reshape(-1, 2)
        x, y = normalised[:, 0].reshape(u.shape), normalised[:, 1].reshape(u.shape)
    else:
        x, y = (u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy
    return np.stack([x, y, np.ones_like(x)], axis=-1)


@dataclass(frozen=True)
class DepthRegistration:
    """Registers depth images of one depth camera into one colour camera."""

    depth: CameraIntrinsics
    color: CameraIntrinsics
    T_color_depth: np.ndarray
    depth_model: str = "plumb_bob"
    color_model: str = "plumb_bob"
    extrinsic_source: str = ""  # where T_color_depth came from, for `record info`
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        T = np.asarray(self.T_color_depth, dtype=float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError("T_color_depth must be a finite 4x4 transform")
        object.__setattr__(self, "T_color_depth", T)
        depth_distorted = _check_model(self.depth, self.depth_model, "depth camera")
        self._cache["color_distorted"] = _check_model(self.color, self.color_model, "colour camera")
        h, w = self.depth.height, self.depth.width
        v, u = np.mgrid[0:h, 0:w].astype(np.float64)
        cv_, cu = np.mgrid[0 : h + 1, 0 : w + 1].astype(np.float64) - 0.5
        self._cache["centres"] = _rays(self.depth, u, v, depth_distorted)  # [h, w, 3]
        self._cache["corners"] = _rays(self.depth, cu, cv_, depth_distorted)  # [h+1, w+1, 3]

    @property
    def is_identity(self) -> bool:
        """Depth already in the colour camera's pixels (same intrinsics, no motion)."""
        return self.depth == self.color and np.allclose(self.T_color_depth, np.eye(4), atol=1e-12)

    def _project(self, points: np.ndarray) -> np.ndarray:
        """Colour pixel coordinates [n, 2] of colour-frame points [n, 3] (z > 0)."""
        k = self.color
        if self._cache["color_distorted"]:
            import cv2

            pixels, _ = cv2.projectPoints(points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k.K, np.asarray(k.distortion, float))
            return pixels.reshape(-1, 2)
        z = points[:, 2]
        return np.stack([k.fx * points[:, 0] / z + k.cx, k.fy * points[:, 1] / z + k.cy], axis=-1)

    def register(self, depth_m: np.ndarray) -> np.ndarray:
        """float32 [H, W] depth in the colour camera (metres, NaN where none) of a
        depth image [h, w] in metres (NaN where none)."""
        if depth_m.shape != (self.depth.height, self.depth.width):
            raise BadInputError(
                f"depth image is {depth_m.shape[1]}x{depth_m.shape[0]}, its camera_info says {self.depth.width}x{self.depth.height}"
            )
        if self.is_identity:
            return depth_m.astype(np.float32, copy=True)
        R, t = self.T_color_depth[:3, :3], self.T_color_depth[:3, 3]
        valid = np.isfinite(depth_m) & (depth_m > 0)
        z = depth_m[valid].astype(np.float64)[:, None]
        centres = self._cache["centres"][valid] * z @ R.T + t
        corners = self._cache["corners"]
        first = corners[:-1, :-1][valid] * z @ R.T + t
        second = corners[1:, 1:][valid] * z @ R.T + t
        z_color = centres[:, 2]
        ahead = (z_color > 0) & (first[:, 2] > 0) & (second[:, 2] > 0)
        z_color, first, second = z_color[ahead], first[ahead], second[ahead]
        p0, p1 = self._project(first), self._project(second)
        # Pixel i spans coordinates [i - 0.5, i + 0.5): the pixels a footprint covers.
        lo = np.floor(np.minimum(p0, p1) + 0.5).astype(np.int64)
        hi = np.floor(np.maximum(p0, p1) + 0.5).astype(np.int64)
        W, H = self.color.width, self.color.height
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [W - 1, H - 1])
        inside = (lo[:, 0] <= hi[:, 0]) & (lo[:, 1] <= hi[:, 1])
        lo, hi, z_color = lo[inside], hi[inside], z_color[inside]
        out = np.full(H * W, np.inf)
        span = np.minimum(hi - lo + 1, MAX_FOOTPRINT_PX)
        for dy in range(int(span[:, 1].max(initial=0))):
            for dx in range(int(span[:, 0].max(initial=0))):
                covered = (dx < span[:, 0]) & (dy < span[:, 1])
                index = (lo[covered, 1] + dy) * W + lo[covered, 0] + dx
                np.minimum.at(out, index, z_color[covered])
        out[np.isinf(out)] = np.nan
        return out.reshape(H, W).astype(np.float32)
