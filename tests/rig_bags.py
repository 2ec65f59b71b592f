"""Bags as real rigs write them, written with the independent `rosbags` library.

No tests here. `Ros2Bag` writes rosbag2 directories (MCAP or sqlite3 storage, each
compression mode), `Ros1Bag` ROS 1 bags (the layout of ROS Noetic rigs and of the
librealsense SDK), and `split_bag` turns one rosbag2 recording into the split files
`ros2 bag record --max-bag-size` leaves. Message builders take numpy arrays and give
rosbags message objects of the standard types; `plane_and_box_scene` is an analytic
scene for checking depth registered on read.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hrcdata.geometry import CameraIntrinsics, matrix_to_quat

STREAM_INFO = "realsense_msgs/msg/StreamInfo"
STREAM_INFO_DEFINITION = "uint32 fps\nstring encoding\nbool is_recommended\n"
COMPRESSIONS = {
    "none": None,
    "chunks": CompressionMode.STORAGE,  # the MCAP plugin's zstd chunks (storage preset)
    "message": CompressionMode.MESSAGE,
    "file": CompressionMode.FILE,
}


def ros2_store():
    return get_typestore(Stores.ROS2_JAZZY)


def ros1_store():
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(STREAM_INFO_DEFINITION, STREAM_INFO))
    # ROS Noetic's tf2_msgs/TFMessage, which rosbags' ROS 1 store lacks.
    store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms\n", "tf2_msgs/msg/TFMessage"))
    return store


class _Bag:
    def __init__(self, store, writer, serialize):
        self.store, self._writer, self._serialize = store, writer, serialize
        self._connections: dict[str, object] = {}

    def write(self, topic: str, msgtype: str, message, log_time_ns: int) -> None:
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store)
        self._writer.write(self._connections[topic], int(log_time_ns), self._serialize(message, msgtype))

    def __enter__(self):
        self._writer.open()
        return self

    def __exit__(self, exc_type, *_):
        if exc_type is None:
            self._writer.close()


class Ros2Bag(_Bag):
    """A rosbag2 directory; compression in COMPRESSIONS; storage mcap or sqlite3."""

    def __init__(self, path: Path, compression: str = "none", storage: str = "mcap"):
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Ros2Writer(path, version=9, storage_plugin=plugin)
        if COMPRESSIONS[compression] is not None:
            writer.set_compression(COMPRESSIONS[compression], CompressionFormat.ZSTD)
        store = ros2_store()
        super().__init__(store, writer, store.serialize_cdr)


class Ros1Bag(_Bag):
    """A ROS 1 bag (rosbag v2.0); compression none, lz4 or bz2."""

    def __init__(self, path: Path, compression: str = "none"):
        writer = Ros1Writer(path)
        if compression != "none":
            writer.set_compression(getattr(Ros1Writer.CompressionFormat, compression.upper()))
        store = ros1_store()
        super().__init__(store, writer, store.serialize_ros1)


# ----------------------------------------------------------------------------- messages
def header(store, stamp_ns: int, frame_id: str, seq: int = 0):
    sec, nanosec = divmod(int(stamp_ns), 10**9)
    time = store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    cls = store.types["std_msgs/msg/Header"]
    if "seq" in [f for f, _ in store.fielddefs["std_msgs/msg/Header"][1]]:
        return cls(seq=seq, stamp=time, frame_id=frame_id)
    return cls(stamp=time, frame_id=frame_id)


def image(store, stamp_ns: int, frame_id: str, pixels: np.ndarray, encoding: str, big_endian: bool = False):
    height, width = pixels.shape[:2]
    data = np.ascontiguousarray(pixels).astype(pixels.dtype.newbyteorder(">" if big_endian else "<"))
    raw = np.frombuffer(data.tobytes(), np.uint8)
    return store.types["sensor_msgs/msg/Image"](
        header=header(store, stamp_ns, frame_id), height=height, width=width, encoding=encoding,
        is_bigendian=int(big_endian), step=len(raw) // height, data=raw,
    )


def camera_info(store, stamp_ns: int, frame_id: str, k: CameraIntrinsics, model: str = "plumb_bob", fill_p: bool = True):
    """CameraInfo of the store's ROS version (ROS 1: D, K, R, P; ROS 2: d, k, r, p)."""
    fields = [f for f, _ in store.fielddefs["sensor_msgs/msg/CameraInfo"][1]]
    upper = "K" in fields
    p = np.hstack([k.K, np.zeros((3, 1))]).ravel() if fill_p else np.zeros(12)
    values = {"d": np.asarray(k.distortion, float), "k": k.K.ravel().astype(float), "r": np.eye(3).ravel(), "p": p}
    roi = store.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return store.types["sensor_msgs/msg/CameraInfo"](
        header=header(store, stamp_ns, frame_id), height=k.height, width=k.width, distortion_model=model,
        **{(name.upper() if upper else name): value for name, value in values.items()},
        binning_x=0, binning_y=0, roi=roi,
    )


def transform(store, T: np.ndarray):
    """geometry_msgs/Transform of a 4x4 matrix."""
    x, y, z, w = matrix_to_quat(T[:3, :3])
    return store.types["geometry_msgs/msg/Transform"](
        translation=store.types["geometry_msgs/msg/Vector3"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
        rotation=store.types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
    )


def tf_message(store, stamp_ns: int, links: list[tuple[str, str, np.ndarray]]):
    """tf2_msgs/TFMessage of (parent, child, T_parent_child) links."""
    stamped = store.types["geometry_msgs/msg/TransformStamped"]
    return store.types["tf2_msgs/msg/TFMessage"](
        transforms=[stamped(header=header(store, stamp_ns, p), child_frame_id=c, transform=transform(store, T)) for p, c, T in links]
    )


def joint_state(store, stamp_ns: int, names, positions):
    return store.types["sensor_msgs/msg/JointState"](
        header=header(store, stamp_ns, ""), name=list(names), position=np.asarray(positions, float),
        velocity=np.zeros(len(names)), effort=np.zeros(0),
    )


# ----------------------------------------------------------------------------- split bags
def split_bag(source: Path, target: Path, cut_ns: int, store=None, *, keep_metadata: bool = True) -> list[Path]:
    """Rewrite the rosbag2 directory `source` as split files in `target`, as
    `ros2 bag record --max-bag-size` leaves them: `target/<name>_0.mcap` holds messages
    before `cut_ns`, `_1.mcap` the rest, one metadata.yaml lists both."""
    from rosbags.rosbag2 import Reader

    store = store or ros2_store()
    parts = [target.parent / f".{target.name}_part{i}" for i in range(2)]
    with Reader(source) as reader:
        messages = list(reader.messages())
        types = {c.topic: c.msgtype for c in reader.connections}
    for i, part in enumerate(parts):
        with Ros2Bag(part) as bag:
            for conn, t, raw in messages:
                if (t < cut_ns) == (i == 0):
                    bag.write(conn.topic, types[conn.topic], store.deserialize_cdr(raw, types[conn.topic]), t)
    target.mkdir()
    files, infos, counts = [], [], {}
    for i, part in enumerate(parts):
        name = f"{target.name}_{i}.mcap"
        shutil.move(str(part / f"{part.name}.mcap"), target / name)
        info = yaml.safe_load((part / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        infos.append(info)
        files.append({"path": name, **{k: info["files"][0][k] for k in ("starting_time", "duration", "message_count")}})
        for entry in info["topics_with_message_count"]:
            topic = entry["topic_metadata"]["name"]
            counts.setdefault(topic, [entry["topic_metadata"], 0])[1] += entry["message_count"]
        shutil.rmtree(part)
    if keep_metadata:
        merged = dict(infos[0])
        start = min(i["starting_time"]["nanoseconds_since_epoch"] for i in infos)
        end = max(i["starting_time"]["nanoseconds_since_epoch"] + i["duration"]["nanoseconds"] for i in infos)
        merged.update(
            relative_file_paths=[f["path"] for f in files], files=files, message_count=sum(i["message_count"] for i in infos),
            starting_time={"nanoseconds_since_epoch": start}, duration={"nanoseconds": end - start},
            topics_with_message_count=[{"topic_metadata": meta, "message_count": n} for meta, n in counts.values()],
        )
        (target / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": merged}))
    return [target / f["path"] for f in files]


# ----------------------------------------------------------------------------- analytic scene
@dataclass(frozen=True)
class PlaneAndBox:
    """A tilted plane n·X = d with a box face (a rectangle at depth z_box) in front of
    it, in the colour camera's frame."""

    normal: tuple[float, float, float] = tuple(np.array([0.25, -0.15, 1.0]) / np.linalg.norm([0.25, -0.15, 1.0]))
    offset: float = 1.2
    box_z: float = 0.8
    box_xy: tuple[float, float, float, float] = (-0.12, 0.02, -0.08, 0.06)  # x0, x1, y0, y1 at box_z

    def depth_along(self, origin: np.ndarray, rays: np.ndarray) -> np.ndarray:
        """Nearest hit (the ray parameter, so z when rays have z = 1 in their own camera)
        of rays [..., 3] from `origin`, all in the colour frame; inf where none."""
        n, d = np.asarray(self.normal), self.offset
        t_plane = (d - origin @ n) / (rays @ n)
        t_plane = np.where(t_plane > 0, t_plane, np.inf)
        t_box = (self.box_z - origin[2]) / rays[..., 2]
        x = origin[0] + t_box * rays[..., 0]
        y = origin[1] + t_box * rays[..., 1]
        x0, x1, y0, y1 = self.box_xy
        hit = (t_box > 0) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        return np.minimum(t_plane, np.where(hit, t_box, np.inf))


def pixel_rays(k: CameraIntrinsics) -> np.ndarray:
    """Rays [H, W, 3] (z = 1) through the pixel centres of a pinhole camera."""
    v, u = np.mgrid[0 : k.height, 0 : k.width].astype(float)
    return np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)


def render_depth(scene: PlaneAndBox, k: CameraIntrinsics, T_color_camera: np.ndarray) -> np.ndarray:
    """Depth (z in the camera's own frame, metres) the camera at T_color_camera sees."""
    rays_camera = pixel_rays(k)
    rays_color = rays_camera @ T_color_camera[:3, :3].T
    return scene.depth_along(T_color_camera[:3, 3], rays_color)
