"""The knobs of a D435-grade camera rig, shared by every cell: image size and rate, the
colour and depth sensor models, the lenses and the mount errors (drawn from `rig_seed`,
so one rig seed is one rig whatever the cell). A cell's config subclasses `RigConfig`
(the sorting, calibration and assembly cells). Importing it loads no simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hrcdata.config import Range, check_knobs, knob
from hrcdata.sim.color import ColorSensorModel
from hrcdata.sim.depth import DepthSensorModel

# The near and far planes of every rig camera's render (the depth sensor's range lies inside).
CAMERA_NEAR_M, CAMERA_FAR_M = 0.1, 8.0


@dataclass(frozen=True)
class RigConfig:
    """A rig's knobs (module docstring)."""

    width: int = knob(640, "image width of every camera", Range(8, 4096, integer=True), unit="px")
    height: int = knob(480, "image height of every camera", Range(8, 4096, integer=True), unit="px")
    fps: float = knob(10.0, "camera frame rate (recording ticks per second)", Range(0.5, 120), unit="Hz")
    depth: DepthSensorModel = field(default_factory=DepthSensorModel)
    color: ColorSensorModel = field(default_factory=ColorSensorModel)
    lens_distortion: float = knob(1.0, "lens distortion of the cameras (0 = pinhole, 1 = a typical small lens)",
                                  Range(0.0, 3.0))
    rig_seed: int = knob(0, "seed of the rig's mount errors and lenses (the same in every episode of a rig)",
                         Range(0, None, integer=True), cli="--rig-seed")
    mount_error_m: float = knob(0.004, "distance of each camera's true mount from the published one",
                                Range(0.0, 0.1), unit="m", cli="--mount-error")
    mount_error_deg: float = knob(1.0, "rotation of each camera's true mount from the published one",
                                  Range(0.0, 10.0), unit="°", cli="--mount-error-deg")

    def __post_init__(self):
        name = type(self).__name__
        check_knobs(self)
        if not isinstance(self.depth, DepthSensorModel):
            raise ValueError(f"{name}: depth must be a DepthSensorModel")
        if not isinstance(self.color, ColorSensorModel):
            raise ValueError(f"{name}: color must be a ColorSensorModel")
        if self.depth.max_range_m >= CAMERA_FAR_M:
            raise ValueError(f"{name}: depth.max_range_m must be below the cameras' far plane "
                             f"({CAMERA_FAR_M} m), got {self.depth.max_range_m}")
