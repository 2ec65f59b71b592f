"""A RealSense D435-like active-stereo depth sensor applied to the renderer's exact depth.

The D435 measures disparity between a left and a right infrared imager (50 mm apart)
and reports depth z = f·B / d in millimetres (0 = no depth), with the left imager as
the reference (Intel RealSense D400 Series datasheet, doc. 337029: "invalid depth
band" and the depth-quality section). What that does to depth, and what this model
reproduces, in the order applied:

- Noise in disparity, not in depth: d + σ_d·n, so the depth error grows with z²
  (σ_z = z²·σ_d / (f·B)); n is spatially correlated (stereo matching averages over a
  window), a Gaussian-filtered field scaled back to unit variance.
- One-sided occlusion shadows: background just left of a foreground object is seen
  by the left imager but hidden from the right one, so it has no depth; the band is
  as wide as the disparity step, f·B·(1/z_near − 1/z_far) pixels, and lies on the
  same side for every object (where the datasheet's invalid band lies too).
- Depth edges: the matching window straddles both sides, so an edge pixel either
  reads a depth in between (a "flying pixel") or fails; surfaces seen at grazing
  angles fail the same way (`edge_grazing_tan`, so the rule is resolution-free).
- A gradual range fall-off: fewer and fewer pixels have depth beyond
  `range_falloff_start_m`, none beyond `max_range_m` (nor below `min_range_m`).
- Dropouts that depend on the surface (per-pixel probability the rig passes in:
  shiny metal, black rubber; blob-shaped like real ones) and random speckle - never on
  the visible colour: the projector's infrared pattern does not care about paint, so
  a dark blemish keeps its depth.

Per-frame random fields are windows at random offsets into seeded banks of twice
the image size in each direction, so a frame costs a few integer draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtr

from hrcdata.config import Range, check_knobs, knob, positive


@dataclass(frozen=True)
class DepthSensorModel:
    """How the simulated D435-like sensor degrades exact depth (module docstring).

    The noise is set as its RMS at 1 m, σ_1 (the CLI's --depth-noise), and applied as
    disparity noise of σ_d = σ_1·f·B pixels, so σ_z = σ_1·z² to first order.
    Each effect can be switched off: noise_at_1m_m 0 (exact depth rounded to mm), occlusion_shadows False, flying_pixel_probability and edge_hole_probability 0,
    range_falloff_start_m = max_range_m (a hard cut), surface_dropout 0,
    speckle_hole_fraction 0.
    """

    noise_at_1m_m: float = knob(0.0075, "depth noise (RMS) at 1 m, from disparity noise, so it grows with z² "
                                        "(default: 1.5 % of z at 2 m)", Range(0.0), unit="m", cli="--depth-noise")
    noise_correlation_px: float = knob(1.5, "spatial correlation of the disparity noise (Gaussian sigma)",
                                       Range(0.0, 20.0), unit="px")
    stereo_focal_px: float = knob(421.0, "focal length of the infrared imagers (D435 at 848x480)", positive(), unit="px")
    baseline_m: float = knob(0.050, "stereo baseline (D435: 50 mm)", positive(), unit="m")
    occlusion_shadows: bool = knob(True, "no depth in the stereo occlusion shadow left of foreground objects",
                                   cli="--depth-shadows")
    edge_threshold_m: float = knob(0.04, "depth step that counts as an edge", positive(), unit="m")
    edge_grazing_tan: float = knob(6.0, "tan of the grazing angle past which stereo fails", Range(0.0))
    flying_pixel_probability: float = knob(0.4, "chance an edge pixel reads a depth between its two sides",
                                           Range(0.0, 1.0), cli="--depth-flying-pixels")
    edge_hole_probability: float = knob(0.4, "chance an edge pixel has no depth", Range(0.0, 1.0))
    min_range_m: float = knob(0.2, "no depth nearer than this (D435 at 848x480: ~0.2 m)", Range(0.0), unit="m")
    range_falloff_start_m: float = knob(3.0, "fewer pixels have depth beyond this range", positive(), unit="m",
                                        cli="--depth-falloff-start")
    max_range_m: float = knob(5.0, "no depth beyond this range", positive(), unit="m")
    surface_dropout: float = knob(1.0, "scale of the per-surface dropout probabilities (shiny metal, black rubber; "
                                       "0 = none)", Range(0.0, 1.0), cli="--depth-dropout")
    speckle_hole_fraction: float = knob(0.002, "share of pixels dropping out at random", Range(0.0, 1.0))

    def __post_init__(self):
        check_knobs(self)
        if not self.min_range_m < self.range_falloff_start_m <= self.max_range_m:
            raise ValueError(f"DepthSensorModel: need min_range_m < range_falloff_start_m <= max_range_m, got "
                             f"{self.min_range_m}, {self.range_falloff_start_m}, {self.max_range_m}")
        if self.flying_pixel_probability + self.edge_hole_probability > 1.0:
            raise ValueError("DepthSensorModel: flying_pixel_probability + edge_hole_probability must be <= 1")

    @property
    def disparity_noise_px(self) -> float:
        """RMS disparity noise in the infrared imagers' pixels."""
        return self.noise_at_1m_m * self.stereo_focal_px * self.baseline_m

    def rms_error_m(self, z: float) -> float:
        """RMS depth error at range z of the disparity noise alone (first order)."""
        return self.noise_at_1m_m * z * z


def _inverse_smoothstep(u: np.ndarray) -> np.ndarray:
    """x in [0, 1] with 3x² − 2x³ = u (the fall-off's CDF inverted, closed form)."""
    return 0.5 - np.sin(np.arcsin(1.0 - 2.0 * u) / 3.0)


class DepthDegrader:
    """Exact metric depth (render geometry) -> D435-like uint16 millimetres, 0 = no depth.

    fx: the focal length of the image the depth lies in (pixels), for the occlusion
    shadows' width and the grazing-angle rule; the noise is set in the stereo imagers'
    pixels (`DepthSensorModel.stereo_focal_px`).
    """

    def __init__(self, model: DepthSensorModel, height: int, width: int, seed, fx: float):
        self.model = model
        self.shape = (height, width)
        self.fx = float(fx)
        self.rng = np.random.default_rng(seed)
        rng = self.rng
        big = (2 * height, 2 * width)
        m = model
        self._fb = np.float32(m.stereo_focal_px * m.baseline_m)
        # Correlated unit-variance noise, pre-scaled to disparity pixels.
        noise = rng.standard_normal(big, dtype=np.float32)
        if m.noise_correlation_px > 0:
            noise = cv2.GaussianBlur(noise, (0, 0), m.noise_correlation_px)
            noise /= noise.std()
        self._noise = noise * np.float32(m.disparity_noise_px)
        # The range at which each pixel's depth gives out, drawn so that
        # P(no depth at z) = smoothstep((z - start) / (max - start)).
        span = m.max_range_m - m.range_falloff_start_m
        self._range = (m.range_falloff_start_m + span * _inverse_smoothstep(rng.random(big))).astype(np.float32)
        # Blob-shaped uniform field for the surface dropouts: smoothed noise made uniform.
        blobs = cv2.GaussianBlur(rng.standard_normal(big, dtype=np.float32), (0, 0), 2.0)
        self._blob_u = ndtr(blobs / blobs.std()).astype(np.float32)
        self._speckle = rng.random(big, dtype=np.float32) < np.float32(m.speckle_hole_fraction)
        # Each edge pixel's fate, drawn once: no depth, a depth in between (weight w), or kept.
        edge_u = rng.random(big, dtype=np.float32)
        self._edge_hole = edge_u < np.float32(m.edge_hole_probability)
        self._edge_fly = (~self._edge_hole) & (edge_u < np.float32(m.edge_hole_probability + m.flying_pixel_probability))
        self._fly_w = rng.random(big, dtype=np.float32)
        self._columns = np.arange(width, dtype=np.float32)
        self._kernel = np.ones((3, 3), np.uint8)
        self._grazing_per_m = np.float32(2.0 * m.edge_grazing_tan / self.fx)
        self._max_mm = np.uint16(min(np.floor(m.max_range_m * 1000.0), 65535))

    def _window(self, bank: np.ndarray, r: int, c: int) -> np.ndarray:
        h, w = self.shape
        return bank[r:r + h, c:c + w]

    def __call__(self, depth_m: np.ndarray, dropout_probability: np.ndarray | None = None) -> np.ndarray:
        """depth_m: float32 [H, W] z in metres (NaN or beyond max_range_m: nothing there).
        dropout_probability: optional float32 [H, W], each pixel's surface dropout chance."""
        m = self.model
        h, w = self.shape
        r0, c0, r1, c1 = (int(k) for k in self.rng.integers(0, (h, w, h, w)))
        win = lambda bank: self._window(bank, r0, c0)  # noqa: E731
        win2 = lambda bank: self._window(bank, r1, c1)  # noqa: E731

        z = np.ascontiguousarray(depth_m, dtype=np.float32)
        if np.isnan(z.max()):  # (a max is cheaper than a copy with NaN replaced)
            z = np.nan_to_num(z, nan=np.inf)
        # The surfaces there are (edges and shadows come from the scene, not from what is
        # measured); anything beyond the range reads 0 (OpenCV's threshold is ~20x faster
        # than np.where here).
        z0 = cv2.threshold(z, m.max_range_m, 0.0, cv2.THRESH_TOZERO_INV)[1]
        holes = z0 < np.float32(m.min_range_m)
        holes |= z0 >= win(self._range)
        if m.speckle_hole_fraction > 0:
            holes |= win2(self._speckle)
        if dropout_probability is not None and m.surface_dropout > 0:
            scaled = dropout_probability if m.surface_dropout == 1 else dropout_probability * np.float32(m.surface_dropout)
            holes |= win2(self._blob_u) < scaled
        if m.occlusion_shadows:
            holes |= self._shadows(z0)

        out = z0
        if m.flying_pixel_probability > 0 or m.edge_hole_probability > 0:
            near = cv2.erode(z0, self._kernel)
            step = cv2.dilate(z0, self._kernel)
            step -= near
            threshold = z0 * self._grazing_per_m
            np.maximum(threshold, np.float32(m.edge_threshold_m), out=threshold)
            edge = step > threshold
            edge &= near > 0
            if m.edge_hole_probability > 0:
                holes |= edge & win(self._edge_hole)
            if m.flying_pixel_probability > 0:
                step *= win2(self._fly_w)
                step += near
                out = z0.copy()
                np.copyto(out, step, where=edge & win(self._edge_fly))
        if m.disparity_noise_px > 0:
            # z -> disparity -> + noise -> z; where the noise pushes disparity to <= 0 there is no match.
            with np.errstate(divide="ignore"):
                disparity = self._fb / out
            disparity += win2(self._noise)
            holes |= disparity <= np.float32(0.0)
            out = np.divide(self._fb, disparity, out=disparity)
        # Millimetres, rounded and saturated by OpenCV; past the range after the noise: none.
        result = cv2.multiply(out, 1000.0, dtype=cv2.CV_16U)
        holes |= result > self._max_mm
        result *= ~holes  # 0 = no depth; ~20x faster than boolean-mask assignment
        return result

    def _shadows(self, z0: np.ndarray) -> np.ndarray:
        """Pixels the right imager cannot see: for a pixel at column u with disparity
        d(u) (this image's pixels), some v > u with d(v) − d(u) > v − u.

        Only v − u below the frame's disparity range R = max d − min d can qualify, so a
        running maximum of b = d − column over the R columns to the right (a 1xR
        dilation) decides every pixel at once.
        """
        d = cv2.divide(float(self.fx * self.model.baseline_m), z0)
        d = cv2.threshold(d, 1e6, 0.0, cv2.THRESH_TOZERO_INV)[1]  # no surface (z0 = 0, d = inf): 0
        low, high = cv2.minMaxLoc(d)[:2]
        reach = int(np.ceil(high - low))
        if reach < 1:
            return np.zeros(z0.shape, dtype=bool)
        b = d - self._columns
        # The window [u, u + R] holds u itself too: harmless, b(u) > b(u) never holds.
        right_max = cv2.dilate(b, np.ones((1, min(reach, z0.shape[1]) + 1), np.uint8), anchor=(0, 0))
        return right_max > b + np.float32(1e-3)


def degrade_depth(depth_m: np.ndarray, model: DepthSensorModel, seed=0, fx: float = 500.0,
                  dropout_probability: np.ndarray | None = None) -> np.ndarray:
    """One-off degradation of a single frame (see DepthDegrader)."""
    return DepthDegrader(model, *np.shape(depth_m), seed, fx=fx)(depth_m, dropout_probability)
