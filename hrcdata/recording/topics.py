"""Topic layouts the reader discovers cameras by.

hrcdata's own names (`hrcdata.frames`) come first; the reader also knows the
RealSense (ROS 1 `/camera/...`, ROS 2 `/camera/camera/...`), openni and Azure Kinect
drivers' layouts (CAMERA_LAYOUTS) and the librealsense SDK's own .bag layout
(`/device_0/sensor_1/Color_0/image/data`, ...), so real bags open without options.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from hrcdata.frames import CameraTopics

__all__ = ["CAMERA_LAYOUTS", "CameraLayout", "CameraTopics", "ROOT_CAMERA_NAME"]

COLOR_SUFFIX = "/color/image_raw"
CAMERA_INFO_SUFFIX = "/color/camera_info"
# Depth topics registered to the colour image, most specific first: the RealSense
# driver's aligned depth, hrcdata's, and openni/depth_image_proc's registered depth.
REGISTERED_DEPTH_SUFFIXES = ("/aligned_depth_to_color/image_raw", "/depth/image_raw", "/depth_registered/image_raw")
# Depth in the depth camera's own frame, with that camera's camera_info: registered on
# read when the extrinsic (depth -> colour, from /tf_static) is known. `depth/image_raw`
# is hrcdata's registered depth unless a `depth/camera_info` sits beside it (openni).
RAW_DEPTH_SUFFIXES = (("/depth/image_rect_raw", "/depth/camera_info"), ("/depth/image_raw", "/depth/camera_info"))


@dataclass(frozen=True)
class CameraLayout:
    """Topic suffixes of one driver family's RGB-D camera under a namespace prefix."""

    name: str
    color: str
    depths: tuple[str, ...]  # registered to colour, most specific first
    camera_info: str
    raw_depths: tuple[tuple[str, str], ...] = ()  # (depth image, its camera_info), not registered

    def suffixes(self) -> tuple[tuple[str, str], ...]:
        """(role, suffix) of every topic the layout knows."""
        raw = [(role, s) for pair in self.raw_depths for role, s in zip(("raw_depth", "depth_info"), pair)]
        return (("color", self.color), *(("depth", d) for d in self.depths), ("camera_info", self.camera_info), *raw)

    def describe(self, prefix: str = "<ns>") -> str:
        """The topics this layout looks for, as a user would type them."""
        registered = " or ".join(prefix + d for d in self.depths)
        text = f"{prefix}{self.color} + {prefix}{self.camera_info} with {registered}"
        if self.raw_depths:
            raw = " or ".join(f"{prefix}{d} + {prefix}{i}" for d, i in self.raw_depths)
            text += f" (or, registered on read with the depth->colour extrinsic from /tf_static, {raw})"
        return text


CAMERA_LAYOUTS = (
    CameraLayout("hrcdata / RealSense / openni", COLOR_SUFFIX, REGISTERED_DEPTH_SUFFIXES, CAMERA_INFO_SUFFIX, RAW_DEPTH_SUFFIXES),
    # Azure Kinect ROS driver (at the root by default): depth transformed to the colour camera.
    CameraLayout("Azure Kinect", "/rgb/image_raw", ("/depth_to_rgb/image_raw",), "/rgb/camera_info", (("/depth/image_raw", "/depth/camera_info"),)),
)
# Name of a camera whose topics sit at the root (the Azure Kinect driver's default).
ROOT_CAMERA_NAME = "camera"

# image_transport's compressed transports: sensor_msgs/CompressedImage beside (or instead
# of) the raw topic. Colour goes on `<raw>/compressed`, depth on `<raw>/compressedDepth`.
COMPRESSED_COLOR_SUFFIX = "/compressed"
COMPRESSED_DEPTH_SUFFIX = "/compressedDepth"

# librealsense SDK / RealSense Viewer recordings (ROS 1 bags written by librealsense):
# /device_<d>/sensor_<s>/<Stream>_<i>/image/data, .../info/camera_info, and per-stream
# extrinsics .../tf/<reference>; depth units (metres per Z16 unit) are a sensor option.
SDK_IMAGE = re.compile(r"^/device_(\d+)/sensor_(\d+)/(Color|Depth)_(\d+)/image/data$")
SDK_INFO_SUFFIX = "/info/camera_info"
SDK_EXTRINSIC = re.compile(r"^(/device_\d+/sensor_\d+/(?:Color|Depth)_\d+)/tf/(\d+)$")
SDK_DEPTH_UNITS = ("/option/Depth_Units/value", "/option/Depth Units/value")
SDK_DESCRIPTION = "/device_0/sensor_<s>/Color_0/image/data + /device_0/sensor_<s>/Depth_0/image/data with their info/camera_info and tf/0"
