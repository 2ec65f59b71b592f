"""`hrcdata record info`: what it reports, checked against what was recorded; `--json`
round-trips; it reads (and so checks) every stream it reports on."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap_ros2.writer import Writer as Ros2Writer

from hrcdata.cli import main
from hrcdata.recording import msgdefs, write_episode
from hrcdata.recording.info import RecordingInfo, summarise
from test_recording_support import CAMERAS, PERIOD_NS, STATIC_TRANSFORMS, camera_info_msg, image_msg, intrinsics, synthetic_ticks

TICKS = 6


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("info") / "episode.mcap"
    # raw transport: what is counted below is sensor_msgs/Image's topics
    write_episode(path, synthetic_ticks(TICKS), static_transforms=STATIC_TRANSFORMS, compression="zstd", image_transport="raw")
    return path


def test_json_round_trips_and_says_what_was_recorded(recorded, capsys):
    assert main(["record", "info", "--json", str(recorded)]) == 0
    out = capsys.readouterr().out
    info = RecordingInfo.from_json(out)
    assert info == summarise(recorded)
    assert json.loads(info.to_json()) == json.loads(out)
    # Against what the writer was given (synthetic_ticks: 10 Hz, 16x12, three cameras).
    assert info.container == "mcap" and info.files == (str(recorded),) and info.size_bytes == recorded.stat().st_size
    assert info.compression == "zstd chunks"
    assert (info.start_ns, info.end_ns) == (0, (TICKS - 1) * PERIOD_NS)
    assert json.loads(out)["duration_s"] == pytest.approx((TICKS - 1) * PERIOD_NS / 1e9)
    counts = {t.topic: t.count for t in info.topics}
    for cam in CAMERAS:
        for suffix in ("color/image_raw", "depth/image_raw", "color/camera_info"):
            assert counts[f"/{cam}/{suffix}"] == TICKS
    assert counts["/tf_static"] == 1 and info.message_count == sum(counts.values()) == 9 * TICKS + 3 * TICKS + 2 * TICKS + 1
    assert {t.topic: t.type for t in info.topics}["/joint_states"] == msgdefs.JOINT_STATE
    assert [c.name for c in info.cameras] == sorted(CAMERAS)
    for camera in info.cameras:
        assert (camera.width, camera.height) == (16, 12) and camera.rate_hz == pytest.approx(10.0)
        assert not camera.registered_on_read and camera.depth_skew_ms == {"median_ms": 0.0, "max_ms": 0.0}
    assert info.synchronised_frames == TICKS and info.unmatched_frames == 0 and info.sync_tolerance_ms == 50.0
    assert info.groundtruth == {"agents": TICKS, "cameras": TICKS, "objects": TICKS}
    assert (info.tf_messages, info.tf_static_transforms, info.joint_states) == (TICKS, 2, TICKS)


def test_human_output(recorded, capsys):
    assert main(["record", "info", str(recorded)]) == 0
    out = capsys.readouterr().out
    assert f"{TICKS} synchronised frames (0 unmatched)" in out
    assert "Duration:          0.500 s" in out and "Compression:       zstd chunks" in out
    assert "cam_robot: 16x12 at 10.00 Hz, depth registered to colour by the recorder" in out
    assert "Ground truth:      agents (6), cameras (6), objects (6)" in out


def test_a_folder_of_recordings_is_each_recording(recorded, capsys):
    assert main(["record", "info", "--json", str(recorded.parent)]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert json.loads(line)["path"] == str(recorded)


def test_sync_tolerance_option(recorded, capsys):
    assert main(["record", "info", "--json", "--sync-tolerance-ms", "0", str(recorded)]) == 0
    assert json.loads(capsys.readouterr().out)["sync_tolerance_ms"] == 0.0
    assert main(["record", "info", "--sync-tolerance-ms", "-1", str(recorded)]) == 2
    assert "--sync-tolerance-ms must be >= 0" in capsys.readouterr().err


def test_pairing_skew_is_reported(tmp_path, capsys):
    """Colour and depth 20 ms apart at 30 Hz: the best match pairs each colour frame
    with the depth frame 13.3 ms before it, and says so."""
    k = intrinsics(4, 3)
    path = tmp_path / "skewed.mcap"
    from test_recording_support import ForeignWriter

    with ForeignWriter(path) as w:
        for i in range(6):
            stamp = 10**9 + i * 33_333_333
            depth_stamp = stamp + 20_000_000
            w.write("/cam/color/camera_info", w.info, camera_info_msg(stamp, "f", k), stamp)
            w.write("/cam/color/image_raw", w.image, image_msg(stamp, "f", 3, 4, "rgb8", bytes(36), 12), stamp)
            w.write("/cam/depth/image_raw", w.image, image_msg(depth_stamp, "f", 3, 4, "16UC1", bytes(24), 8), depth_stamp)
    assert main(["record", "info", "--json", str(path)]) == 0
    info = RecordingInfo.from_json(capsys.readouterr().out)
    (camera,) = info.cameras
    assert camera.depth_skew_ms["median_ms"] == pytest.approx(13.333334, abs=1e-3)
    assert info.synchronised_frames == 5 and info.unmatched_frames == 1  # the first colour frame has no depth before it


def write_with_bad_stream(path, topic: str, type_name: str, message: dict):
    """A valid one-camera recording plus one message that decodes but is no valid value."""
    k = intrinsics(4, 3)
    with open(path, "wb") as f:
        w = Ros2Writer(f)
        schemas = {t: w.register_msgdef(t, msgdefs.schema_text(t)) for t in (msgdefs.IMAGE, msgdefs.CAMERA_INFO, type_name)}
        w.write_message("/cam/color/camera_info", schemas[msgdefs.CAMERA_INFO], camera_info_msg(5, "f", k), log_time=5, publish_time=5)
        w.write_message("/cam/color/image_raw", schemas[msgdefs.IMAGE], image_msg(5, "f", 3, 4, "rgb8", bytes(36), 12), log_time=5, publish_time=5)
        w.write_message("/cam/depth/image_raw", schemas[msgdefs.IMAGE], image_msg(5, "f", 3, 4, "16UC1", bytes(24), 8), log_time=5, publish_time=5)
        w.write_message(topic, schemas[type_name], message, log_time=6, publish_time=6)
        w.finish()


HEADER = {"stamp": {"sec": 0, "nanosec": 6}, "frame_id": "base"}
ZERO_ROTATION = {"translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 0.0}}


@pytest.mark.parametrize(
    "topic, type_name, message, fragment",
    [
        ("/joint_states", msgdefs.JOINT_STATE, {"header": HEADER, "name": ["a", "b"], "position": [1.0], "velocity": [], "effort": []},
         "joint positions and names differ in length"),
        ("/tf", msgdefs.TF_MESSAGE, {"transforms": [{"header": HEADER, "child_frame_id": "tool0", "transform": ZERO_ROTATION}]},
         "is no rigid pose"),
        ("/groundtruth/agents", msgdefs.STRING, {"data": "{not json"}, "is not JSON"),
        ("/tf_static", msgdefs.STRING, {"data": "x"}, "/tf_static is std_msgs/msg/String, expected tf2_msgs/msg/TFMessage"),
    ],
)
def test_info_reads_every_stream_it_reports_on(tmp_path, capsys, topic, type_name, message, fragment):
    path = tmp_path / "bad_stream.mcap"
    write_with_bad_stream(path, topic, type_name, message)
    assert main(["record", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hrcdata: error: ") and fragment in err and str(path) in err, err


def test_info_json_on_a_bad_file_prints_no_json(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + np.zeros(64, np.uint8).tobytes())
    assert main(["record", "info", "--json", str(bad)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("hrcdata: error:") == 1
