"""Simulated RGB-D cameras: PyBullet TinyRenderer intrinsics, poses and sensor degradation.

The published intrinsics are what TinyRenderer really does, not the textbook OpenGL
mapping: a point on the optical axis lands at pixel (W/2, H/2 - 1) (measured; see
tests/test_geometry.py), which is (+0.5, -0.5) px from the OpenGL pixel-centre principal
point ((W-1)/2, (H-1)/2) that `CameraIntrinsics.from_opengl_projection` returns.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hrcdata.config import Range, check_knobs, knob, positive
from hrcdata.geometry import OPENGL_TO_OPENCV, CameraIntrinsics, invert_transform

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
    """Matrices for getCameraImage plus the matching OpenCV intrinsics and pose."""

    spec: CameraSpec
    width: int
    height: int
    view_matrix: tuple[float, ...]        # 16 floats, column-major, world -> OpenGL camera
    projection_matrix: tuple[float, ...]  # 16 floats, column-major
    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray            # OpenCV optical frame in the world


def tiny_renderer_intrinsics(projection_matrix, width: int, height: int) -> CameraIntrinsics:
    """Intrinsics of what ER_TINY_RENDERER renders with this projection matrix."""
    k = CameraIntrinsics.from_opengl_projection(projection_matrix, width, height)
    du, dv = TINY_RENDERER_PRINCIPAL_POINT_OFFSET
    return dataclasses.replace(k, cx=k.cx + du, cy=k.cy + dv)


def opencv_pose_from_view_matrix(view_matrix) -> np.ndarray:
    """T_world_camera (OpenCV optical frame) from PyBullet's column-major view matrix."""
    T_gl_world = np.asarray(view_matrix, dtype=float).reshape(4, 4, order="F")
    return invert_transform(T_gl_world) @ OPENGL_TO_OPENCV


def make_camera_model(pb, spec: CameraSpec, width: int, height: int, client: int) -> CameraModel:
    view = tuple(pb.computeViewMatrix(spec.eye, spec.target, spec.up, physicsClientId=client))
    proj = tuple(pb.computeProjectionMatrixFOV(spec.vertical_fov_deg, width / height, spec.near, spec.far,
                                               physicsClientId=client))
    return CameraModel(spec, width, height, view, proj, tiny_renderer_intrinsics(proj, width, height),
                       opencv_pose_from_view_matrix(view))


# ----------------------------------------------------------------------------- depth sensor
@dataclass(frozen=True)
class DepthSensorModel:
    """How the simulated depth sensor degrades the renderer's exact depth.

    noise_at_1m_m: std of the Gaussian depth error at 1 m; it grows with z² (stereo
    sensors: error ∝ z²/(f·baseline)). 0 gives exact depth rounded to millimetres.
    max_range_m: the sensor reports no depth beyond it: farther surfaces (and the
    background) read 0 = no depth, and so does a measurement that the noise pushes
    past it, so no published depth exceeds max_range_m.
    edge_threshold_m / edge_grazing_tan / edge_hole_probability: pixels whose 3x3
    neighbourhood spans more depth than max(edge_threshold_m, 2·edge_grazing_tan·z/fx)
    lose their depth with that probability (stereo matching fails at depth
    discontinuities and on surfaces seen at grazing angles: tan 6 ≈ 80°). The second
    term keeps the rule the same at any resolution: a tilted surface changes depth by
    z·tanθ/fx per pixel.
    dark_luminance / dark_hole_probability: pixels darker than this luminance (0-255)
    lose their depth with that probability (little texture / IR return).
    speckle_hole_fraction: share of pixels that drop out at random.
    The three hole causes are independent random events (separate draws).
    """

    noise_at_1m_m: float = knob(0.002, "depth noise std at 1 m (grows with z²)", Range(0.0), unit="m",
                                cli="--depth-noise")
    max_range_m: float = knob(4.0, "no depth beyond this range", positive(), unit="m")
    edge_threshold_m: float = knob(0.04, "depth step that counts as an edge", positive(), unit="m")
    edge_grazing_tan: float = knob(6.0, "tan of the grazing angle past which stereo fails", Range(0.0))
    edge_hole_probability: float = knob(0.8, "chance an edge pixel loses its depth", Range(0.0, 1.0))
    dark_luminance: float = knob(28.0, "luminance (0-255) below which a pixel is dark", Range(0.0, 255.0))
    dark_hole_probability: float = knob(0.6, "chance a dark pixel loses its depth", Range(0.0, 1.0))
    speckle_hole_fraction: float = knob(0.002, "share of pixels dropping out at random", Range(0.0, 1.0))

    def __post_init__(self):
        check_knobs(self)


class DepthDegrader:
    """Turns exact metric depth into REP 118 uint16 millimetres (0 = no depth), cheaply.

    Rendering must dominate a tick, so the per-frame random fields come from banks of
    seeded random numbers (two frames' worth each, thresholded once) read at a random
    offset every frame: two integer draws per frame instead of 2·H·W. Holes at depth
    edges use a 3x3 morphological gradient (cv2), dark surfaces the Rec. 601 luminance.
    Depth may mark "nothing rendered" with NaN or with any value beyond max_range_m.
    """

    def __init__(self, model: DepthSensorModel, height: int, width: int, seed, fx: float | None = None):
        self.model = model
        self.shape = (height, width)
        # Depth range over a 3x3 window that a surface at the grazing limit produces, per metre.
        self._grazing_per_m = np.float32(2.0 * model.edge_grazing_tan / fx) if fx else None
        self.rng = np.random.default_rng(seed)
        n = height * width
        # Noise in millimetres per (metre of depth)², ready to multiply by z².
        self._noise_bank = self.rng.standard_normal(2 * n, dtype=np.float32) * np.float32(model.noise_at_1m_m * 1000.0)
        # One uniform draw per hole cause, so the three causes are independent events of
        # their own probabilities (a pixel can lose its depth to several at once).
        def bank(probability: float) -> np.ndarray:
            return self.rng.random(2 * n, dtype=np.float32) < np.float32(probability)

        self._edge_bank = bank(model.edge_hole_probability)
        self._dark_bank = bank(model.dark_hole_probability)
        self._speckle_bank = bank(model.speckle_hole_fraction)
        self._kernel = np.ones((3, 3), np.uint8)

    def __call__(self, depth_m: np.ndarray, color: np.ndarray) -> np.ndarray:
        import cv2  # local: only the simulator needs it here

        model = self.model
        h, w = self.shape
        n = h * w
        k_noise, k_holes = (int(k) for k in self.rng.integers(0, n, size=2))

        z = np.asarray(depth_m, dtype=np.float32)
        valid = z <= np.float32(model.max_range_m)  # NaN compares False
        z0 = np.where(valid, z, np.float32(0.0))
        mm = z0 * np.float32(1000.0)
        if model.noise_at_1m_m > 0:
            noise = z0 * z0
            noise *= self._noise_bank[k_noise:k_noise + n].reshape(h, w)
            mm += noise
        # The range check also applies to the measurement: noise must not report depth
        # beyond max_range_m (compared after rounding to the published millimetres).
        np.rint(mm, out=mm)
        holes = ~valid
        holes |= mm > np.float32(np.floor(model.max_range_m * 1000.0))
        if model.speckle_hole_fraction > 0:
            holes |= self._speckle_bank[k_holes:k_holes + n].reshape(h, w)
        if model.edge_hole_probability > 0:
            # Morphological gradient of z0, where no depth reads 0: silhouettes against the
            # background count as edges too.
            gradient = cv2.morphologyEx(z0, cv2.MORPH_GRADIENT, self._kernel)
            threshold = np.float32(model.edge_threshold_m)
            if self._grazing_per_m is not None:
                threshold = np.maximum(threshold, z0 * self._grazing_per_m)
            holes |= (gradient > threshold) & self._edge_bank[k_holes:k_holes + n].reshape(h, w)
        if model.dark_hole_probability > 0:
            luminance = cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_RGB2GRAY)
            holes |= (luminance < np.float32(model.dark_luminance)) & self._dark_bank[k_holes:k_holes + n].reshape(h, w)
        np.clip(mm, 0, 65535, out=mm)
        out = mm.astype(np.uint16)
        out *= ~holes  # 0 = no depth; cheaper than boolean-mask assignment
        return out


def degrade_depth(depth_m: np.ndarray, color: np.ndarray, model: DepthSensorModel, seed=0,
                  fx: float | None = None) -> np.ndarray:
    """One-off degradation of a single frame (see DepthDegrader)."""
    return DepthDegrader(model, *np.shape(depth_m), seed, fx=fx)(depth_m, color)


# ----------------------------------------------------------------------------- lighting
@dataclass(frozen=True)
class Lighting:
    """Arguments of getCameraImage that set the light (TinyRenderer)."""

    direction: tuple[float, float, float]
    color: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float

    def kwargs(self) -> dict:
        return dict(lightDirection=list(self.direction), lightColor=list(self.color),
                    lightAmbientCoeff=self.ambient, lightDiffuseCoeff=self.diffuse,
                    lightSpecularCoeff=self.specular)


NEUTRAL_LIGHTING = Lighting(direction=(0.4, -0.3, 1.0), color=(1.0, 1.0, 1.0), ambient=0.6, diffuse=0.35, specular=0.05)


class LightingSchedule:
    """Lighting that differs between episodes (seeded) and drifts within one.

    variation 0 gives NEUTRAL_LIGHTING at all times; 1 gives the full range: light
    direction anywhere in the upper hemisphere above 30° elevation, tinted colour,
    ambient 0.35-0.75, plus a slow drift (period `drift_period_s`) and step changes
    (a lamp switched) at random times within the episode.
    """

    def __init__(self, variation: float, drift_period_s: float, switch_rate_per_min: float, seed):
        self.variation = float(variation)
        rng = np.random.default_rng(seed)
        v = self.variation
        base = NEUTRAL_LIGHTING
        azimuth = rng.uniform(-np.pi, np.pi)
        elevation = np.deg2rad(rng.uniform(30.0, 85.0))
        random_direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        base_dir = np.asarray(base.direction) / np.linalg.norm(base.direction)
        self._direction = (1 - v) * base_dir + v * random_direction
        self._color = (1 - v) * np.ones(3) + v * np.array([rng.uniform(0.8, 1.0), rng.uniform(0.8, 1.0), rng.uniform(0.7, 1.0)])
        self._ambient = (1 - v) * base.ambient + v * rng.uniform(0.35, 0.75)
        self._diffuse = (1 - v) * base.diffuse + v * rng.uniform(0.25, 0.6)
        self._specular = (1 - v) * base.specular + v * rng.uniform(0.0, 0.3)
        self._drift_period = float(drift_period_s)
        self._drift_phase = rng.uniform(0, 2 * np.pi)
        # Lamp switches: Poisson times over the first hour, each scaling ambient light.
        n = rng.poisson(max(switch_rate_per_min, 0.0) * 60.0) if v > 0 else 0
        self._switch_times = np.sort(rng.uniform(0, 3600.0, size=n))
        self._switch_gains = rng.uniform(0.7, 1.15, size=n)

    def at(self, t: float) -> Lighting:
        v = self.variation
        if v == 0:
            return NEUTRAL_LIGHTING
        phase = 2 * np.pi * t / self._drift_period + self._drift_phase
        swing = 0.35 * v * np.sin(phase)
        c, s = np.cos(swing), np.sin(swing)
        d = self._direction
        direction = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])  # turn about z
        k = int(np.searchsorted(self._switch_times, t, side="right"))
        gain = self._switch_gains[k - 1] if k > 0 else 1.0
        ambient = float(np.clip(self._ambient * gain * (1 + 0.1 * v * np.sin(0.5 * phase)), 0.05, 1.0))
        return Lighting(tuple(float(x) for x in direction), tuple(float(x) for x in self._color), ambient,
                        float(self._diffuse * gain), float(self._specular))
