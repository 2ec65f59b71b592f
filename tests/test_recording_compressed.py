"""Bags whose images exist only through image_transport's compressed transports.

Written with the independent `rosbags` library in the RealSense ROS 2 driver's layout
(`/camera/camera/color/image_raw/compressed`, `.../aligned_depth_to_color/image_raw/
compressedDepth`, camera_info, /tf_static) and in hrcdata's own (`/<cam>/color/image_raw/
compressed`, `/<cam>/depth/image_raw/compressedDepth`), with JPEG and PNG colour and
PNG and RVL depth. Discovery must find them without options; depth must be the raw
millimetres written, pixel-exact; colour exact for PNG and within JPEG's error; raw
topics win where both exist; a corrupt payload gives one line naming file, topic, stamp.

The RVL encoder below is the published algorithm (Wilson 2017), written here only to
round-trip the reader's decoder.
"""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest

from hrcdata.errors import BadInputError
from hrcdata.frames import CameraTopics
from hrcdata.geometry import CameraIntrinsics, make_transform
from hrcdata.recording import Recording
from hrcdata.recording.compressed import decode_rvl
from hrcdata.recording.info import summarise
from rig_bags import Ros1Bag, Ros2Bag, camera_info, header, image, tf_message

K = CameraIntrinsics(64, 48, 60.0, 60.0, 31.5, 23.5)
FRAMES = 3
PERIOD = 33_333_333
T0 = 1_700_000_000_000_000_000
COMPRESSED = "sensor_msgs/msg/CompressedImage"


# ----------------------------------------------------------------------------- RVL encoder (test only)
class _Nibbles:
    def __init__(self):
        self.words: list[int] = []
        self.word = 0
        self.count = 0

    def vle(self, value: int) -> None:
        while True:
            nibble = value & 0x7
            value >>= 3
            if value:
                nibble |= 0x8
            self.word = ((self.word << 4) | nibble) & 0xFFFFFFFF
            self.count += 1
            if self.count == 8:
                self.words.append(self.word)
                self.word, self.count = 0, 0
            if not value:
                return

    def finish(self) -> bytes:
        if self.count:
            self.words.append((self.word << (4 * (8 - self.count))) & 0xFFFFFFFF)
        return struct.pack(f"<{len(self.words)}I", *self.words)


def encode_rvl(values: np.ndarray) -> bytes:
    flat = [int(v) for v in np.asarray(values, np.uint16).ravel()]
    out, i, previous = _Nibbles(), 0, 0
    while i < len(flat):
        zeros = 0
        while i < len(flat) and flat[i] == 0:
            zeros, i = zeros + 1, i + 1
        out.vle(zeros)
        j = i
        while j < len(flat) and flat[j] != 0:
            j += 1
        out.vle(j - i)
        for current in flat[i:j]:
            delta = current - previous
            out.vle(((delta << 1) ^ (delta >> 31)) & 0xFFFFFFFF)
            previous = current
        i = j
    return out.finish()


# ----------------------------------------------------------------------------- scene and messages
def depth_mm(frame: int) -> np.ndarray:
    """16UC1 millimetres with holes (0), runs, steps and values above 32767."""
    rng = np.random.default_rng(frame)
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    mm = (800 + 7 * u + 3 * v + 50 * frame + rng.integers(-4, 5, size=u.shape)).astype(np.uint16)
    mm[rng.random(u.shape) < 0.1] = 0
    mm[10:20, 5:30] = 0
    mm[30:34, 40:60] = 40000 + frame
    mm[0, 0] = 65535
    return mm


def color_rgb(frame: int) -> np.ndarray:
    """A smooth RGB image (JPEG-friendly) with distinct channels, so an R/B swap shows."""
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(float)
    r = 40 + 3 * u + 10 * frame
    g = 60 + 3 * v
    b = 220 - 2 * u - v
    return np.clip(np.stack([r, g, b], axis=-1), 0, 255).astype(np.uint8)


def compressed_color(store, stamp, frame_id, rgb, fmt):
    codec = "png" if "png" in fmt else "jpeg"
    order_rgb = fmt.endswith("compressed rgb8")
    source = rgb if order_rgb else rgb[:, :, ::-1]  # OpenCV encodes what it is given as BGR
    params = [] if codec == "png" else [cv2.IMWRITE_JPEG_QUALITY, 95]
    ok, data = cv2.imencode(".png" if codec == "png" else ".jpg", np.ascontiguousarray(source), params)
    assert ok
    return store.types[COMPRESSED](header=header(store, stamp, frame_id), format=fmt, data=np.frombuffer(data.tobytes(), np.uint8))


def compressed_depth(store, stamp, frame_id, mm, method, fmt=None):
    config = struct.pack("<iff", 0, 0.0, 0.0)
    if method == "png":
        ok, png = cv2.imencode(".png", mm)
        assert ok
        payload = png.tobytes()
    else:
        payload = struct.pack("<II", mm.shape[1], mm.shape[0]) + encode_rvl(mm)
    fmt = fmt or f"16UC1; compressedDepth {method}"
    return store.types[COMPRESSED](header=header(store, stamp, frame_id), format=fmt, data=np.frombuffer(config + payload, np.uint8))


LAYOUTS = {
    # name: (camera, colour raw topic, depth raw topic, camera_info, optical frame)
    "realsense_ros2": ("camera/camera", "/camera/camera/color/image_raw", "/camera/camera/aligned_depth_to_color/image_raw",
                       "/camera/camera/color/camera_info", "camera_color_optical_frame"),
    "realsense_ros1": ("camera", "/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw",
                       "/camera/color/camera_info", "camera_color_optical_frame"),
    "hrcdata": ("cam_a", "/cam_a/color/image_raw", "/cam_a/depth/image_raw", "/cam_a/color/camera_info", "cam_a_color_optical_frame"),
}


def write_bag(path, layout, color_fmt, depth_method, *, raw_too=False, corrupt=None, depth_fmt=None, ros1=False):
    """A rosbag2 (MCAP) directory (a ROS 1 bag with `ros1`); `corrupt` ("color" or
    "depth") truncates frame 1's payload."""
    _, color, depth, info, frame_id = LAYOUTS[layout]
    with (Ros1Bag(path) if ros1 else Ros2Bag(path)) as bag:
        store = bag.store
        links = [("camera_link", frame_id, make_transform(np.eye(3), [0.0, 0.015, 0.0]))]
        bag.write("/tf_static", "tf2_msgs/msg/TFMessage", tf_message(store, T0, links), T0)
        for i in range(FRAMES):
            t = T0 + i * PERIOD
            bag.write(info, "sensor_msgs/msg/CameraInfo", camera_info(store, t, frame_id, K), t)
            c = compressed_color(store, t, frame_id, color_rgb(i), color_fmt)
            d = compressed_depth(store, t + 1000, frame_id, depth_mm(i), depth_method, depth_fmt)
            if corrupt and i == 1:
                msg = c if corrupt == "color" else d
                msg.data = msg.data[: len(msg.data) * 2 // 3]
            bag.write(color + "/compressed", COMPRESSED, c, t)
            bag.write(depth + "/compressedDepth", COMPRESSED, d, t + 1000)
            if raw_too:
                # raw images that differ from the compressed ones: which was read shows
                bag.write(color, "sensor_msgs/msg/Image", image(store, t, frame_id, 255 - color_rgb(i), "rgb8"), t)
                bag.write(depth, "sensor_msgs/msg/Image", image(store, t + 1000, frame_id, depth_mm(i) // 2, "16UC1"), t + 1000)
    return path


COLOR_FORMATS = ["rgb8; jpeg compressed bgr8", "bgr8; png compressed bgr8", "jpeg", "png", "rgb8; png compressed rgb8"]


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@pytest.mark.parametrize("color_fmt, depth_method", [
    ("rgb8; jpeg compressed bgr8", "rvl"),
    ("bgr8; png compressed bgr8", "png"),
    ("jpeg", "png"),
    ("png", "rvl"),
    ("rgb8; png compressed rgb8", "rvl"),
])
def test_compressed_bag_reads_like_raw(tmp_path, layout, color_fmt, depth_method):
    ros1 = layout == "realsense_ros1"
    path = write_bag(tmp_path / ("bag.bag" if ros1 else "bag"), layout, color_fmt, depth_method, ros1=ros1)
    camera, color, depth, info, _ = LAYOUTS[layout]
    with Recording(path) as rec:  # no options: discovery finds the compressed topics
        assert rec.camera_names == (camera,)
        assert rec.cameras[0].color == color + "/compressed"
        assert rec.cameras[0].depth == depth + "/compressedDepth"
        assert rec.cameras[0].camera_info == info
        codec = "png" if "png" in color_fmt else "jpeg"
        assert rec.transports(camera) == (f"compressed {codec}", f"compressedDepth {depth_method}")
        frames = list(rec.frames())
    assert len(frames) == FRAMES
    for i, synced in enumerate(frames):
        frame = synced[camera]
        assert frame.color.dtype == np.uint8 and frame.color.shape == (K.height, K.width, 3)
        assert frame.depth_m.dtype == np.float32 and frame.depth_m.shape == (K.height, K.width)
        mm = depth_mm(i)
        # pixel-exact: the same floats as a raw 16UC1 image gives (mm / 1000, NaN for 0)
        expected = mm.astype(np.float32) / np.float32(1000.0)
        expected[mm == 0] = np.nan
        np.testing.assert_array_equal(frame.depth_m, expected)
        truth = color_rgb(i).astype(int)
        error = np.abs(frame.color.astype(int) - truth)
        if codec == "png":
            assert error.max() == 0
        else:
            assert error.mean() < 2.0 and error.max() < 24  # JPEG's error, and no channel swap
            assert np.abs(frame.color.astype(int) - truth[:, :, ::-1]).mean() > 40


def test_record_info_reports_the_transports(tmp_path):
    path = write_bag(tmp_path / "bag", "realsense_ros2", "rgb8; jpeg compressed bgr8", "rvl")
    summary = summarise(path)
    (cam,) = summary.cameras
    assert (cam.color_transport, cam.depth_transport) == ("compressed jpeg", "compressedDepth rvl")
    assert summary.synchronised_frames == FRAMES
    assert "colour compressed jpeg, depth compressedDepth rvl" in summary.render()
    assert type(summary).from_json(summary.to_json()) == summary


def test_older_depth_format_without_a_method_is_png(tmp_path):
    path = write_bag(tmp_path / "bag", "hrcdata", "png", "png", depth_fmt="16UC1; compressedDepth")
    with Recording(path) as rec:
        frame = next(iter(rec.frames()))["cam_a"]
        assert rec.transports("cam_a")[1] == "compressedDepth png"
    mm = depth_mm(0)
    np.testing.assert_array_equal(np.nan_to_num(frame.depth_m * 1000).round().astype(np.uint16), mm)


def test_compressed_topics_passed_explicitly(tmp_path):
    path = write_bag(tmp_path / "bag", "hrcdata", "png", "rvl")
    topics = CameraTopics("front", "/cam_a/color/image_raw/compressed", "/cam_a/depth/image_raw/compressedDepth", "/cam_a/color/camera_info")
    with Recording(path, cameras=[topics]) as rec:
        frame = next(iter(rec.frames()))["front"]
    np.testing.assert_array_equal(frame.color, color_rgb(0))
    np.testing.assert_array_equal(np.nan_to_num(frame.depth_m * 1000).round().astype(np.uint16), depth_mm(0))


@pytest.mark.parametrize("layout", ["hrcdata", "realsense_ros2"])
def test_raw_wins_where_both_exist(tmp_path, layout):
    path = write_bag(tmp_path / "bag", layout, "bgr8; png compressed bgr8", "rvl", raw_too=True)
    camera, color, depth, _, _ = LAYOUTS[layout]
    with Recording(path) as rec:
        assert (rec.cameras[0].color, rec.cameras[0].depth) == (color, depth)
        assert rec.transports(camera) == ("raw", "raw")
        assert any(color + "/compressed" in n and "raw" in n for n in rec.notes)
        assert any(depth + "/compressedDepth" in n for n in rec.notes)
        frame = next(iter(rec.frames()))[camera]
    np.testing.assert_array_equal(frame.color, 255 - color_rgb(0))
    mm = depth_mm(0) // 2
    np.testing.assert_array_equal(np.nan_to_num(frame.depth_m * 1000).round().astype(np.uint16), mm)
    assert any(color + "/compressed" in n for n in summarise(path).notes)


@pytest.mark.parametrize("color_fmt, depth_method, corrupt, topic_suffix", [
    ("rgb8; jpeg compressed bgr8", "png", "color", "/color/image_raw/compressed"),
    ("bgr8; png compressed bgr8", "png", "color", "/color/image_raw/compressed"),
    ("png", "png", "depth", "/depth/image_raw/compressedDepth"),
    ("png", "rvl", "depth", "/depth/image_raw/compressedDepth"),
])
def test_corrupt_payload_is_one_clear_line(tmp_path, capfd, color_fmt, depth_method, corrupt, topic_suffix):
    path = write_bag(tmp_path / "bag", "hrcdata", color_fmt, depth_method, corrupt=corrupt)
    capfd.readouterr()
    with Recording(path) as rec:
        with pytest.raises(BadInputError) as err:
            list(rec.frames())
    assert capfd.readouterr().err == ""  # our line alone: no decoder chatter on stderr
    message = str(err.value)
    stamp = T0 + PERIOD + (1000 if corrupt == "depth" else 0)
    assert "\n" not in message
    assert str(path) in message and f"/cam_a{topic_suffix}" in message and f"{stamp} ns" in message
    assert "corrupt" in message


def test_rvl_round_trips_edge_values():
    rng = np.random.default_rng(3)
    cases = [
        np.zeros(17, np.uint16),
        np.full(9, 65535, np.uint16),
        np.array([1, 0, 0, 65535, 1, 2, 0, 30000, 0], np.uint16),
        rng.integers(0, 65536, size=1001).astype(np.uint16),
        np.where(rng.random(500) < 0.5, 0, rng.integers(1, 5000, size=500)).astype(np.uint16),
    ]
    for values in cases:
        np.testing.assert_array_equal(decode_rvl(encode_rvl(values), len(values)), values)
    with pytest.raises(ValueError):
        decode_rvl(encode_rvl(cases[3])[:100], len(cases[3]))


def test_depth_registered_on_read_from_compressed_depth(tmp_path):
    """The RealSense ROS 2 driver's default (align_depth.enable:=false): depth on
    depth/image_rect_raw/compressedDepth with its own camera_info, extrinsic on /tf_static."""
    path = tmp_path / "bag"
    prefix, color_frame, depth_frame = "/camera/camera", "camera_color_optical_frame", "camera_depth_optical_frame"
    with Ros2Bag(path) as bag:
        store = bag.store
        links = [("camera_link", color_frame, np.eye(4)), ("camera_link", depth_frame, np.eye(4))]
        bag.write("/tf_static", "tf2_msgs/msg/TFMessage", tf_message(store, T0, links), T0)
        for i in range(FRAMES):
            t = T0 + i * PERIOD
            bag.write(prefix + "/color/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(store, t, color_frame, K), t)
            bag.write(prefix + "/depth/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(store, t, depth_frame, K), t)
            bag.write(prefix + "/color/image_raw/compressed", COMPRESSED, compressed_color(store, t, color_frame, color_rgb(i), "jpeg"), t)
            msg = compressed_depth(store, t, depth_frame, np.full((K.height, K.width), 1234, np.uint16), "rvl")
            bag.write(prefix + "/depth/image_rect_raw/compressedDepth", COMPRESSED, msg, t)
    with Recording(path) as rec:
        assert rec.cameras[0].depth == prefix + "/depth/image_rect_raw/compressedDepth"
        assert "camera/camera" in rec.registrations
        assert rec.transports("camera/camera") == ("compressed jpeg", "compressedDepth rvl")
        frames = list(rec.frames())
    assert len(frames) == FRAMES
    depth = frames[0]["camera/camera"].depth_m
    assert np.isfinite(depth).mean() > 0.9
    np.testing.assert_allclose(depth[np.isfinite(depth)], 1.234, atol=1e-6)


def test_32fc1_compressed_depth_is_refused_in_one_line(tmp_path):
    path = write_bag(tmp_path / "bag", "hrcdata", "png", "png", depth_fmt="32FC1; compressedDepth png")
    with Recording(path) as rec:
        with pytest.raises(BadInputError, match=r"compressedDepth of '32FC1'.* is not supported") as err:
            list(rec.frames())
    assert "\n" not in str(err.value) and "/cam_a/depth/image_raw/compressedDepth at" in str(err.value)
