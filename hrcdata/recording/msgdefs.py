"""ROS 2 message definitions and topic QoS, as `ros2 bag` stores them in MCAP.

An MCAP schema of the `ros2msg` encoding is the type's own .msg text followed by
every type it depends on, each introduced by a line of 80 '=' and `MSG: pkg/Type`
(no `/msg/` in the dependency names). That is what `ros2 bag record`,
`mcap_ros2` and `rosbags` write and parse. Only the types hrcdata records are here;
the definitions are the ROS 2 (Humble to Rolling) ones without their comments.
"""

from __future__ import annotations

# Field lists of each type, keyed by the dependency-style name (pkg/Type).
_FIELDS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/String": "string data",
    "sensor_msgs/Image": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data"
    ),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "sensor_msgs/RegionOfInterest": (
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify"
    ),
    "sensor_msgs/CameraInfo": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
        "uint32 binning_y\nsensor_msgs/RegionOfInterest roi"
    ),
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort"
    ),
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
}

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"  # image_transport's compressed and compressedDepth
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"
# A raw recording registers the first five, in this order; a compressed one all but IMAGE.
RECORDED_TYPES = (IMAGE, CAMERA_INFO, JOINT_STATE, TF_MESSAGE, STRING, COMPRESSED_IMAGE)

_SEPARATOR = "=" * 80


def _short_name(type_name: str) -> str:
    """`sensor_msgs/msg/Image` -> `sensor_msgs/Image` (the form dependencies use)."""
    pkg, *_, name = type_name.split("/")
    return f"{pkg}/{name}"


def _field_types(short_name: str) -> list[str]:
    """Non-primitive field types of a message, in field order (arrays stripped)."""
    types = []
    for line in _FIELDS[short_name].splitlines():
        field_type = line.split()[0].split("[")[0]
        if "/" in field_type:
            types.append(field_type)
    return types


def schema_text(type_name: str) -> str:
    """The concatenated .msg schema of `type_name` (e.g. `sensor_msgs/msg/Image`).

    Dependencies follow depth-first in field order, each once, as rosbag2 orders them.
    """
    root = _short_name(type_name)
    if root not in _FIELDS:
        raise KeyError(f"no message definition for {type_name}")
    order: list[str] = []

    def visit(name: str) -> None:
        for dep in _field_types(name):
            if dep not in order:
                order.append(dep)
                visit(dep)

    visit(root)
    parts = [_FIELDS[root]] + [f"{_SEPARATOR}\nMSG: {dep}\n{_FIELDS[dep]}" for dep in order]
    return "\n".join(parts) + "\n"


# RIHS01 type-description hashes (REP 2011) of the definitions above; rosbag2 (Iron and
# later) stores them per channel as `topic_type_hash`. tests/test_recording_writer.py
# recomputes them with rosbags.
TYPE_HASHES: dict[str, str] = {
    IMAGE: "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
    CAMERA_INFO: "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
    JOINT_STATE: "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    TF_MESSAGE: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    STRING: "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    COMPRESSED_IMAGE: "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
}


def _qos_yaml(durability: str) -> str:
    """One offered QoS profile in the YAML rosbag2 writes (metadata version 9 names).

    Reliable, keep-last depth 1 (what `ros2 bag` records for an offer it cannot see the
    history of is `unknown`/0; a concrete profile replays better). Infinite deadline,
    lifespan and lease are rmw's "infinite" (9223372036 s, 854775807 ns).
    """
    infinite = "{sec: 9223372036, nsec: 854775807}"
    return (
        "- history: keep_last\n"
        "  depth: 1\n"
        "  reliability: reliable\n"
        f"  durability: {durability}\n"
        f"  deadline: {infinite}\n"
        f"  lifespan: {infinite}\n"
        "  liveliness: automatic\n"
        f"  liveliness_lease_duration: {infinite}\n"
        "  avoid_ros_namespace_conventions: false"
    )


# /tf_static is latched (transient local): `ros2 bag play` must re-offer it that way or
# late subscribers (rviz, tf listeners) never see the static frames.
QOS_TRANSIENT_LOCAL = _qos_yaml("transient_local")
QOS_VOLATILE = _qos_yaml("volatile")


def channel_metadata(type_name: str, *, latched: bool = False) -> dict[str, str]:
    """Channel user data rosbag2 writes: offered QoS profiles and the type hash."""
    return {
        "offered_qos_profiles": QOS_TRANSIENT_LOCAL if latched else QOS_VOLATILE,
        "topic_type_hash": TYPE_HASHES[type_name],
    }
