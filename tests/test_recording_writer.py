"""The writer's files open in independent readers with exactly the data given.

These hold raw transport (sensor_msgs/Image) to the pixel; compressed transport, the
default, is tested in test_recording_write_compressed.py.
"""

from __future__ import annotations

import json
import os
import stat
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
with warnings.catch_warnings():  # mcap_ros2.reader warns about itself on import (a docstring mix-up)
    warnings.simplefilter("ignore", DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from hrcdata.geometry import matrix_to_quat, pose_from_transform
from hrcdata.recording import msgdefs
from hrcdata.recording.writer import EpisodeWriter, groundtruth_json, write_episode
from test_recording_support import CAMERAS, STATIC_TRANSFORMS, synthetic_ticks

N_TICKS = 4


@pytest.fixture(scope="module")
def ticks():
    return synthetic_ticks(N_TICKS)


@pytest.fixture(scope="module", params=["lz4", "zstd"])
def recording(request, tmp_path_factory, ticks) -> Path:
    path = tmp_path_factory.mktemp("rec") / f"episode_{request.param}.mcap"
    write_episode(path, ticks, static_transforms=STATIC_TRANSFORMS, compression=request.param, image_transport="raw")
    return path


def expected_topics() -> set[str]:
    per_camera = {f"/{c}/{t}" for c in CAMERAS for t in ("color/image_raw", "depth/image_raw", "color/camera_info")}
    return per_camera | {"/tf_static", "/tf", "/joint_states", "/groundtruth/cameras", "/groundtruth/objects", "/groundtruth/agents"}


def test_every_header_stamp_is_the_log_time_from_the_episodes_start(tmp_path, ticks):
    """Header stamps, log times and publish times are the sim clock shifted to
    `start_ns`, on every topic (/joint_states once kept the unshifted sim clock)."""
    start_ns = 1_767_225_600 * 10**9
    path = tmp_path / "late.mcap"
    write_episode(path, ticks, static_transforms=STATIC_TRANSFORMS, start_ns=start_ns)
    topics = set()
    with AnyReader([path]) as reader:
        for conn, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            headers = [t.header for t in msg.transforms] if hasattr(msg, "transforms") else \
                [msg.header] if hasattr(msg, "header") else []
            for h in headers:
                assert h.stamp.sec * 10**9 + h.stamp.nanosec == log_time, conn.topic
            assert log_time - start_ns in {t.stamp_ns for t in ticks}, conn.topic
            topics.update([conn.topic] if headers else [])
    assert {"/joint_states", "/tf", "/tf_static"} <= topics


@pytest.mark.parametrize("type_name", msgdefs.RECORDED_TYPES)
def test_schemas_and_type_hashes_match_rosbags(type_name):
    store = get_typestore(Stores.ROS2_JAZZY)
    text, _ = store.generate_msgdef(type_name, ros_version=2)
    assert msgdefs.schema_text(type_name) == text
    assert msgdefs.TYPE_HASHES[type_name] == store.hash_rihs01(type_name)


def test_rosbags_reads_every_topic_with_the_given_data(recording, ticks):
    seen: dict[str, int] = {}
    # The stock Humble definitions (not the file's schemas) must decode the same bytes.
    stock = get_typestore(Stores.ROS2_HUMBLE)
    with AnyReader([recording]) as reader:
        assert {c.topic for c in reader.connections} == expected_topics()
        for conn, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            stock_msg = stock.deserialize_cdr(raw, conn.msgtype)
            if conn.msgtype == "sensor_msgs/msg/Image":
                assert bytes(stock_msg.data) == bytes(msg.data)
            seen[conn.topic] = seen.get(conn.topic, 0) + 1
            if conn.topic == "/tf_static":
                assert log_time == ticks[0].stamp_ns
                assert [t.child_frame_id for t in msg.transforms] == [t.child for t in STATIC_TRANSFORMS]
                continue
            tick = next(t for t in ticks if t.stamp_ns == log_time)
            if conn.msgtype == "sensor_msgs/msg/Image":
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == log_time
                cam = conn.topic.split("/")[1]
                assert msg.header.frame_id == f"{cam}_color_optical_frame"
                if "color" in conn.topic:
                    assert msg.encoding == "rgb8" and msg.step == 3 * msg.width
                    np.testing.assert_array_equal(msg.data.reshape(msg.height, msg.width, 3), tick.cameras[cam].color)
                else:
                    assert msg.encoding == "16UC1" and msg.is_bigendian == 0
                    np.testing.assert_array_equal(msg.data.view("<u2").reshape(msg.height, msg.width), tick.cameras[cam].depth_mm)
            elif conn.msgtype == "sensor_msgs/msg/CameraInfo":
                k = tick.cameras[conn.topic.split("/")[1]].intrinsics
                np.testing.assert_allclose(msg.k.reshape(3, 3), k.K)
                np.testing.assert_allclose(msg.p.reshape(3, 4), k.P)
                assert msg.distortion_model == "plumb_bob" and list(msg.d) == list(k.distortion)
                assert (msg.width, msg.height) == (k.width, k.height)
            elif conn.topic == "/joint_states":
                assert list(msg.name) == list(tick.joint_names)
                np.testing.assert_allclose(msg.position, tick.joint_positions)
            elif conn.topic == "/tf":
                position, quaternion = pose_from_transform(tick.tf[0].matrix)
                tr = msg.transforms[0].transform.translation
                np.testing.assert_allclose([tr.x, tr.y, tr.z], position)
            else:
                key = conn.topic.rsplit("/", 1)[1]
                assert json.loads(msg.data) == json.loads(groundtruth_json(tick.groundtruth[key]))
    assert seen.pop("/tf_static") == 1
    assert set(seen.values()) == {N_TICKS}


def test_mcap_ros2_reads_every_topic(recording, ticks):
    counts: dict[str, int] = {}
    for m in read_ros2_messages(str(recording)):
        counts[m.channel.topic] = counts.get(m.channel.topic, 0) + 1
        assert m.log_time_ns == m.publish_time_ns
        if m.channel.topic == "/cam_human/color/image_raw":
            tick = next(t for t in ticks if t.stamp_ns == m.log_time_ns)
            np.testing.assert_array_equal(
                np.frombuffer(m.ros_msg.data, np.uint8).reshape(tick.cameras["cam_human"].color.shape), tick.cameras["cam_human"].color
            )
    assert set(counts) == expected_topics()
    assert counts["/tf_static"] == 1 and counts["/cam_human/depth/image_raw"] == N_TICKS


def test_tf_static_is_latched_like_ros2_bag(recording):
    with AnyReader([recording]) as reader:
        durability = {c.topic: {q.durability.name for q in c.ext.offered_qos_profiles} for c in reader.connections}
    assert durability.pop("/tf_static") == {"TRANSIENT_LOCAL"}
    assert all(d == {"VOLATILE"} for d in durability.values())
    with open(recording, "rb") as f:
        channels = make_reader(f).get_summary().channels.values()
        assert all(ch.metadata["topic_type_hash"].startswith("RIHS01_") for ch in channels)


@pytest.mark.parametrize("image_transport", ["compressed", "raw"])
def test_same_ticks_give_byte_identical_files(tmp_path, ticks, image_transport):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_episode(a, ticks, static_transforms=STATIC_TRANSFORMS, image_transport=image_transport)
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(a.stat().st_mode) == 0o666 & ~umask  # like any open()ed file, not mkstemp's 0600
    write_episode(b, synthetic_ticks(N_TICKS), static_transforms=STATIC_TRANSFORMS, image_transport=image_transport)
    assert a.read_bytes() == b.read_bytes()
    c = tmp_path / "c.mcap"
    write_episode(c, synthetic_ticks(N_TICKS, seed=1), static_transforms=STATIC_TRANSFORMS, image_transport=image_transport)
    assert c.read_bytes() != a.read_bytes()


def test_a_crash_while_writing_leaves_no_file(tmp_path, ticks):
    path = tmp_path / "episode.mcap"

    def crashing():
        yield from ticks[:2]
        raise RuntimeError("simulator died")

    with pytest.raises(RuntimeError):
        write_episode(path, crashing(), static_transforms=STATIC_TRANSFORMS)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("stage", ["open", "finish"])
def test_an_interrupt_while_opening_or_finishing_leaves_no_file(tmp_path, ticks, monkeypatch, stage):
    from hrcdata.recording import writer as writer_module

    def interrupted(*args, **kwargs):
        raise SystemExit(143)  # what SIGTERM raises under `hrcdata record`

    monkeypatch.setattr(writer_module._ChannelWriter, "add_metadata" if stage == "open" else "finish", interrupted, raising=False)
    with pytest.raises(SystemExit):
        write_episode(tmp_path / "episode.mcap", ticks[:2], static_transforms=STATIC_TRANSFORMS)
    assert list(tmp_path.iterdir()) == []


def test_writer_rejects_stamps_that_do_not_increase(tmp_path, ticks):
    with pytest.raises(ValueError, match="increase"):
        with EpisodeWriter(tmp_path / "e.mcap") as writer:
            writer.write_tick(ticks[1])
            writer.write_tick(ticks[0])
    assert list(tmp_path.iterdir()) == []


def test_quaternion_of_rotation_matrices_matches_scipy_up_to_sign():
    rotations = Rotation.random(500, random_state=0)
    # and the awkward ones: identity, half turns about each axis and a diagonal
    special = Rotation.from_rotvec(np.pi * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, 0.8, 0]]))
    for rotation in [*rotations, *special]:
        q = np.array(matrix_to_quat(rotation.as_matrix()))
        want = rotation.as_quat()
        assert q[3] >= 0 and np.isclose(np.linalg.norm(q), 1.0)
        assert np.allclose(q, want, atol=1e-9) or np.allclose(q, -want, atol=1e-9)
