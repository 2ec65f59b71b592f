"""Depth that was not registered to colour when recorded is registered on read.

Two cameras with a known extrinsic look at an analytic scene (a tilted plane with a
box in front of it); the depth camera's image is rendered exactly and written the way
a rig writes it: a librealsense SDK / RealSense Viewer bag (ROS 1, Z16 in the SDK's
depth units, per-stream extrinsics on .../tf/0), and a RealSense ROS 2 bag recorded
with the driver's default `align_depth.enable:=false` (depth in its own frame, the
extrinsic on /tf_static). The depth read back must lie, at every colour pixel the
depth camera sees, within the true depths of its neighbourhood, the box must win over
the plane behind it, and the colour image must be untouched.
"""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.geometry import CameraIntrinsics, invert_transform, make_transform
from hrcdata.recording import Recording
from hrcdata.recording.info import summarise
from rig_bags import (
    STREAM_INFO, PlaneAndBox, Ros1Bag, Ros2Bag, camera_info, image, render_depth, tf_message, transform,
)

# A D435 at 640x480 has depth fx ~390 and colour fx ~613; these keep that ratio at a
# test's size. The baseline is wider than the D435's 15 mm so that the box hides a
# band of the plane several pixels wide from one camera and not the other.
K_DEPTH = CameraIntrinsics(80, 60, 48.75, 48.75, 39.5, 29.5)
K_COLOR = CameraIntrinsics(96, 72, 92.0, 92.0, 47.5, 35.5)
ANGLE = np.deg2rad(2.0)
ROTATION = np.array([[np.cos(ANGLE), 0, np.sin(ANGLE)], [0, 1, 0], [-np.sin(ANGLE), 0, np.cos(ANGLE)]])
T_COLOR_DEPTH = make_transform(ROTATION, [-0.05, 0.002, 0.001])  # p_color = T · p_depth
SCENE = PlaneAndBox(offset=1.5, box_z=0.5, box_xy=(-0.08, 0.02, -0.05, 0.04))
FRAMES = 3
PERIOD = 33_333_333


def rays(k: CameraIntrinsics, margin: int = 0) -> np.ndarray:
    """Rays (z = 1) through the pixel centres, the grid grown by `margin` pixels."""
    v, u = np.mgrid[-margin : k.height + margin, -margin : k.width + margin].astype(float)
    return np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)


def scene_truth(margin: int = 0):
    """True depth at each colour pixel (of a grid grown by `margin`), and whether the
    depth camera sees that point."""
    r = rays(K_COLOR, margin)
    truth = SCENE.depth_along(np.zeros(3), r)
    points = r * truth[..., None]
    T_depth_color = invert_transform(T_COLOR_DEPTH)
    in_depth = points @ T_depth_color[:3, :3].T + T_depth_color[:3, 3]
    u = K_DEPTH.fx * in_depth[..., 0] / in_depth[..., 2] + K_DEPTH.cx
    v = K_DEPTH.fy * in_depth[..., 1] / in_depth[..., 2] + K_DEPTH.cy
    ray = np.stack([(u - K_DEPTH.cx) / K_DEPTH.fx, (v - K_DEPTH.cy) / K_DEPTH.fy, np.ones_like(u)], axis=-1)
    seen_z = SCENE.depth_along(T_COLOR_DEPTH[:3, 3], ray @ T_COLOR_DEPTH[:3, :3].T)
    inside = (u > 0) & (u < K_DEPTH.width - 1) & (v > 0) & (v < K_DEPTH.height - 1)
    visible = inside & np.isclose(seen_z, in_depth[..., 2], atol=1e-9)
    return truth, visible


def neighbourhood(a: np.ndarray, reduce, radius: int = 2) -> np.ndarray:
    """`reduce` (np.minimum / np.maximum / np.logical_and) over each pixel's (2r+1)^2
    block of a grid grown by `radius` on each side; the result has the inner size."""
    h, w = a.shape[0] - 2 * radius, a.shape[1] - 2 * radius
    out = a[radius : radius + h, radius : radius + w].copy()
    for dy in range(2 * radius + 1):
        for dx in range(2 * radius + 1):
            out = reduce(out, a[dy : dy + h, dx : dx + w])
    return out


def assert_like_the_scene(depth_m: np.ndarray, quantum_m: float):
    # A depth pixel's footprint reaches ~1.3 colour pixels from its centre's projection:
    # the value at a colour pixel is a true depth within its 5x5 block.
    truth, visible = scene_truth(margin=2)
    interior = neighbourhood(visible, np.logical_and)  # the depth camera sees the whole block
    assert interior.sum() > 0.6 * interior.size
    low, high = neighbourhood(truth, np.minimum), neighbourhood(truth, np.maximum)
    slack = quantum_m + 1e-6
    got = depth_m[interior]
    assert np.isfinite(got).all(), f"{np.isnan(got).sum()} holes where the depth camera sees the scene"
    assert ((got >= low[interior] - slack) & (got <= high[interior] + slack)).all()
    # The nearest surface wins: where the colour camera sees only the box, the plane
    # the depth camera sees beside the box (it projects onto the same pixels) is hidden.
    box = interior & (high == SCENE.box_z)
    assert box.sum() > 100
    np.testing.assert_allclose(depth_m[box], SCENE.box_z, atol=slack)
    # Depth the colour camera sees but the depth camera does not: no invented values.
    shadow = ~neighbourhood(visible, np.logical_or) & np.isfinite(truth[2:-2, 2:-2])
    assert shadow.sum() > 10 and np.isnan(depth_m[shadow]).all()


def frames_truth(seed: int = 0):
    rng = np.random.default_rng(seed)
    depth_z = render_depth(SCENE, K_DEPTH, T_COLOR_DEPTH)
    return depth_z, [rng.integers(0, 256, (K_COLOR.height, K_COLOR.width, 3), dtype=np.uint8) for _ in range(FRAMES)]


def write_sdk_bag(path, depth_units: float = 0.0001, with_extrinsics: bool = True):
    """A librealsense SDK recording of a D435 (topics as librealsense's ros_writer names them)."""
    depth_z, colours = frames_truth()
    z16 = np.rint(depth_z / depth_units).astype(np.uint16)
    with Ros1Bag(path, "lz4") as bag:
        s = bag.store
        bag.write("/file_version", "std_msgs/msg/UInt32", s.types["std_msgs/msg/UInt32"](data=4), 0)
        for sensor, stream, k, model, encoding in (
            (0, "Depth_0", K_DEPTH, "Brown Conrady", "mono16"), (1, "Color_0", K_COLOR, "Inverse Brown Conrady", "rgb8"),
        ):
            prefix = f"/device_0/sensor_{sensor}/{stream}"
            bag.write(f"{prefix}/info", STREAM_INFO, s.types[STREAM_INFO](fps=30, encoding=encoding, is_recommended=True), 0)
            bag.write(f"{prefix}/info/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(s, 0, "", k, model, fill_p=False), 0)
            if with_extrinsics:  # stream/tf/0 maps the reference stream's (depth's) points into the stream
                T = np.eye(4) if stream == "Depth_0" else T_COLOR_DEPTH
                bag.write(f"{prefix}/tf/0", "geometry_msgs/msg/Transform", transform(s, T), 0)
        bag.write("/device_0/sensor_0/option/Depth_Units/value", "std_msgs/msg/Float32", s.types["std_msgs/msg/Float32"](data=depth_units), 0)
        for i in range(FRAMES):
            device_ms = 81_234_567_000_000 + i * PERIOD  # the device clock
            log = 1_000_000 + i * PERIOD
            bag.write("/device_0/sensor_0/Depth_0/image/data", "sensor_msgs/msg/Image", image(s, device_ms, "", z16, "mono16"), log)
            bag.write("/device_0/sensor_1/Color_0/image/data", "sensor_msgs/msg/Image", image(s, device_ms + 2_100_000, "", colours[i], "rgb8"), log + 3_000_000)
    return colours


def test_librealsense_sdk_bag_is_found_and_registered_on_read(tmp_path):
    path = tmp_path / "20240101_120000.bag"
    colours = write_sdk_bag(path)
    with Recording(path) as rec:
        assert rec.camera_names == ("device_0",)
        assert rec.intrinsics["device_0"] == K_COLOR
        frames = list(rec.frames())
        assert "registered to colour on read" in rec.depth_registration("device_0")
    assert len(frames) == FRAMES
    for synced, rgb in zip(frames, colours):
        frame = synced["device_0"]
        np.testing.assert_array_equal(frame.color, rgb)
        assert frame.depth_m.shape == (K_COLOR.height, K_COLOR.width)
        assert_like_the_scene(frame.depth_m, quantum_m=0.0001 / 2)
    info = summarise(path)
    (camera,) = info.cameras
    assert camera.registered_on_read and "/device_0/sensor_1/Color_0/tf/0" in camera.depth
    assert (camera.width, camera.height) == (96, 72) and info.container == "ros1" and info.compression == "lz4 chunks"
    assert camera.depth_skew_ms["median_ms"] == pytest.approx(2.1)


def test_sdk_bag_without_extrinsics_is_refused(tmp_path, capsys):
    path = tmp_path / "no_tf.bag"
    write_sdk_bag(path, with_extrinsics=False)
    assert main(["record", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "depth->colour extrinsic" in err and "not registered to colour" in err, err


DEPTH_OPTICAL, COLOR_OPTICAL = "camera_depth_optical_frame", "camera_color_optical_frame"
OPTICAL_FROM_BODY = make_transform(np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]]).T)


def static_tree():
    """The driver's /tf_static: camera_link -> {depth,color}_frame -> *_optical_frame,
    such that T_colour-optical_depth-optical = T_COLOR_DEPTH."""
    T_link_depth_optical = make_transform(translation=[0.0, 0.0, 0.0]) @ OPTICAL_FROM_BODY
    T_link_color_optical = T_link_depth_optical @ invert_transform(T_COLOR_DEPTH)
    T_link_color_frame = T_link_color_optical @ invert_transform(OPTICAL_FROM_BODY)
    return [
        ("camera_link", "camera_depth_frame", np.eye(4)),
        ("camera_depth_frame", DEPTH_OPTICAL, OPTICAL_FROM_BODY),
        ("camera_link", "camera_color_frame", T_link_color_frame),
        ("camera_color_frame", COLOR_OPTICAL, OPTICAL_FROM_BODY),
    ]


def write_unaligned_ros2_bag(path, with_static: bool = True):
    depth_z, colours = frames_truth(seed=1)
    mm = np.rint(depth_z * 1000).astype(np.uint16)
    ns = "/camera/camera"
    with Ros2Bag(path, "chunks") as bag:
        s = bag.store
        if with_static:
            bag.write("/tf_static", "tf2_msgs/msg/TFMessage", tf_message(s, 0, static_tree()), 0)
        for i in range(FRAMES):
            stamp = 1_700_000_000 * 10**9 + i * PERIOD
            bag.write(f"{ns}/color/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(s, stamp, COLOR_OPTICAL, K_COLOR), stamp)
            bag.write(f"{ns}/color/image_raw", "sensor_msgs/msg/Image", image(s, stamp, COLOR_OPTICAL, colours[i], "rgb8"), stamp)
            bag.write(f"{ns}/depth/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(s, stamp, DEPTH_OPTICAL, K_DEPTH), stamp)
            bag.write(f"{ns}/depth/image_rect_raw", "sensor_msgs/msg/Image", image(s, stamp, DEPTH_OPTICAL, mm, "16UC1"), stamp)
    return colours


def test_ros2_driver_without_align_depth_is_registered_with_tf_static(tmp_path):
    colours = write_unaligned_ros2_bag(tmp_path / "unaligned")
    with Recording(tmp_path / "unaligned") as rec:
        assert rec.streams[0].depth_info == "/camera/camera/depth/camera_info"
        np.testing.assert_allclose(rec.registrations["camera/camera"].T_color_depth, T_COLOR_DEPTH, atol=1e-12)
        frames = list(rec.frames())
    assert len(frames) == FRAMES
    for synced, rgb in zip(frames, colours):
        np.testing.assert_array_equal(synced["camera/camera"].color, rgb)
        assert synced["camera/camera"].frame_id == COLOR_OPTICAL
        assert_like_the_scene(synced["camera/camera"].depth_m, quantum_m=0.0005)


def test_unregistered_depth_without_an_extrinsic_is_refused(tmp_path, capsys):
    write_unaligned_ros2_bag(tmp_path / "no_static", with_static=False)
    assert main(["record", "info", str(tmp_path / "no_static")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    for fragment in ("not registered to colour", "/tf_static between 'camera_depth_optical_frame' and 'camera_color_optical_frame'", "align_depth.enable:=true"):
        assert fragment in err, err
