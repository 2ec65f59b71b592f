"""Topic layouts the reader discovers cameras by.

hrcdata's own names (`hrcdata.frames`) come first; the reader also knows the
RealSense and Azure Kinect drivers' layouts (CAMERA_LAYOUTS), so real bags open
without options.
"""

from __future__ import annotations

from dataclasses import dataclass

from hrcdata.frames import CameraTopics  # noqa: F401  (part of this module's API)

COLOR_SUFFIX = "/color/image_raw"
CAMERA_INFO_SUFFIX = "/color/camera_info"
# Depth topics registered to the colour image, most specific first: the RealSense
# driver's aligned depth, hrcdata's, and openni/depth_image_proc's registered depth.
# (`depth/image_rect_raw` is in the depth sensor's own frame, so it is not accepted.)
REGISTERED_DEPTH_SUFFIXES = ("/aligned_depth_to_color/image_raw", "/depth/image_raw", "/depth_registered/image_raw")


@dataclass(frozen=True)
class CameraLayout:
    """Topic suffixes of one driver family's RGB-D camera under a namespace prefix."""

    name: str
    color: str
    depths: tuple[str, ...]  # registered to colour, most specific first
    camera_info: str

    def suffixes(self) -> tuple[tuple[str, str], ...]:
        """(role, suffix) of every topic the layout knows."""
        return (("color", self.color), *(("depth", d) for d in self.depths), ("camera_info", self.camera_info))


CAMERA_LAYOUTS = (
    CameraLayout("hrcdata / RealSense / openni", COLOR_SUFFIX, REGISTERED_DEPTH_SUFFIXES, CAMERA_INFO_SUFFIX),
    # Azure Kinect ROS driver (at the root by default): depth transformed to the colour camera.
    CameraLayout("Azure Kinect", "/rgb/image_raw", ("/depth_to_rgb/image_raw",), "/rgb/camera_info"),
)
# Name of a camera whose topics sit at the root (the Azure Kinect driver's default).
ROOT_CAMERA_NAME = "camera"
