"""Topic and frame names of hrcdata recordings (DESIGN.md, "Recordings").

The writer publishes under these names and the reader looks for them first; the
reader also knows the RealSense and Azure Kinect drivers' layouts (CAMERA_LAYOUTS),
so real bags open without options.
"""

from __future__ import annotations

from dataclasses import dataclass

TF_STATIC = "/tf_static"
TF = "/tf"
JOINT_STATES = "/joint_states"
GROUNDTRUTH_PREFIX = "/groundtruth/"


@dataclass(frozen=True)
class CameraTopics:
    """The three topics of one RGB-D camera whose depth is registered to colour."""

    camera: str
    color: str
    depth: str
    camera_info: str

    def __post_init__(self):
        if not self.camera:
            raise ValueError("camera name must not be empty")
        topics = (self.color, self.depth, self.camera_info)
        if len(set(topics)) != 3 or not all(topics):
            raise ValueError(f"{self.camera}: colour, depth and camera_info topics must be three distinct names")

    @property
    def topics(self) -> tuple[str, str, str]:
        return (self.color, self.depth, self.camera_info)


def hrcdata_camera_topics(camera: str) -> CameraTopics:
    """Topics the recorder writes for `camera` (depth registered to colour)."""
    return CameraTopics(
        camera=camera,
        color=f"/{camera}/color/image_raw",
        depth=f"/{camera}/depth/image_raw",
        camera_info=f"/{camera}/color/camera_info",
    )


def optical_frame(camera: str) -> str:
    """frame_id of the colour images, the registered depth and the camera_info."""
    return f"{camera}_color_optical_frame"


def groundtruth_topic(key: str) -> str:
    return GROUNDTRUTH_PREFIX + key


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
