"""Bags a real rig produces, written by `rosbags`, read pixel-exact.

RealSense ROS 2 (`ros2 bag record`: a directory, split files, every compression mode,
MCAP and sqlite3 storage), RealSense ROS 1 and the Azure Kinect layout; /tf_static,
/tf and /joint_states come through unchanged.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml

from hrcdata.cli import main
from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, depth_mm_u16_to_m, make_transform
from hrcdata.recording import Recording
from rig_bags import Ros1Bag, Ros2Bag, camera_info, image, joint_state, split_bag, tf_message

K = CameraIntrinsics(12, 8, 10.5, 10.0, 5.5, 3.5, (0.05, -0.01, 0.001, 0.0, 0.0))
PERIOD = 33_333_333
START = 1_700_000_000 * 10**9
STATIC = [
    ("base_link", "camera_link", make_transform(translation=[0.4, 0.0, 1.1])),
    ("camera_link", "camera_color_frame", make_transform(translation=[0.0, 0.015, 0.0])),
    ("camera_color_frame", "camera_color_optical_frame", make_transform(np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]]).T)),
]
OPTICAL = "camera_color_optical_frame"
JOINTS = ("shoulder_pan_joint", "elbow_joint")


def realsense_truth(frames: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(frames):
        rgb = rng.integers(0, 256, (K.height, K.width, 3), dtype=np.uint8)
        depth = rng.integers(300, 4000, (K.height, K.width), dtype=np.uint16)
        depth[rng.random(depth.shape) < 0.1] = 0
        out.append((START + i * PERIOD, rgb, depth))
    return out


def write_rig(bag, truth, *, ns: str, depth_topic: str, encodings=("rgb8", "16UC1"), ros1: bool = False):
    """A RealSense-style rig: colour, aligned depth, camera_info, /tf_static, /tf, joints."""
    store = bag.store
    bag.write("/tf_static", "tf2_msgs/msg/TFMessage", tf_message(store, truth[0][0], STATIC), truth[0][0] - 5_000_000)
    for i, (stamp, rgb, depth) in enumerate(truth):
        latency = 2_000_000 + 1_000_000 * (i % 3)  # messages reach the recorder a little later
        pixels = rgb[:, :, ::-1] if encodings[0] == "bgr8" else rgb
        bag.write(f"{ns}/color/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(store, stamp, OPTICAL, K), stamp + latency)
        bag.write(f"{ns}/color/image_raw", "sensor_msgs/msg/Image", image(store, stamp, OPTICAL, pixels, encodings[0]), stamp + latency)
        bag.write(depth_topic, "sensor_msgs/msg/Image", image(store, stamp + 1_000_000, OPTICAL, depth, encodings[1]), stamp + latency + 500_000)
        bag.write("/tf", "tf2_msgs/msg/TFMessage", tf_message(store, stamp, [("base_link", "tool0", make_transform(translation=[0.1 * i, 0, 0.3]))]), stamp)
        bag.write("/joint_states", "sensor_msgs/msg/JointState", joint_state(store, stamp, JOINTS, [0.1 * i, -0.5]), stamp)


def assert_reads_exactly(path, truth, camera: str):
    with Recording(path) as rec:
        assert rec.camera_names == (camera,)
        frames = list(rec.frames())
        assert rec.unmatched_frames == 0
        assert rec.intrinsics[camera] == K
        static = rec.static_transforms()
        tf = list(rec.transforms())
        joints = list(rec.joint_states())
        assert rec.depth_registration(camera) == "registered to colour by the recorder"
    assert [f.stamp_ns for f in frames] == [t[0] for t in truth]
    for synced, (stamp, rgb, depth) in zip(frames, truth):
        frame = synced[camera]
        np.testing.assert_array_equal(frame.color, rgb)
        np.testing.assert_array_equal(frame.depth_m, depth_mm_u16_to_m(depth))
        assert frame.frame_id == OPTICAL and frame.stamp_ns == stamp
        assert frame.color.flags.writeable and frame.depth_m.flags.writeable  # frames own their pixels
    # A real rig's frame names and static transforms come through unchanged.
    assert [(t.parent, t.child) for t in static] == [(p, c) for p, c, _ in STATIC]
    for got, (_, _, want) in zip(static, STATIC):
        np.testing.assert_allclose(got.matrix, want, atol=1e-12)
    assert [m.stamp_ns for m in tf] == [t[0] for t in truth]
    np.testing.assert_allclose(tf[2].transforms[0].matrix, make_transform(translation=[0.2, 0, 0.3]), atol=1e-12)
    assert [j.names for j in joints] == [JOINTS] * len(truth) and joints[2].positions == pytest.approx((0.2, -0.5))


@pytest.mark.parametrize("compression", ["none", "chunks", "message", "file"])
def test_realsense_ros2_bag_directory_in_every_compression_mode(tmp_path, compression):
    truth = realsense_truth(4)
    bag_dir = tmp_path / f"rs_{compression}"
    with Ros2Bag(bag_dir, compression) as bag:
        write_rig(bag, truth, ns="/camera/camera", depth_topic="/camera/camera/aligned_depth_to_color/image_raw")
    assert_reads_exactly(bag_dir, truth, "camera/camera")
    with Recording(bag_dir) as rec:
        expected = {"none": "none", "chunks": "zstd chunks", "message": "zstd per message", "file": "zstd per file"}[compression]
        assert rec.source.kind == "rosbag2" and rec.source.compression == expected


def test_sqlite3_storage_bag_directory(tmp_path):
    truth = realsense_truth(3)
    with Ros2Bag(tmp_path / "humble", storage="sqlite3") as bag:
        write_rig(bag, truth, ns="/camera/camera", depth_topic="/camera/camera/aligned_depth_to_color/image_raw")
    assert_reads_exactly(tmp_path / "humble", truth, "camera/camera")


def test_a_bare_mcap_file_of_a_message_compressed_bag(tmp_path):
    """The .mcap copied out of a `--compression-mode message` bag still reads."""
    truth = realsense_truth(3)
    with Ros2Bag(tmp_path / "bag", "message") as bag:
        write_rig(bag, truth, ns="/camera/camera", depth_topic="/camera/camera/aligned_depth_to_color/image_raw")
    assert_reads_exactly(tmp_path / "bag" / "bag.mcap", truth, "camera/camera")


@pytest.fixture
def split(tmp_path):
    truth = realsense_truth(6)
    with Ros2Bag(tmp_path / "whole") as bag:
        write_rig(bag, truth, ns="/camera/camera", depth_topic="/camera/camera/aligned_depth_to_color/image_raw")
    return truth, tmp_path


def test_split_bag_reads_as_one_recording(split):
    truth, tmp_path = split
    files = split_bag(tmp_path / "whole", tmp_path / "rig", cut_ns=truth[3][0])
    assert [f.name for f in files] == ["rig_0.mcap", "rig_1.mcap"]
    assert_reads_exactly(tmp_path / "rig", truth, "camera/camera")
    with Recording(tmp_path / "rig") as rec:
        assert rec.source.files == tuple(files) and rec.message_count("/camera/camera/color/image_raw") == 6


def test_split_bag_without_metadata_reads_its_files_in_index_order(split):
    truth, tmp_path = split
    split_bag(tmp_path / "whole", tmp_path / "crashed", cut_ns=truth[3][0], keep_metadata=False)
    assert_reads_exactly(tmp_path / "crashed", truth, "camera/camera")
    with Recording(tmp_path / "crashed") as rec:
        assert rec.source.notes == ["no metadata.yaml: read 2 files in the order of their index"]


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("hrcdata: error: ") and "Traceback" not in err, err
    return lines[0]


def test_split_bag_with_a_missing_file_is_refused(split, capsys):
    truth, tmp_path = split
    files = split_bag(tmp_path / "whole", tmp_path / "rig", cut_ns=truth[3][0])
    files[1].unlink()
    assert main(["record", "info", str(tmp_path / "rig")]) == 2
    assert "lists rig_1.mcap, which is missing" in one_error_line(capsys)


def test_metadata_counting_more_messages_than_the_files_hold_is_refused(split, capsys):
    truth, tmp_path = split
    split_bag(tmp_path / "whole", tmp_path / "rig", cut_ns=truth[3][0])
    meta_path = tmp_path / "rig" / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    for entry in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == "/camera/camera/color/image_raw":
            entry["message_count"] += 1
    meta_path.write_text(yaml.safe_dump(meta))
    assert main(["record", "info", str(tmp_path / "rig")]) == 2
    line = one_error_line(capsys)
    assert "metadata.yaml says 7 messages on /camera/camera/color/image_raw, the files hold 6" in line


def test_metadata_may_not_point_outside_the_bag(split, capsys):
    truth, tmp_path = split
    split_bag(tmp_path / "whole", tmp_path / "rig", cut_ns=truth[3][0])
    outside = tmp_path / "elsewhere.mcap"
    shutil.copy(tmp_path / "rig" / "rig_0.mcap", outside)
    meta_path = tmp_path / "rig" / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    meta["rosbag2_bagfile_information"]["relative_file_paths"] = ["../elsewhere.mcap"]
    meta_path.write_text(yaml.safe_dump(meta))
    assert main(["record", "info", str(tmp_path / "rig")]) == 2
    assert "lists ../elsewhere.mcap, which is missing" in one_error_line(capsys)


def test_record_info_accepts_a_bag_directory(split, capsys):
    truth, tmp_path = split
    split_bag(tmp_path / "whole", tmp_path / "rig", cut_ns=truth[3][0])
    assert main(["record", "info", "--json", str(tmp_path / "rig")]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["container"] == "rosbag2" and info["files"] == [str(tmp_path / "rig" / f"rig_{i}.mcap") for i in range(2)]
    assert info["synchronised_frames"] == 6 and info["cameras"][0]["name"] == "camera/camera"


@pytest.mark.parametrize("compression", ["none", "lz4", "bz2"])
def test_realsense_ros1_bag(tmp_path, compression):
    """ROS Noetic with the realsense2_camera driver: /camera/..., CameraInfo's D, K, R, P."""
    truth = realsense_truth(4, seed=1)
    path = tmp_path / f"noetic_{compression}.bag"
    with Ros1Bag(path, compression) as bag:
        write_rig(bag, truth, ns="/camera", depth_topic="/camera/aligned_depth_to_color/image_raw", encodings=("bgr8", "16UC1"), ros1=True)
    assert_reads_exactly(path, truth, "camera")
    with Recording(path) as rec:
        assert rec.source.kind == "ros1" and rec.source.compression == ("none" if compression == "none" else f"{compression} chunks")


def test_azure_kinect_bag_directory(tmp_path):
    store_truth = realsense_truth(3, seed=2)
    with Ros2Bag(tmp_path / "k4a", "chunks") as bag:
        store = bag.store
        for stamp, rgb, depth in store_truth:
            bgra = np.dstack([rgb[:, :, ::-1], np.full(rgb.shape[:2], 255, np.uint8)])
            bag.write("/rgb/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(store, stamp, "rgb_camera_link", K), stamp)
            bag.write("/rgb/image_raw", "sensor_msgs/msg/Image", image(store, stamp, "rgb_camera_link", bgra, "bgra8"), stamp)
            bag.write("/depth_to_rgb/image_raw", "sensor_msgs/msg/Image", image(store, stamp, "rgb_camera_link", depth, "16UC1"), stamp)
    with Recording(tmp_path / "k4a") as rec:
        frames = list(rec.frames())
    assert rec.camera_names == ("camera",) and len(frames) == 3
    for synced, (_, rgb, depth) in zip(frames, store_truth):
        np.testing.assert_array_equal(synced["camera"].color, rgb)
        np.testing.assert_array_equal(synced["camera"].depth_m, depth_mm_u16_to_m(depth))


def write_camera(bag, truth, depth_topic: str, *, depth_frame: str = OPTICAL, depth_delay_ns: int = 0, color=True):
    """Colour, camera_info and one depth topic of a RealSense ROS 2 camera."""
    store, ns = bag.store, "/camera/camera"
    for stamp, rgb, depth in truth:
        if color:
            bag.write(f"{ns}/color/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(store, stamp, OPTICAL, K), stamp)
            bag.write(f"{ns}/color/image_raw", "sensor_msgs/msg/Image", image(store, stamp, OPTICAL, rgb, "rgb8"), stamp)
        late = stamp + depth_delay_ns
        bag.write(depth_topic, "sensor_msgs/msg/Image", image(store, late, depth_frame, depth, "16UC1"), late)


def test_driver_default_without_aligned_depth_says_to_enable_it(tmp_path, capsys):
    """`align_depth.enable:=false` (the driver's default) and no depth camera_info."""
    with Ros2Bag(tmp_path / "unaligned") as bag:
        write_camera(bag, realsense_truth(2), "/camera/camera/depth/image_rect_raw", depth_frame="camera_depth_optical_frame")
    assert main(["record", "info", str(tmp_path / "unaligned")]) == 2
    line = one_error_line(capsys)
    for fragment in ("align_depth.enable:=true", "/camera/camera/aligned_depth_to_color/image_raw", "/camera/camera/depth/camera_info"):
        assert fragment in line, line


def test_a_single_colour_frame_still_pairs(tmp_path):
    """One colour frame among 30 Hz depth: the tolerance comes from the depth stream."""
    truth = realsense_truth(5)
    with Ros2Bag(tmp_path / "sparse") as bag:
        write_camera(bag, truth[2:3], "/camera/camera/aligned_depth_to_color/image_raw", color=True)
        write_camera(bag, truth[:2] + truth[3:], "/camera/camera/aligned_depth_to_color/image_raw", color=False)
    with Recording(tmp_path / "sparse") as rec:
        assert rec.sync_tolerance_ns == PERIOD // 2
        (synced,) = rec.frames()
    np.testing.assert_array_equal(synced["camera/camera"].depth_m, depth_mm_u16_to_m(truth[2][2]))


def test_frames_that_exist_but_never_pair_say_so(tmp_path):
    with Ros2Bag(tmp_path / "apart") as bag:
        # Depth 25 ms after its colour frame, 8.3 ms before the next one.
        write_camera(bag, realsense_truth(3), "/camera/camera/aligned_depth_to_color/image_raw", depth_delay_ns=25_000_000)
    with Recording(tmp_path / "apart", sync_tolerance_ns=5_000_000) as rec:
        with pytest.raises(BadInputError, match=r"none of the 3 frames .* 5 ms \(the smallest skew found: camera/camera depth -8.3 ms"):
            list(rec.frames())


def test_tolerance_ns_still_works_as_a_deprecated_name(tmp_path):
    with Ros2Bag(tmp_path / "bag") as bag:
        write_camera(bag, realsense_truth(3), "/camera/camera/aligned_depth_to_color/image_raw", depth_delay_ns=2_000_000)
    with pytest.warns(DeprecationWarning, match="sync_tolerance_ns"):
        rec = Recording(tmp_path / "bag", tolerance_ns=1_000_000)
    with rec:
        assert rec.sync_tolerance_ns == rec.tolerance_ns == 1_000_000
        with pytest.raises(BadInputError, match="none of the 3 frames"):
            list(rec.frames())  # 2 ms apart, 1 ms allowed
        with pytest.warns(DeprecationWarning):
            assert len(list(rec.frames(tolerance_ns=3_000_000))) == 3


def test_a_slower_camera_is_the_default_reference(tmp_path):
    """A 15 Hz camera beside a 30 Hz one: every 15 Hz frame is paired, none wasted."""
    fast, slow = realsense_truth(8), realsense_truth(8)[::2]
    with Ros2Bag(tmp_path / "two") as bag:
        store = bag.store
        for ns, truth in (("/fast", fast), ("/slow", slow)):
            for stamp, rgb, depth in truth:
                bag.write(f"{ns}/color/camera_info", "sensor_msgs/msg/CameraInfo", camera_info(store, stamp, OPTICAL, K), stamp)
                bag.write(f"{ns}/color/image_raw", "sensor_msgs/msg/Image", image(store, stamp, OPTICAL, rgb, "rgb8"), stamp)
                bag.write(f"{ns}/aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image", image(store, stamp, OPTICAL, depth, "16UC1"), stamp)
    with Recording(tmp_path / "two") as rec:
        assert rec.camera_names == ("fast", "slow") and rec.default_reference() == "slow"
        frames = list(rec.frames())
        assert len(frames) == 4 and rec.unmatched_frames == 0
        assert [f.stamp_ns for f in frames] == [t[0] for t in slow]
        assert len(list(rec.frames(reference="fast"))) == 4 and rec.unmatched_frames == 4


def edited_metadata(tmp_path, truth, edit):
    split_bag(tmp_path / "whole", tmp_path / "rig", cut_ns=truth[3][0])
    meta_path = tmp_path / "rig" / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    edit(meta["rosbag2_bagfile_information"])
    meta_path.write_text(yaml.safe_dump(meta))
    return tmp_path / "rig"


def test_metadata_listing_a_topic_no_file_holds_reads_with_a_note(split):
    truth, tmp_path = split
    imu = {"name": "/camera/camera/imu", "type": "sensor_msgs/msg/Imu", "serialization_format": "cdr", "offered_qos_profiles": ""}
    bag = edited_metadata(tmp_path, truth, lambda i: i["topics_with_message_count"].append({"topic_metadata": imu, "message_count": 0}))
    assert_reads_exactly(bag, truth, "camera/camera")
    with Recording(bag) as rec:
        assert rec.source.notes == ["metadata.yaml lists /camera/camera/imu (sensor_msgs/msg/Imu) with no messages; no file holds it"]


def test_metadata_giving_a_topic_another_type_is_refused(split, capsys):
    truth, tmp_path = split

    def retype(info):
        for entry in info["topics_with_message_count"]:
            if entry["topic_metadata"]["name"] == "/joint_states":
                entry["topic_metadata"]["type"] = "sensor_msgs/msg/Imu"

    bag = edited_metadata(tmp_path, truth, retype)
    assert main(["record", "info", str(bag)]) == 2
    assert "metadata.yaml says /joint_states is sensor_msgs/msg/Imu, the files say sensor_msgs/msg/JointState" in one_error_line(capsys)


def test_metadata_counting_other_messages_in_all_is_refused(split, capsys):
    truth, tmp_path = split
    bag = edited_metadata(tmp_path, truth, lambda i: i.update(message_count=i["message_count"] + 3))
    assert main(["record", "info", str(bag)]) == 2
    assert "metadata.yaml says 34 messages in all, the files hold 31" in one_error_line(capsys)


def test_split_files_listed_out_of_time_order_read_by_log_time(split):
    truth, tmp_path = split

    def reverse(info):
        info["relative_file_paths"] = info["relative_file_paths"][::-1]

    bag = edited_metadata(tmp_path, truth, reverse)
    assert_reads_exactly(bag, truth, "camera/camera")
    with Recording(bag) as rec:
        assert rec.source.notes == ["the split files are listed in metadata.yaml out of time order; read by log time"]


def test_split_files_numbered_out_of_time_order_read_by_log_time(split):
    truth, tmp_path = split
    first, second = split_bag(tmp_path / "whole", tmp_path / "crashed", cut_ns=truth[3][0], keep_metadata=False)
    swap = first.with_name("swap.mcap")
    first.rename(swap), second.rename(first), swap.rename(second)  # crashed_0 now holds the later half
    assert_reads_exactly(tmp_path / "crashed", truth, "camera/camera")
    with Recording(tmp_path / "crashed") as rec:
        assert "the split files are numbered out of time order; read by log time" in rec.source.notes
