"""Lens distortion for a pinhole renderer: what camera_info's D says, in the pixels.

PyBullet renders an ideal pinhole image. A real colour camera's lens bends rays
(radial k1, k2, k3 and tangential p1, p2: OpenCV's / ROS's plumb-bob model), and its
camera_info publishes K and D so that `cv2.undistort(image, K, D)` recovers a pinhole
image with K. `DistortionWarp` makes that true of our images: it renders with a
pinhole `render_K` slightly wider than K (so that every distorted pixel finds its
source inside the render) and warps the render into the distorted image:

    distorted pixel p -> x_d = K^-1 p -> x_u = undistort(x_d; D) -> render pixel render_K x_u

Colour is resampled bilinearly, depth and label images by the nearest pixel (a depth
or an id is never blended across an edge). Undistorting the warped image with the
published (K, D) maps it back onto the pinhole geometry of K; the depth values are
z along the optical axis, unchanged by the warp (render_K and K share the axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

PLUMB_BOB_ZERO = (0.0, 0.0, 0.0, 0.0, 0.0)


def draw_distortion(rng: np.random.Generator, strength: float) -> tuple[float, float, float, float, float]:
    """Plumb-bob coefficients (k1, k2, p1, p2, k3) of a small colour-camera lens.

    strength 1 gives mild barrel distortion (k1 in [-0.08, -0.02], k2 in [-0.01, 0.04],
    |p1|, |p2| <= 1e-3; ~2 % radial shift at a 640x480 corner with a 42° vertical field
    of view, ~8 px), the order of what a RealSense colour imager's factory calibration
    reports; 0 gives a pinhole (all zeros, and no warp at all).
    """
    if strength <= 0:
        return PLUMB_BOB_ZERO
    k1 = rng.uniform(-0.08, -0.02)
    k2 = rng.uniform(-0.01, 0.04)
    p1, p2 = rng.uniform(-1e-3, 1e-3, size=2)
    return tuple(float(strength * c) for c in (k1, k2, p1, p2, 0.0))


def undistorted_normalised(points_px: np.ndarray, K: np.ndarray, D) -> np.ndarray:
    """Ideal normalised coordinates [N, 2] of distorted pixel coordinates [N, 2]
    (iterated to 1e-9, not cv2.undistortPoints' default five rounds)."""
    pts = np.ascontiguousarray(points_px, dtype=np.float64).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    return cv2.undistortPointsIter(pts, K, np.asarray(D, np.float64), None, None, criteria).reshape(-1, 2)


def render_focal_scale(K: np.ndarray, D, width: int, height: int, margin_px: float = 1.0) -> float:
    """The largest s such that a pinhole render with focal lengths s·(fx, fy) and K's
    principal point holds the source of every distorted pixel, `margin_px` inside
    (bilinear sampling reads the next pixel too). 1 for no distortion."""
    if not np.any(D):
        return 1.0
    u = np.arange(width, dtype=np.float64)
    v = np.arange(height, dtype=np.float64)
    border = np.concatenate([np.c_[u, np.zeros_like(u)], np.c_[u, np.full_like(u, height - 1)],
                             np.c_[np.zeros_like(v), v], np.c_[np.full_like(v, width - 1), v]])
    x = undistorted_normalised(border, K, D)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    # Room on each side of the principal point, in pixels, for |x|·s·f.
    room_x = np.where(x[:, 0] > 0, width - 1 - margin_px - cx, cx - margin_px)
    room_y = np.where(x[:, 1] > 0, height - 1 - margin_px - cy, cy - margin_px)
    with np.errstate(divide="ignore"):
        s = np.minimum(room_x / np.abs(x[:, 0] * fx), room_y / np.abs(x[:, 1] * fy))
    return float(np.min(s[np.isfinite(s)]))


@dataclass
class DistortionWarp:
    """Resampling maps from a pinhole render (render_K) to the distorted image (K, D)."""

    K: np.ndarray
    D: tuple[float, ...]
    render_K: np.ndarray
    width: int
    height: int

    def __post_init__(self):
        self.identity = not np.any(self.D) and np.allclose(self.K, self.render_K)
        if self.identity:
            return
        uu, vv = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        x = undistorted_normalised(np.c_[uu.ravel(), vv.ravel()], self.K, self.D)
        src = x * [self.render_K[0, 0], self.render_K[1, 1]] + [self.render_K[0, 2], self.render_K[1, 2]]
        map_x = src[:, 0].reshape(self.height, self.width).astype(np.float32)
        map_y = src[:, 1].reshape(self.height, self.width).astype(np.float32)
        # Fixed-point maps: cv2.remap is ~2x faster with them, to 1/32 px.
        self._linear = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
        self._nearest = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2, nninterpolation=True)

    def color(self, image: np.ndarray) -> np.ndarray:
        """Bilinear resampling (uint8 or float images, any channel count)."""
        if self.identity:
            return image
        return cv2.remap(image, *self._linear, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def nearest(self, image: np.ndarray) -> np.ndarray:
        """Nearest-pixel resampling (depth, labels: never blended across an edge)."""
        if self.identity:
            return image
        return cv2.remap(image, self._nearest[0], None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)


def project_points(points_camera: np.ndarray, K: np.ndarray, D) -> np.ndarray:
    """Pixels [..., 2] of camera-frame points [..., 3] through the plumb-bob lens
    (cv2.projectPoints' model, in numpy: it is called per frame for a few points)."""
    p = np.asarray(points_camera, dtype=float)
    x, y = p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]
    k1, k2, p1, p2, k3 = (tuple(D) + (0.0,) * 5)[:5]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=-1)
