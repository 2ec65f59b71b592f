"""Helpers for the recording tests: synthetic ticks, a fake cell, foreign MCAP files.

No tests here; the other tests/test_recording_*.py modules import it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer as Ros2Writer

from hrcdata.geometry import CameraIntrinsics, make_transform
from hrcdata.recording import msgdefs
from hrcdata.types import RenderedCamera, SimTick, Transform

CAMERAS = ("cam_robot", "cam_human", "cam_overhead")
PERIOD_NS = 100_000_000  # 10 Hz


def intrinsics(width: int = 16, height: int = 12) -> CameraIntrinsics:
    return CameraIntrinsics(width, height, 20.0, 21.0, width / 2 - 0.5, height / 2 - 0.5, (0.01, -0.02, 0.0, 0.0, 0.001))


def synthetic_tick(index: int, rng: np.random.Generator, width: int = 16, height: int = 12, cameras=CAMERAS) -> SimTick:
    """A tick with random images (some depth pixels 0 = no depth) and every stream."""
    k = intrinsics(width, height)
    cams = {}
    for name in cameras:
        color = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
        depth = rng.integers(300, 4000, (height, width), dtype=np.uint16)
        depth[rng.random((height, width)) < 0.1] = 0
        cams[name] = RenderedCamera(name, color, depth, k, make_transform(translation=[index, 0, 1]))
    return SimTick(
        stamp_ns=index * PERIOD_NS,
        cameras=cams,
        tf=(Transform("base_link", "tool0", make_transform(translation=[0.1 * index, 0.0, 0.3])),),
        joint_names=("shoulder", "elbow"),
        joint_positions=(0.1 * index, -0.2),
        joint_velocities=(0.5, 0.0),
        groundtruth={
            "cameras": {name: {"T_world_camera": np.eye(4)} for name in cameras},
            "objects": [{"id": index, "class": "onion", "blemished": bool(index % 2)}],
            "agents": {"robot": {"state": int(index), "action": "Pick"}},
        },
    )


def synthetic_ticks(count: int, seed: int = 0, **kwargs) -> list[SimTick]:
    rng = np.random.default_rng(seed)
    return [synthetic_tick(i, rng, **kwargs) for i in range(count)]


STATIC_TRANSFORMS = (
    Transform("world", "base_link", make_transform(translation=[0.0, 0.0, 0.8])),
    Transform("world", "cam_robot_color_optical_frame", make_transform(translation=[1.0, 0.0, 1.5])),
)


class FakeCell:
    """Stands in for a sim cell: deterministic synthetic ticks from the seed."""

    camera_names = CAMERAS

    def __init__(self, seed: int, fps: float = 10.0):
        self._rng = np.random.default_rng(seed)
        self._fps = fps
        self.closed = False

    def static_transforms(self):
        return STATIC_TRANSFORMS

    def run(self, seconds: float):
        for i in range(int(round(seconds * self._fps))):
            yield synthetic_tick(i, self._rng)

    def close(self):
        self.closed = True


@dataclass(frozen=True)
class FakeCellFactory:
    """Picklable factory; raises in `run` for the seeds in `failing_seeds`."""

    failing_seeds: frozenset = frozenset()
    name: str = "fake"
    fps: float = 10.0

    def __call__(self, seed: int):
        cell = FakeCell(seed, self.fps)
        if seed in self.failing_seeds:
            original = cell.run

            def run(seconds):
                yield from original(seconds / 2)
                raise RuntimeError(f"simulated crash for seed {seed}")

            cell.run = run
        return cell


# ----------------------------------------------------------------------------- foreign files
# A hand-written schema as another tool might store it: comments, blank lines, the
# dependency order differing from rosbag2's. It must decode all the same.
FOREIGN_IMAGE_SCHEMA = """# This message contains an uncompressed image
std_msgs/Header header # acquisition time

uint32 height
uint32 width
string encoding   # rgb8, bgr8, 16UC1 ...
uint8 is_bigendian
uint32 step
uint8[] data
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
"""


def image_msg(stamp_ns: int, frame_id: str, height: int, width: int, encoding: str, data: bytes, step: int, bigendian: int = 0) -> dict:
    sec, nsec = divmod(stamp_ns, 10**9)
    return {
        "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame_id},
        "height": height, "width": width, "encoding": encoding, "is_bigendian": bigendian, "step": step, "data": data,
    }


def camera_info_msg(stamp_ns: int, frame_id: str, k: CameraIntrinsics) -> dict:
    from hrcdata.recording.writer import camera_info_message

    return camera_info_message(stamp_ns, frame_id, k)


def padded_rows(pixels: np.ndarray, pad_bytes: int, dtype: str) -> tuple[bytes, int]:
    """Image data with `pad_bytes` of junk after every row, in the given dtype/byte order."""
    height, width = pixels.shape[:2]
    rows = np.ascontiguousarray(pixels.astype(dtype)).reshape(height, -1).view(np.uint8)
    padded = np.concatenate([rows, np.full((height, pad_bytes), 0xAB, np.uint8)], axis=1)
    return padded.tobytes(), padded.shape[1]


class ForeignWriter:
    """Writes a ROS 2 MCAP file the way another recorder might (own schema text, topics)."""

    def __init__(self, path: Path):
        self._file = open(path, "wb")
        self._writer = Ros2Writer(self._file)
        self.image = self._writer.register_msgdef(msgdefs.IMAGE, FOREIGN_IMAGE_SCHEMA)
        self.info = self._writer.register_msgdef(msgdefs.CAMERA_INFO, msgdefs.schema_text(msgdefs.CAMERA_INFO))
        self.string = self._writer.register_msgdef(msgdefs.STRING, msgdefs.schema_text(msgdefs.STRING))

    def write(self, topic: str, schema, message: dict, log_time_ns: int) -> None:
        self._writer.write_message(topic, schema, message, log_time=log_time_ns, publish_time=log_time_ns)

    def close(self) -> None:
        self._writer.finish()
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_chunked(path: Path, count: int, compression: str = "lz4", chunk_size: int = 4096,
                  image_transport: str = "raw") -> Path:
    """`count` synthetic ticks written by hrcdata's writer in small chunks (several per
    file, so chunk-level corruption and chunk indexes can be exercised); raw images by
    default, whose sizes the chunking was made for."""
    from hrcdata.recording.writer import EpisodeWriter

    with EpisodeWriter(path, static_transforms=STATIC_TRANSFORMS, compression=compression, chunk_size=chunk_size,
                       image_transport=image_transport) as w:
        for tick in synthetic_ticks(count):
            w.write_tick(tick)
    return path
