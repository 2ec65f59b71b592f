"""The light of a cell: TinyRenderer's light arguments, and how they change over time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    """Lighting that differs between episodes (seeded) and changes within one.

    variation 0 gives NEUTRAL_LIGHTING at all times; 1 gives the full range: light
    direction anywhere in the upper hemisphere above 30° elevation, tinted colour,
    ambient 0.35-0.75, a slow drift (period `drift_period_s`), and a second lamp that
    is switched on or off at Poisson times (`switch_rate_per_min`): while it is on,
    ambient and diffuse light are 30-60 % stronger and the light comes partly from
    the lamp's side. `guarantee_switches(t0, t1, n)` adds switches so that [t0, t1]
    holds at least n (the cell calls it for each episode).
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
        # The second lamp: how much it adds, from where, and whether it starts on.
        self._lamp_gain = v * rng.uniform(0.3, 0.6, size=2)  # ambient, diffuse
        lamp_azimuth = rng.uniform(-np.pi, np.pi)
        self._lamp_direction = np.array([np.cos(lamp_azimuth) * 0.6, np.sin(lamp_azimuth) * 0.6, 0.8])
        self._lamp_on_at_start = bool(rng.random() < 0.5)
        # Lamp switches: Poisson times over the first hour.
        n = rng.poisson(max(switch_rate_per_min, 0.0) * 60.0) if v > 0 else 0
        self._switch_times = np.sort(rng.uniform(0, 3600.0, size=n))
        self._guarantee_rng = np.random.default_rng(rng.integers(2**63))

    @property
    def switch_times(self) -> np.ndarray:
        return self._switch_times.copy()

    def guarantee_switches(self, t0: float, t1: float, n: int) -> None:
        """Add switches at seeded times in the middle 80 % of [t0, t1] until it holds n
        (nothing without variation: then the light never changes)."""
        if self.variation == 0 or n <= 0 or t1 <= t0:
            return
        lo, hi = t0 + 0.1 * (t1 - t0), t0 + 0.9 * (t1 - t0)
        inside = int(np.count_nonzero((self._switch_times >= t0) & (self._switch_times <= t1)))
        if inside < n:
            extra = self._guarantee_rng.uniform(lo, hi, size=n - inside)
            self._switch_times = np.sort(np.concatenate([self._switch_times, extra]))

    def lamp_on(self, t: float) -> bool:
        switches = int(np.searchsorted(self._switch_times, t, side="right"))
        return self._lamp_on_at_start ^ bool(switches % 2)

    def at(self, t: float) -> Lighting:
        v = self.variation
        if v == 0:
            return NEUTRAL_LIGHTING
        phase = 2 * np.pi * t / self._drift_period + self._drift_phase
        swing = 0.35 * v * np.sin(phase)
        c, s = np.cos(swing), np.sin(swing)
        d = self._direction
        direction = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])  # turn about z
        ambient, diffuse = self._ambient, self._diffuse
        if self.lamp_on(t):
            ambient *= 1.0 + self._lamp_gain[0]
            diffuse *= 1.0 + self._lamp_gain[1]
            direction = 0.7 * direction + 0.3 * self._lamp_direction
        ambient = float(np.clip(ambient * (1 + 0.1 * v * np.sin(0.5 * phase)), 0.05, 1.0))
        return Lighting(tuple(float(x) for x in direction), tuple(float(x) for x in self._color), ambient,
                        float(diffuse), float(self._specular))
