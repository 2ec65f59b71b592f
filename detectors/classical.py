"""A classical baseline detector: colour (HSV) and depth segmentation with OpenCV.

Per frame:

1. onion skin: hue of yellow-brown to red (OpenCV hue <= ONION_HUE_MAX or >=
   ONION_HUE_WRAP), saturated (S >= ONION_S_MIN) and lit (V >= ONION_V_MIN); the belt
   (dark green) and the walls (grey) fail the hue or saturation test. Closed with a
   3 x 3 kernel, so a blemish (dark, low V) inside the skin stays part of its onion.
2. glove: the glove's saturated blue (GLOVE_HUE, S >= GLOVE_S_MIN, V >= GLOVE_V_MIN);
   the blue bins are as blue but duller and darker (S <= ~195, V <= ~130).
3. connected components of each mask; a component is kept when its size fits the
   object: with depth, its metric size (larger box side x median depth / fx, fx taken
   as `fx_per_width` x image width, the cell's 625 px at 640) lies in ONION_SIZE_M /
   GLOVE_SIZE_M, which removes heads, arms and red shirts (skin and shirt share the
   onion's hue) and the bins; without depth, its pixel area lies in a range. A
   component must also fill its box like an ellipse (fill >= MIN_FILL) and not be too
   elongated (an arm). Onions touching each other (on the belt, in the bins), or an
   onion touching a skin-coloured arm, are one component too large for an onion: one up
   to `split_max` onions large is cut at its necks (the cores that lie at least half
   the smallest onion radius inside it, every pixel to its nearest core) and each part
   is tested in its place; a head or an arm has one core and stays out. An onion cut
   off by the image border, or by something nearer the camera (its depth), shows as a
   sliver whose short side is where it was cut: when `truncated_share` of a
   component's outline lies outside the image or on something at least
   `occluder_margin_m` nearer, the aspect test is not asked of it (the fill and size
   tests are); the same sliver on the open belt stays out.
4. blemish: an onion is `onion_blemished` when at least BLEMISH_MIN_PX of its pixels
   are dark spots (V below BLEMISH_V_RATIO x the onion's median V) and they are at least
   BLEMISH_MIN_SHARE of its area.

The cell has one glove: of the glove components, the one with the most pixels times
fill is kept. Score: how well the component fills its box like an ellipse (1 for a perfect one).
Over a whole track the score tells onions from the pieces of arms and shirts that pass
the tests in some frames (development frames: onion boxes fill 0.95 at the median,
those others 0.63): the detector asks perception to drop onion tracks whose mean score
is below `min_track_fill` (`Detector.min_track_presence`).
Thresholds (`tools/classical_thresholds.py`, which prints the statistics and the
grid): the hue, saturation and value bounds sit outside the 1st-99th percentiles of
the HSV of pixels inside auto-labelled boxes (`hrcdata.detectors.labels`) of a
development recording (`hrcdata record sorting --seconds 1.5 --seed 7`, 640x480; onion
hue 5-34, S >= 129 at the 5th percentile; glove hue 106-112, S >= 209, V >= 121 at the
5th; other blue things S <= 195, V <= 133 at the 99th); the size ranges are the
cell's onions (3.1-3.8 cm radius, elongated up to 1.4x: 6-11 cm long sides, smaller
where partly hidden) and a hand; the blemish pair (V ratio 0.45, 4 dark pixels) is the
best of the grid on the same recording (blemish accuracy 0.92 of matched onions).
An onion component whose skin pixels' median saturation is above `onion_s_max_median`
is dropped: on a 12 s development recording (`--seconds 12 --seed 8`) the components
that match a true onion have medians 135-169 (1st-99th percentile) and those that match
none 154-204, most of them 201-204: the human's red sleeve seen from above, an onion's
size and fill end-on (`tools/classical_thresholds.py ... --components`).
The split was chosen on the tracking development episodes (`split_core` 0.35 / 0.5 /
0.7, `split_max` 3 / 8 / 30; BENCHMARKS.md), and so was `truncated_share` (0.15 / 0.3 /
0.5); cutting the skin mask at depth edges as well made pieces of arms and shirts that
pass for onions there (tried, not kept). Known limit: an onion held in a
skin-coloured hand merges with the hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hrcdata.config import Range, check_knobs, knob
from hrcdata.detectors.base import Detection

_ELLIPSE_FILL = np.pi / 4


@dataclass(frozen=True)
class ClassicalConfig:
    """Thresholds of the classical detector (module docstring)."""

    onion_hue_max: int = knob(35, "onion skin: largest OpenCV hue (0-180) of yellow-brown", Range(0, 180, integer=True))
    onion_hue_wrap: int = knob(170, "onion skin: smallest hue of red skins (wraps to 180)", Range(0, 180, integer=True))
    onion_s_min: int = knob(110, "onion skin: smallest saturation", Range(0, 255, integer=True))
    onion_v_min: int = knob(40, "onion skin: smallest value", Range(0, 255, integer=True))
    onion_s_max_median: int = knob(185, "onion: largest median saturation of a component's skin pixels; above it "
                                        "is dyed cloth (the human's sleeve: 201-204), not onion skin (135-169)",
                                   Range(0, 255, integer=True))
    glove_hue_lo: int = knob(100, "glove: smallest hue", Range(0, 180, integer=True))
    glove_hue_hi: int = knob(118, "glove: largest hue", Range(0, 180, integer=True))
    glove_s_min: int = knob(200, "glove: smallest saturation (the bins are duller)", Range(0, 255, integer=True))
    glove_v_min: int = knob(95, "glove: smallest value (the bins are darker)", Range(0, 255, integer=True))
    onion_size_lo_m: float = knob(0.03, "onion: smallest larger box side (partly hidden ones)", Range(0.0), unit="m")
    onion_size_hi_m: float = knob(0.12, "onion: largest larger box side (3.1-3.8 cm radius, elongated up to 1.4x)",
                                  Range(0.0), unit="m")
    glove_size_lo_m: float = knob(0.04, "glove: smallest larger box side", Range(0.0), unit="m")
    glove_size_hi_m: float = knob(0.25, "glove: largest larger box side", Range(0.0), unit="m")
    onion_area_px: tuple = knob((20, 2500), "onion pixel area range without depth")
    glove_area_px: tuple = knob((40, 12000), "glove pixel area range without depth")
    min_fill: float = knob(0.45, "smallest share of its box a component fills, over an ellipse's", Range(0.0, 1.0))
    max_aspect: float = knob(2.5, "largest ratio of a component's box sides", Range(1.0))
    blemish_v_ratio: float = knob(0.45, "blemish: V below this share of the onion's median V", Range(0.0, 1.0))
    blemish_min_px: int = knob(4, "blemish: fewest dark pixels", Range(1, integer=True))
    blemish_min_share: float = knob(0.0, "blemish: smallest dark share of the onion", Range(0.0, 1.0))
    fx_per_width: float = knob(0.977, "focal length over image width (the cell's cameras: 625 px / 640)", Range(0.0, lo_open=True))
    split_max: int = knob(8, "onions touching each other (or an arm): a component up to this many onions "
                             "large is split at its necks (1: never)", Range(1, integer=True))
    split_core: float = knob(0.5, "split: a core is where the component is at least this share of "
                                  "onion_radius_m away from its edge", Range(0.0, 1.0, lo_open=True))
    onion_radius_m: float = knob(0.031, "the smallest onion radius (the cell's: 3.1-3.8 cm)", Range(0.0, lo_open=True),
                                 unit="m")
    min_track_fill: float = knob(0.65, "an onion track whose boxes fill their ellipses (the score) less than this on "
                                       "average is dropped by perception: pieces of arms and shirts that pass the "
                                       "tests in some frames, not onions", Range(0.0, 1.0))
    truncated_share: float = knob(0.3, "a component is cut off (by the image border, or by something in front of it) "
                                       "when this share of its outline is: its aspect is not tested (1: never)",
                                  Range(0.0, 1.0))
    occluder_margin_m: float = knob(0.03, "something in front: nearer than the component by more than this",
                                    Range(0.0), unit="m")

    def __post_init__(self):
        check_knobs(self)


@dataclass(frozen=True)
class _Blob:
    box: tuple[float, float, float, float]
    mask: np.ndarray     # bool, the component inside its box
    r0: int
    c0: int
    score: float


class ClassicalDetector:
    """Colour + depth segmentation behind the `Detector` interface."""

    name = "classical"

    def __init__(self, config: ClassicalConfig | None = None):
        self.config = config or ClassicalConfig()
        self.min_track_presence = self.config.min_track_fill
        self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
        self._glove_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
        self._ring_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))

    def _masks(self, hsv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        onion = ((h <= c.onion_hue_max) | (h >= c.onion_hue_wrap)) & (s >= c.onion_s_min) & (v >= c.onion_v_min)
        glove = (h >= c.glove_hue_lo) & (h <= c.glove_hue_hi) & (s >= c.glove_s_min) & (v >= c.glove_v_min)
        onion = cv2.morphologyEx(onion.astype(np.uint8), cv2.MORPH_CLOSE, self._kernel)
        onion = cv2.morphologyEx(onion, cv2.MORPH_OPEN, self._kernel)
        # The glove's fingers are apart by a pixel or two: a wider closing joins them.
        glove = cv2.morphologyEx(glove.astype(np.uint8), cv2.MORPH_CLOSE, self._glove_kernel)
        return onion, glove

    def glove_mask(self, color: np.ndarray) -> np.ndarray:
        """The glove's colour mask (uint8, 1 inside) of an RGB frame, closed as `detect` closes it:
        what a rule on the glove's shape reads (`hrcdata.labelers.sorting.typed`)."""
        return self._masks(cv2.cvtColor(color, cv2.COLOR_RGB2HSV))[1]

    def _blobs(self, mask: np.ndarray, depth_m, size_m: tuple[float, float], area_px: tuple,
               split: bool = False) -> list[_Blob]:
        """The components of `mask` that fit the object (module docstring, step 3); with
        `split`, a component too large for one object but no larger than `split_max` of
        them is cut at its necks (`_split`) and each part tested in its place."""
        c = self.config
        n, comp, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        fx = c.fx_per_width * mask.shape[1]
        out = []
        for k in range(1, n):
            x, y, w, h, area = (int(q) for q in stats[k])
            inside = comp[y:y + h, x:x + w] == k
            z = self._depth(depth_m, y, x, inside)
            if split and np.isfinite(z) and size_m[1] < max(w, h) * z / fx <= c.split_max * size_m[1]:
                for part, r0, c0 in self._split(inside, c.onion_radius_m * fx / z):
                    out += self._fitting(part, r0 + y, c0 + x, depth_m, fx, size_m, area_px, mask.shape)
                continue
            out += self._fitting(inside, y, x, depth_m, fx, size_m, area_px, mask.shape, z)
        return out

    @staticmethod
    def _depth(depth_m, y: int, x: int, inside: np.ndarray) -> float:
        """The median valid depth under a component (NaN without)."""
        if depth_m is None:
            return np.nan
        h, w = inside.shape
        d = depth_m[y:y + h, x:x + w][inside]
        d = d[np.isfinite(d) & (d > 0)]
        return float(np.median(d)) if len(d) else np.nan

    def _fitting(self, inside: np.ndarray, y: int, x: int, depth_m, fx: float, size_m, area_px,
                 shape: tuple[int, int], z: float | None = None) -> list[_Blob]:
        """[the component] if it fits the object (shape, then metric size or pixel area), else []."""
        c = self.config
        h, w = inside.shape
        area = int(inside.sum())
        if area < 4:
            return []
        fill = area / (w * h * _ELLIPSE_FILL)
        if fill < c.min_fill:
            return []
        z = self._depth(depth_m, y, x, inside) if z is None else z
        if max(w, h) > c.max_aspect * min(w, h) and not self._truncated(inside, y, x, depth_m, z, shape):
            return []
        if np.isfinite(z):
            if not size_m[0] <= max(w, h) * z / fx <= size_m[1]:
                return []
        elif not area_px[0] <= area <= area_px[1]:
            return []
        return [_Blob((x - 0.5, y - 0.5, x + w - 0.5, y + h - 0.5), inside, y, x, float(min(fill, 1.0)))]

    def _truncated(self, inside: np.ndarray, y: int, x: int, depth_m, z: float, shape: tuple[int, int]) -> bool:
        """Whether at least `truncated_share` of the component's outline (the pixels up to
        two away from it) lies outside the image or on something nearer the camera than
        the component by `occluder_margin_m`: the object goes on behind the border or
        the occluder, and its box's short side is where it was cut, not its shape."""
        c = self.config
        if c.truncated_share >= 1.0:
            return False
        h, w = inside.shape
        padded = np.pad(inside.astype(np.uint8), 2)
        ring = cv2.dilate(padded, self._ring_kernel).astype(bool) & ~padded.astype(bool)
        rows = np.arange(y - 2, y + h + 2)[:, None]
        cols = np.arange(x - 2, x + w + 2)[None, :]
        inside_image = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
        cut = ~inside_image
        if depth_m is not None and np.isfinite(z):
            near = np.zeros_like(cut)
            r, q = np.nonzero(inside_image & ring)
            d = depth_m[r + y - 2, q + x - 2]
            near[r, q] = np.isfinite(d) & (d > 0) & (d < z - c.occluder_margin_m)
            cut = cut | near
        n = int(ring.sum())
        return n > 0 and int((cut & ring).sum()) >= c.truncated_share * n

    def _split(self, inside: np.ndarray, radius_px: float) -> list[tuple[np.ndarray, int, int]]:
        """Touching onions: the component's cores (pixels at least `split_core` x
        `radius_px`, the smallest onion's radius, from its edge: the necks between onions
        fall out) and every pixel given to its nearest core. (part mask, row, column) of
        each part, cropped to its box; the whole component when it has fewer than two
        cores."""
        padded = np.pad(inside.astype(np.uint8), 1)
        dist = cv2.distanceTransform(padded, cv2.DIST_L2, 3)
        cores = (dist >= self.config.split_core * radius_px).astype(np.uint8)
        n, labels = cv2.connectedComponents(cores, connectivity=8)
        if n <= 2:
            return [(inside, 0, 0)]
        # Nearest core of every pixel: the labelled distance transform of the non-core pixels.
        _, nearest = cv2.distanceTransformWithLabels(1 - cores, cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_CCOMP)
        # DIST_LABEL_CCOMP numbers the zero components (the cores) itself: map them to ours.
        ours = np.zeros(int(nearest.max()) + 1, np.int32)
        ours[nearest[labels > 0]] = labels[labels > 0]
        owner = ours[nearest] * padded
        out = []
        for k in range(1, n):
            part = owner[1:-1, 1:-1] == k
            ys, xs = np.nonzero(part)
            if len(ys):
                out.append((part[ys.min():ys.max() + 1, xs.min():xs.max() + 1], int(ys.min()), int(xs.min())))
        return out

    def dark_pixels(self, v: np.ndarray, blob: _Blob) -> int:
        """Dark-spot pixels of an onion component (holes in its skin included), or -1
        when it has none to compare with."""
        c = self.config
        h, w = blob.mask.shape
        # Holes inside the skin (dark spots the skin test dropped) belong to the onion.
        filled = blob.mask.astype(np.uint8)
        contours, _ = cv2.findContours(filled, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(filled, contours, -1, 1, -1)
        region = filled.astype(bool)
        values = v[blob.r0:blob.r0 + h, blob.c0:blob.c0 + w][region]
        skin = v[blob.r0:blob.r0 + h, blob.c0:blob.c0 + w][blob.mask]
        if not len(values) or not len(skin):
            return -1
        return int(np.count_nonzero(values < c.blemish_v_ratio * float(np.median(skin))))

    def _blemished(self, v: np.ndarray, blob: _Blob) -> bool:
        c = self.config
        dark = self.dark_pixels(v, blob)
        return dark >= c.blemish_min_px and dark >= c.blemish_min_share * blob.mask.size

    def detect(self, color: np.ndarray, depth_m: np.ndarray | None = None) -> list[Detection]:
        if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
            raise ValueError(f"color must be uint8 [H, W, 3], got {color.dtype} {color.shape}")
        if depth_m is not None and depth_m.shape != color.shape[:2]:
            raise ValueError(f"depth must be [{color.shape[0]}, {color.shape[1]}], got {depth_m.shape}")
        c = self.config
        hsv = cv2.cvtColor(color, cv2.COLOR_RGB2HSV)
        onion_mask, glove_mask = self._masks(hsv)
        dets = []
        for blob in self._blobs(onion_mask, depth_m, (c.onion_size_lo_m, c.onion_size_hi_m), c.onion_area_px,
                                split=c.split_max > 1):
            h, w = blob.mask.shape
            if np.median(hsv[blob.r0:blob.r0 + h, blob.c0:blob.c0 + w, 1][blob.mask]) > c.onion_s_max_median:
                continue
            label = "onion_blemished" if self._blemished(hsv[..., 2], blob) else "onion_good"
            dets.append(Detection(blob.box, blob.score, label))
        gloves = self._blobs(glove_mask, depth_m, (c.glove_size_lo_m, c.glove_size_hi_m), c.glove_area_px)
        if gloves:  # the cell has one glove: the most glove-like component
            best = max(gloves, key=lambda b: (b.score * b.mask.sum()))
            dets.append(Detection(best.box, best.score, "glove"))
        return sorted(dets, key=lambda d: -d.score)
