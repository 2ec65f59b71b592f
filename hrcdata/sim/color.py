"""A colour-camera model applied to the renderer's ideal image.

TinyRenderer gives every pixel of a flat surface the same RGB; a real sensor does
not. In the order applied (`ColorSensor.__call__`):

- Motion blur: the exposure integrates a moving part over its image motion; the rig
  passes each moving part's pixels and image displacement over the frame interval,
  and the part is smeared along `exposure_time_s`·fps of it (composited over the
  background, so a fast hand streaks over the belt).
- Optical blur: a small Gaussian (`blur_sigma_px`).
- (Lens distortion is applied by the rig, `hrcdata.sim.lens`, to the render before
  this model: the parts' pixels are those of the distorted image.)
- Exposure response: auto-exposure drives the mean brightness to a target with a
  time constant (`exposure_response_s`), so a lamp switched on over-exposes the next
  frames (clipping highlights) until the exposure catches up, and a darker scene
  gets a longer exposure (more motion blur). Brightness scales the gamma-encoded
  value by gain^(1/2.2), the exact effect of a gain on linear light before the
  sRGB-like transfer curve; a vignetting falloff multiplies it towards the corners.
- Noise: shot noise (its variance grows with the signal) plus read noise, in DN,
  seeded; then rounding to uint8 with saturation.

Each effect switches off at 0 (`exposure_response_s` 0: no auto-exposure, the
renderer's brightness as it is). Random fields come from seeded banks read at
random offsets, a few integer draws per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hrcdata.config import Range, check_knobs, knob

GAMMA = 2.2


@dataclass(frozen=True)
class ColorSensorModel:
    """Settings of the simulated colour camera (module docstring)."""

    read_noise_dn: float = knob(1.2, "read noise of the colour sensor (std)", Range(0.0, 50.0), unit="DN",
                                cli="--color-read-noise")
    shot_noise_dn: float = knob(3.0, "shot noise std at full scale (grows with √signal)", Range(0.0, 50.0), unit="DN",
                                cli="--color-shot-noise")
    blur_sigma_px: float = knob(0.6, "optical blur (Gaussian sigma)", Range(0.0, 5.0), unit="px", cli="--color-blur")
    exposure_time_s: float = knob(0.012, "exposure time at the reference brightness (motion blur; 0 = none)",
                                  Range(0.0, 0.1), unit="s", cli="--exposure-time")
    exposure_response_s: float = knob(0.35, "auto-exposure time constant (0 = no auto-exposure)", Range(0.0, 10.0),
                                      unit="s", cli="--exposure-response")
    exposure_target: float = knob(0.42, "mean brightness auto-exposure aims for (0-1, encoded)", Range(0.05, 0.95))
    max_exposure_gain: float = knob(4.0, "largest gain auto-exposure may apply", Range(1.0, 64.0))
    vignetting: float = knob(0.25, "brightness lost at the image corners (linear light)", Range(0.0, 0.9))

    def __post_init__(self):
        check_knobs(self)


@dataclass(frozen=True)
class MovingPart:
    """Pixels of one moving part (render geometry) and its image motion over one frame
    interval, in pixels (du, dv)."""

    box: tuple[int, int, int, int]  # u0, v0, u1, v1 (exclusive), where its pixels are
    mask: np.ndarray                # bool [v1 - v0, u1 - u0]
    motion_px: tuple[float, float]


class ColorSensor:
    """One camera's colour pipeline; call it once per frame, in frame order."""

    def __init__(self, model: ColorSensorModel, height: int, width: int, seed, fps: float):
        self.model = model
        self.shape = (height, width)
        self.fps = float(fps)
        self.rng = np.random.default_rng(seed)
        self._noise = self.rng.standard_normal((2 * height, 2 * width, 3), dtype=np.float32)
        v, u = np.mgrid[0:height, 0:width].astype(np.float32)
        r2 = ((u - (width - 1) / 2) ** 2 + (v - (height - 1) / 2) ** 2) / ((width / 2) ** 2 + (height / 2) ** 2)
        # cos⁴-like falloff in linear light, encoded: (1 - a·r²)^(1/γ).
        vignette = np.power(1.0 - model.vignetting * r2, 1.0 / GAMMA)
        # In 1/255 steps, so OpenCV multiplies it with the uint8 image in one pass.
        self._vignette = cv2.merge([np.rint(vignette * 255.0).astype(np.uint8)] * 3)
        self._levels = np.arange(256, dtype=np.float64)
        self.log_gain = None  # auto-exposure state: log of the linear gain
        self.gain = 1.0
        self.exposure_s = model.exposure_time_s

    def exposure(self, image: np.ndarray) -> float:
        """Advance auto-exposure on this frame's (pre-gain) image; return the linear gain
        (1 without auto-exposure: the renderer's brightness as it is)."""
        m = self.model
        if m.exposure_response_s <= 0:
            self.log_gain = 0.0
        else:
            # Metering on every 8th pixel of every 8th row: the mean brightness, cheaply.
            mean = max(float(image[4::8, 4::8].mean()) / 255.0, 1e-3)
            # The gain that would bring the (encoded) mean to the target, in linear light.
            wanted = GAMMA * (np.log(m.exposure_target) - np.log(mean))
            wanted = float(np.clip(wanted, -np.log(m.max_exposure_gain), np.log(m.max_exposure_gain)))
            if self.log_gain is None:
                self.log_gain = wanted  # settled when recording starts
            else:
                alpha = 1.0 - np.exp(-1.0 / (self.fps * m.exposure_response_s))
                self.log_gain += alpha * (wanted - self.log_gain)
        gain = float(np.exp(self.log_gain))
        # Auto-exposure lengthens the exposure before it raises the analogue gain.
        self.exposure_s = min(m.exposure_time_s * gain, 0.9 / self.fps)
        return gain

    def motion_blur(self, image: np.ndarray, parts: list[MovingPart]) -> np.ndarray:
        """Smear each moving part along its motion during the exposure (in place)."""
        if self.exposure_s <= 0 or not parts:
            return image
        h, w = self.shape
        share = self.exposure_s * self.fps  # of the frame interval the shutter is open
        for part in parts:
            du, dv = part.motion_px[0] * share, part.motion_px[1] * share
            length = float(np.hypot(du, dv))
            if length < 1.0:
                continue
            kernel = _line_kernel(du, dv)
            pad = kernel.shape[0] // 2 + 1
            u0, v0, u1, v1 = part.box
            U0, V0, U1, V1 = max(u0 - pad, 0), max(v0 - pad, 0), min(u1 + pad, w), min(v1 + pad, h)
            crop = image[V0:V1, U0:U1].astype(np.float32)
            mask = np.zeros(crop.shape[:2], np.float32)
            mask[v0 - V0:v1 - V0, u0 - U0:u1 - U0] = part.mask
            # Moving object over a static background: blur(object·mask) + (1 − blur(mask))·background.
            # Behind the object the background is unknown: the crop's mean outside the object.
            smeared = cv2.filter2D(crop * mask[..., None], -1, kernel, borderType=cv2.BORDER_CONSTANT)
            alpha = cv2.filter2D(mask, -1, kernel, borderType=cv2.BORDER_CONSTANT)
            outside = mask < 0.5
            background = crop.copy()
            if outside.any():
                background[~outside] = crop[outside].mean(axis=0)
            out = smeared + (1.0 - alpha)[..., None] * background
            image[V0:V1, U0:U1] = np.clip(out, 0, 255).astype(np.uint8)
        return image

    def optics(self, image: np.ndarray) -> np.ndarray:
        if self.model.blur_sigma_px <= 0:
            return image
        return cv2.GaussianBlur(image, (0, 0), self.model.blur_sigma_px)

    def sensor(self, image: np.ndarray, gain: float) -> np.ndarray:
        """Exposure gain, vignetting, shot and read noise, rounding (uint8 in and out)."""
        m = self.model
        h, w = self.shape
        encoded_gain = gain ** (1.0 / GAMMA)
        signal = cv2.multiply(image, self._vignette, scale=encoded_gain / 255.0, dtype=cv2.CV_32F)
        if m.shot_noise_dn > 0 or m.read_noise_dn > 0:
            r, c = (int(k) for k in self.rng.integers(0, (h, w)))
            # std = sqrt(read² + shot²·s/255) of the signal s a pixel holds (clipped at full scale),
            # as a table over the 256 input levels.
            held = np.minimum(self._levels * encoded_gain, 255.0)
            sigma = np.sqrt(m.read_noise_dn ** 2 + m.shot_noise_dn ** 2 * held / 255.0).astype(np.float32)
            noise = cv2.LUT(image, sigma)
            noise *= self._noise[r:r + h, c:c + w]
            return cv2.add(signal, noise, dtype=cv2.CV_8U)  # rounds and saturates
        return cv2.convertScaleAbs(signal)  # non-negative already: rounds and saturates

    def __call__(self, image: np.ndarray, parts: list[MovingPart] = ()) -> np.ndarray:
        """The camera's image of a rendered uint8 RGB frame (lens distortion already
        applied: it acts before the sensor, and the parts' pixels are where it put them)."""
        self.gain = self.exposure(image)
        image = self.motion_blur(image, list(parts))
        return self.sensor(self.optics(image), self.gain)


def _line_kernel(du: float, dv: float) -> np.ndarray:
    """A normalised line kernel along (du, dv), centred, anti-aliased by supersampling."""
    length = max(abs(du), abs(dv))
    size = 2 * int(np.ceil(length / 2)) + 1
    kernel = np.zeros((size, size), np.float32)
    c = size // 2
    n = max(int(np.ceil(np.hypot(du, dv) * 4)), 2)
    for t in np.linspace(-0.5, 0.5, n):
        x, y = c + t * du, c + t * dv
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        for yy, xx, wgt in ((y0, x0, (1 - fx) * (1 - fy)), (y0, x0 + 1, fx * (1 - fy)),
                            (y0 + 1, x0, (1 - fx) * fy), (y0 + 1, x0 + 1, fx * fy)):
            if 0 <= yy < size and 0 <= xx < size:
                kernel[yy, xx] += wgt
    return kernel / kernel.sum()
