"""Where a detected object is: its 3D centre from a box and registered depth.

The thesis (appendix A.4) found that a box's centre pixel, or a square ROI grown until
it had no missing depth, put onions 4-5 cm off; a circular ROI of about 85 % of the
box, with the depth taken as the mean of the ROI's 5th and 95th percentiles, kept the
error within 2 cm. `depth_roi_point` does that (method "thesis") and, as baselines,
the centre pixel ("center"), the ROI median ("median") and the ROI maximum ("max").

Then three corrections the thesis left implicit:
- Depth sees the object's near surface, not its centre. For a round object of radius
  r each estimator lands a known fraction of r in front of the centre (for a sphere
  seen through an ROI of fraction f, the depth at ROI radius ρ is z_c - r·sqrt(1 - ρ²),
  ρ² uniform on [0, f²]: the thesis estimator lands 0.77 r in front at f = 0.85, the
  centre pixel r). `surface_offset` computes that fraction for any estimator, and the
  radius comes from the class (`radius_m`) or, by default, from the box itself:
  r = (half the box's shorter side) · z_c / f, solved together with z_c.
- Pixels are undistorted before they are deprojected (`CameraIntrinsics.deproject`).
- With too little valid depth the ROI grows (to the ellipse inscribed in the box,
  never past it: beyond lies the belt, a wrong point), and then gives up: NaN. The
  same holds for an ROI whose depth spreads over more than the object could (an
  occluder or the background mixed in, `max_spread_m`), unless one depth layer holds
  most of the ROI (`majority_share`: the object; the fingers that hold it the minority).

Points go to the robot base frame with T_base_camera (`hrcdata.calibration`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, transform_points

ROI_METHODS = ("thesis", "center", "median", "max")


@dataclass(frozen=True)
class DepthROIConfig:
    """How a box becomes a depth (see module docstring).

    method: one of ROI_METHODS. roi_fraction: the ROI ellipse's axes as a share of the
    box's width and height (0.85: the thesis's circle for a square box).
    percentiles: the thesis's pair, averaged. grow_fractions: larger ROIs tried in
    turn when the first has fewer than min_valid_pixels valid pixels (or less than
    min_valid_share of its pixels). radius_m: the object's radius for the surface
    correction; None estimates it from the box, 0 turns the correction off.
    max_spread_m: NaN when the ROI's 5th-95th percentile depth range exceeds this
    plus the object's diameter (something else in the ROI); None skips the check.
    majority_share: with a spread too wide, use the ROI's dominant depth layer instead
    of NaN where it holds at least this share of the valid pixels (0: NaN always).
    """

    method: str = "thesis"
    roi_fraction: float = 0.85
    percentiles: tuple[float, float] = (5.0, 95.0)
    grow_fractions: tuple[float, ...] = (1.0,)
    min_valid_pixels: int = 4
    min_valid_share: float = 0.1
    radius_m: float | None = None
    max_spread_m: float | None = 0.05
    majority_share: float = 0.0

    def __post_init__(self):
        if self.method not in ROI_METHODS:
            raise ValueError(f"method must be one of {', '.join(ROI_METHODS)}, got {self.method!r}")
        fractions = (self.roi_fraction, *self.grow_fractions)
        if not all(0 < f <= 1.0 for f in fractions):
            raise ValueError(f"ROI fractions must be in (0, 1] (never past the box), got {fractions}")
        lo, hi = self.percentiles
        if not 0 <= lo <= hi <= 100:
            raise ValueError(f"percentiles must satisfy 0 <= lo <= hi <= 100, got {self.percentiles}")
        if not 0.0 <= self.majority_share <= 1.0:
            raise ValueError(f"majority_share must be in [0, 1], got {self.majority_share}")
        if self.radius_m is not None and self.radius_m < 0:
            raise ValueError(f"radius_m must be >= 0 or None, got {self.radius_m}")


def _estimate(depths: np.ndarray, config: DepthROIConfig) -> float:
    if config.method == "thesis":
        lo, hi = np.percentile(depths, config.percentiles)
        return 0.5 * (lo + hi)
    if config.method == "median":
        return float(np.median(depths))
    if config.method == "max":
        return float(np.max(depths))
    raise ValueError(config.method)  # "center" has no ROI statistic


@lru_cache(maxsize=64)  # the same few (config, fraction) pairs for every box of a run
def surface_offset(config: DepthROIConfig, roi_fraction: float | None = None) -> float:
    """How far in front of a sphere's centre the estimator lands, in sphere radii.

    Evaluated on the sphere's depth profile over the ROI (module docstring) with the
    estimator itself, so every method gets its own exact correction."""
    if config.method == "center":
        return 1.0
    f = config.roi_fraction if roi_fraction is None else roi_fraction
    rho2 = (np.arange(20000) + 0.5) / 20000 * f * f  # area-uniform over the ROI disc
    return float(-_estimate(-np.sqrt(1.0 - rho2), config))


def ellipse_roi(box, fraction: float, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Pixel rows and columns inside the ellipse of `fraction` of the box (u0, v0, u1, v1)."""
    u0, v0, u1, v1 = (float(c) for c in box)
    cu, cv = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    au, av = max(0.5 * fraction * (u1 - u0), 0.5), max(0.5 * fraction * (v1 - v0), 0.5)
    h, w = shape
    cols = np.arange(max(int(np.floor(cu - au)), 0), min(int(np.ceil(cu + au)) + 1, w))
    rows = np.arange(max(int(np.floor(cv - av)), 0), min(int(np.ceil(cv + av)) + 1, h))
    if len(cols) == 0 or len(rows) == 0:
        return np.empty(0, int), np.empty(0, int)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    inside = ((cc - cu) / au) ** 2 + ((rr - cv) / av) ** 2 <= 1.0
    return rr[inside], cc[inside]


@dataclass(frozen=True)
class ROIDepth:
    """The depth a box gave, before deprojection: surface depth (NaN if none), the ROI
    fraction that had enough valid pixels, how many it had, and why not when NaN."""

    depth_m: float
    roi_fraction: float
    valid_pixels: int
    reason: str = ""


def roi_depth(box, depth_m: np.ndarray, config: DepthROIConfig = DepthROIConfig()) -> ROIDepth:
    """The surface depth of a box by the configured estimator (no radius correction)."""
    h, w = depth_m.shape
    u0, v0, u1, v1 = (float(c) for c in box)
    if config.method == "center":
        c, r = int(round(0.5 * (u0 + u1))), int(round(0.5 * (v0 + v1)))
        z = float(depth_m[r, c]) if 0 <= r < h and 0 <= c < w else np.nan
        ok = np.isfinite(z) and z > 0
        return ROIDepth(z if ok else np.nan, 0.0, int(ok), "" if ok else "no depth at the centre pixel")
    reason = "box outside the image"
    for fraction in (config.roi_fraction, *config.grow_fractions):
        rows, cols = ellipse_roi(box, fraction, (h, w))
        if len(rows) == 0:
            continue
        values = depth_m[rows, cols]
        values = values[np.isfinite(values) & (values > 0)]
        if len(values) < max(config.min_valid_pixels, config.min_valid_share * len(rows)):
            reason = f"{len(values)} of {len(rows)} ROI pixels have depth"
            continue
        return ROIDepth(_estimate(values, config), fraction, len(values))
    return ROIDepth(np.nan, np.nan, 0, reason)


def _roi_values(box, depth_m, fraction) -> np.ndarray:
    rows, cols = ellipse_roi(box, fraction, depth_m.shape)
    values = depth_m[rows, cols]
    return values[np.isfinite(values) & (values > 0)]


def _spread_ok(values, radius, config: DepthROIConfig) -> bool:
    lo, hi = np.percentile(values, (5.0, 95.0))
    return hi - lo <= config.max_spread_m + 2.0 * radius


def _majority_depth(values, radius, config: DepthROIConfig) -> float:
    """The estimator over the ROI's dominant depth layer: the pixels within half the
    allowed spread of the ROI median, when they are at least `majority_share` of the
    valid ones; else NaN. A detector's box is the object's visible part, so the object
    fills most of its ROI and what else shows there (fingers holding it, a hand in
    front, the gripper behind) is the minority, cut away. An occluder that covered
    most of a box's ROI would be taken for the object: hence a share well over half."""
    keep = np.abs(values - np.median(values)) <= 0.5 * (config.max_spread_m + 2.0 * radius)
    if keep.sum() < max(config.min_valid_pixels, config.majority_share * len(values)):
        return np.nan
    return _estimate(values[keep], config)


def depth_roi_point(box, depth_m: np.ndarray, intrinsics: CameraIntrinsics,
                    config: DepthROIConfig = DepthROIConfig()) -> np.ndarray:
    """The object's centre [3] in the camera's optical frame, or NaN [3] where the
    depth cannot say (module docstring)."""
    found = roi_depth(box, depth_m, config)
    if not np.isfinite(found.depth_m):
        return np.full(3, np.nan)
    u0, v0, u1, v1 = (float(c) for c in box)
    uc, vc = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    offset = surface_offset(config, found.roi_fraction if config.method != "center" else None)
    # The radius the box implies: r = s·z_c, s = half the box's shorter side over the
    # focal length; with z_c = z_surface + offset·r both follow at once.
    s = 0.5 * min(u1 - u0, v1 - v0) / max(intrinsics.fx, intrinsics.fy)
    box_radius = s * found.depth_m / max(1.0 - offset * s, 1e-3)
    radius = box_radius if config.radius_m is None else config.radius_m
    depth = found.depth_m
    if config.max_spread_m is not None and config.method != "center":
        values = _roi_values(box, depth_m, found.roi_fraction)
        if not _spread_ok(values, max(radius, box_radius), config):
            depth = _majority_depth(values, max(radius, box_radius), config) if config.majority_share > 0 else np.nan
            if not np.isfinite(depth):
                return np.full(3, np.nan)
    return intrinsics.deproject(uc, vc, depth + offset * radius)


def localise_boxes(boxes, depth_m: np.ndarray, intrinsics: CameraIntrinsics, T_base_camera: np.ndarray,
                   config: DepthROIConfig = DepthROIConfig()) -> np.ndarray:
    """[N, 3] object centres in the robot base frame (NaN rows without depth) for
    boxes [N, 4] (u0, v0, u1, v1) in one registered depth image."""
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    if depth_m.shape != (intrinsics.height, intrinsics.width):
        raise BadInputError(f"depth image is {depth_m.shape[1]}x{depth_m.shape[0]} but the camera is "
                            f"{intrinsics.width}x{intrinsics.height}; depth must be registered to colour")
    points = np.array([depth_roi_point(b, depth_m, intrinsics, config) for b in boxes]).reshape(-1, 3)
    return transform_points(T_base_camera, points)


def require_valid_depth(depth_m: np.ndarray, where: str) -> None:
    """One clear line for an image that has no depth at all (a dead or unregistered
    depth stream), where every localisation would be NaN."""
    if not np.any(np.isfinite(depth_m) & (depth_m > 0)):
        raise BadInputError(f"{where}: the depth image has no valid pixel (all 0 or NaN); check that the depth "
                            "stream is recorded and registered to colour")
