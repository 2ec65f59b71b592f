"""Which topics make up each RGB-D camera of a recording.

Topics are grouped by camera prefix over every suffix of every known layout
(`topics.CAMERA_LAYOUTS`), and the librealsense SDK's layout is recognised by its
`/device_<d>/sensor_<s>/<Stream>_<i>/...` names. A camera with some but not all of
its topics raises BadInputError naming the camera and what is missing (the caller adds
the file name); it is never dropped quietly. A camera whose images exist only as
image_transport's `compressed` (colour) or `compressedDepth` (depth) CompressedImage
topics is found as if those were the raw topics; where both exist the raw topic wins and
`compressed_notes` says which compressed topic was left unread. The camera of `/<ns>/color/...` is `<ns>`
without its leading slash (`/camera` -> `camera`, the RealSense ROS 2 driver's
`/camera/camera` -> `camera/camera`); topics at the root make the camera
`topics.ROOT_CAMERA_NAME`; an SDK device is `device_<d>`. Foxglove's camera messages carry no
layout in their names; `foxglove.discover_cameras` pairs them by frame_id.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from hrcdata.errors import BadInputError
from hrcdata.frames import CameraTopics
from hrcdata.recording import msgdefs, topics

TRANSFORM = "geometry_msgs/msg/Transform"
SDK_LAYOUT = "librealsense SDK"
FLOAT32 = "std_msgs/msg/Float32"
# Foxglove's SDK names topics as its user chose: its cameras are found by frame_id (`foxglove`).
FOXGLOVE_DESCRIPTION = "foxglove.CompressedImage or CompressedVideo colour + foxglove.RawImage depth + foxglove.CameraCalibration sharing a frame_id"


@dataclass(frozen=True)
class CameraStreams:
    """One camera's topics and how its depth relates to its colour image.

    registered: the recorder registered depth to colour (aligned depth); otherwise the
    depth is in its own camera (`depth_info`) and is registered on read, with the
    extrinsic from /tf_static or, for the SDK layout, from `extrinsics`."""

    topics: CameraTopics
    layout: str
    registered: bool = True
    depth_info: str | None = None
    extrinsics: tuple[str, str] | None = None  # SDK: (colour tf topic, depth tf topic), same reference
    depth_units: str | None = None  # SDK: std_msgs/Float32 metres per Z16 unit

    @property
    def camera(self) -> str:
        return self.topics.camera


def looked_for() -> str:
    """Every layout discovery knows, for the message that says none was found."""
    layouts = "; ".join(f"{layout.name}: {layout.describe('/<ns>' if i == 0 else '')}" for i, layout in enumerate(topics.CAMERA_LAYOUTS))
    return f"{layouts}; librealsense SDK: {topics.SDK_DESCRIPTION}; Foxglove: {FOXGLOVE_DESCRIPTION}"


def _sdk_cameras(types: dict[str, str]) -> list[CameraStreams]:
    """Cameras of librealsense SDK recordings: a device's first Color and Depth stream."""
    streams: dict[str, dict[str, tuple[int, str]]] = {}  # device -> kind -> (stream index, prefix)
    for topic, type_name in types.items():
        match = topics.SDK_IMAGE.match(topic)
        if match and type_name == msgdefs.IMAGE:
            device, sensor, kind, index = match.groups()
            prefix = topic[: -len("/image/data")]
            best = streams.setdefault(device, {}).get(kind)
            if best is None or (int(index), prefix) < best:
                streams[device][kind] = (int(index), prefix)
    extrinsics: dict[str, dict[str, str]] = {}  # stream prefix -> reference -> topic
    for topic, type_name in types.items():
        match = topics.SDK_EXTRINSIC.match(topic)
        if match and type_name == TRANSFORM:
            extrinsics.setdefault(match.group(1), {})[match.group(2)] = topic
    cameras = []
    for device in sorted(streams, key=int):
        name = f"device_{device}"
        found = streams[device]
        if "Color" not in found or "Depth" not in found:
            has = ", ".join(p + "/image/data" for _, p in found.values())
            missing = "Color" if "Color" not in found else "Depth"
            raise BadInputError(f"camera {name!r} has {has} but no {missing} stream (/device_{device}/sensor_<s>/{missing}_0/image/data)")
        color, depth = found["Color"][1], found["Depth"][1]
        for prefix in (color, depth):
            if types.get(prefix + topics.SDK_INFO_SUFFIX) != msgdefs.CAMERA_INFO:
                raise BadInputError(f"camera {name!r}: no {prefix}{topics.SDK_INFO_SUFFIX} (sensor_msgs/CameraInfo)")
        shared = sorted(set(extrinsics.get(color, {})) & set(extrinsics.get(depth, {})), key=int)
        pair = (extrinsics[color][shared[0]], extrinsics[depth][shared[0]]) if shared else None
        depth_sensor = depth.rsplit("/", 1)[0]
        units = next((depth_sensor + s for s in topics.SDK_DEPTH_UNITS if types.get(depth_sensor + s) == FLOAT32), None)
        cameras.append(
            CameraStreams(
                CameraTopics(name, color + "/image/data", depth + "/image/data", color + topics.SDK_INFO_SUFFIX),
                SDK_LAYOUT, registered=False, depth_info=depth + topics.SDK_INFO_SUFFIX,
                extrinsics=pair, depth_units=units,
            )
        )
    return cameras


def compressed_stand_ins(types: dict[str, str]) -> dict[str, str]:
    """raw topic name -> the CompressedImage topic standing in for it, where the raw
    topic is absent (`<raw>/compressed`, `<raw>/compressedDepth`)."""
    out = {}
    for topic, type_name in sorted(types.items()):
        if type_name != msgdefs.COMPRESSED_IMAGE:
            continue
        for suffix in (topics.COMPRESSED_DEPTH_SUFFIX, topics.COMPRESSED_COLOR_SUFFIX):
            if topic.endswith(suffix) and len(topic) > len(suffix):
                raw = topic[: -len(suffix)]
                # compressedDepth before compressed: a depth image has both transports
                if raw not in types and not out.get(raw, "").endswith(topics.COMPRESSED_DEPTH_SUFFIX):
                    out[raw] = topic
                break
    return out


def compressed_notes(types: dict[str, str], cameras: list[CameraStreams]) -> list[str]:
    """One note per camera image topic that also exists compressed: the raw one is read."""
    notes = []
    for camera in cameras:
        for raw in (camera.topics.color, camera.topics.depth):
            for suffix in (topics.COMPRESSED_COLOR_SUFFIX, topics.COMPRESSED_DEPTH_SUFFIX):
                if types.get(raw + suffix) == msgdefs.COMPRESSED_IMAGE:
                    notes.append(f"camera {camera.camera!r}: read the raw {raw}; {raw + suffix} (compressed) left unread")
    return notes


def discover_cameras(types: dict[str, str]) -> list[CameraStreams]:
    """Cameras found from the topic names and types (topic -> message type); compressed
    image topics stand in for absent raw ones (`compressed_stand_ins`)."""
    stand_ins = compressed_stand_ins(types)
    if stand_ins:
        as_raw = dict(types)
        as_raw.update({raw: msgdefs.IMAGE for raw in stand_ins})
        found = _discover(as_raw)
        return [
            replace(c, topics=replace(c.topics, color=stand_ins.get(c.topics.color, c.topics.color), depth=stand_ins.get(c.topics.depth, c.topics.depth)))
            for c in found
        ]
    return _discover(types)


def _discover(types: dict[str, str]) -> list[CameraStreams]:
    cameras = _sdk_cameras(types)
    images = sorted(t for t, ty in types.items() if ty == msgdefs.IMAGE and not topics.SDK_IMAGE.match(t))
    infos = sorted(t for t, ty in types.items() if ty == msgdefs.CAMERA_INFO)
    # prefix -> layout index -> role -> topics present, in the layout's order of preference
    groups: dict[str, dict[int, dict[str, list[str]]]] = {}
    for index, layout in enumerate(topics.CAMERA_LAYOUTS):
        for role, suffix in layout.suffixes():
            for topic in infos if role in ("camera_info", "depth_info") else images:
                if topic.endswith(suffix):
                    roles = groups.setdefault(topic[: -len(suffix)], {}).setdefault(index, {})
                    if topic not in roles.setdefault(role, []):
                        roles[role].append(topic)
    for prefix in sorted(groups):
        camera = _camera_of(prefix, groups[prefix])
        if camera is not None:
            cameras.append(camera)
    return cameras


def _camera_of(prefix: str, by_layout: dict[int, dict[str, list[str]]]) -> CameraStreams | None:
    name = prefix.lstrip("/") or topics.ROOT_CAMERA_NAME
    partial = None
    for index in sorted(by_layout):
        layout, roles = topics.CAMERA_LAYOUTS[index], by_layout[index]
        color, info = prefix + layout.color, prefix + layout.camera_info
        depth_infos = set(roles.get("depth_info", ()))
        registered = [
            prefix + d for d in layout.depths
            if prefix + d in roles.get("depth", ())
            # openni's depth/image_raw sits beside its own camera_info: not registered.
            and not any(prefix + d == prefix + raw and prefix + i in depth_infos for raw, i in layout.raw_depths)
        ]
        raw = [(prefix + d, prefix + i) for d, i in layout.raw_depths if prefix + d in roles.get("raw_depth", ()) and prefix + i in depth_infos]
        has_color, has_info = color in roles.get("color", ()), info in roles.get("camera_info", ())
        if has_color and has_info and registered:
            return CameraStreams(CameraTopics(name, color, registered[0], info), layout.name)
        if has_color and has_info and raw:
            return CameraStreams(CameraTopics(name, color, raw[0][0], info), layout.name, registered=False, depth_info=raw[0][1])
        if has_color or has_info or registered:
            partial = partial or (layout, roles, has_color, has_info, bool(registered))
    if partial is None:
        return None  # only a depth camera's own topics: no colour camera to register to
    layout, roles, has_color, has_info, has_depth = partial
    present = ", ".join(t for role in ("color", "depth", "camera_info") for t in roles.get(role, [])[:1])
    if not has_color:
        raise BadInputError(f"camera {name!r} has {present} but no colour image {prefix + layout.color} (sensor_msgs/msg/Image)")
    if not has_info:
        raise BadInputError(f"camera {name!r} has {present} but no {prefix + layout.camera_info} (sensor_msgs/msg/CameraInfo)")
    registered_names = " or ".join(prefix + s for s in layout.depths)
    raw_names = " or ".join(f"{prefix + d} + {prefix + i}" for d, i in layout.raw_depths)
    raise BadInputError(
        f"camera {name!r} has {present} but no depth registered to colour ({registered_names})"
        + (f" and no depth with its own camera_info ({raw_names})" if raw_names else "")
        + "; with the RealSense driver record with align_depth.enable:=true, or pass the topics explicitly"
    )
