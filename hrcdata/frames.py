"""Frame and topic names of hrcdata recordings (DESIGN.md, "Recordings").

One source for the names the simulator, the recorder, the reader and calibration
agree on, so none of them imports another to learn a name. Topic discovery for other
drivers' layouts lives in `hrcdata.recording.topics`.
"""

from __future__ import annotations

from dataclasses import dataclass

TF_STATIC = "/tf_static"
TF = "/tf"
JOINT_STATES = "/joint_states"
GROUNDTRUTH_PREFIX = "/groundtruth/"
WORLD_FRAME = "world"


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
