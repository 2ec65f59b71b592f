"""The reader: round trip of our files, foreign layouts and encodings, sync, streams."""

from __future__ import annotations

import json
import tracemalloc

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hrcdata.geometry import depth_mm_u16_to_m
from hrcdata.recording import CameraTopics, Recording, iter_synced_frames, write_episode
from hrcdata.recording.writer import groundtruth_json
from test_recording_support import (
    CAMERAS,
    PERIOD_NS,
    STATIC_TRANSFORMS,
    ForeignWriter,
    camera_info_msg,
    image_msg,
    intrinsics,
    padded_rows,
    synthetic_ticks,
)


@pytest.fixture(scope="module")
def ticks():
    return synthetic_ticks(5)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, ticks):
    path = tmp_path_factory.mktemp("rec") / "episode.mcap"
    # raw transport: the pixels come back exactly (compressed: test_recording_write_compressed.py)
    write_episode(path, ticks, static_transforms=STATIC_TRANSFORMS, image_transport="raw")
    return path


def test_round_trip_gives_back_what_was_recorded(recorded, ticks):
    with Recording(recorded) as rec:
        assert set(rec.camera_names) == set(CAMERAS)
        assert rec.frame_period_ns == PERIOD_NS and rec.sync_tolerance_ns == PERIOD_NS // 2
        frames = list(rec.frames())
        assert rec.unmatched_frames == 0
    assert [f.stamp_ns for f in frames] == [t.stamp_ns for t in ticks]
    for synced, tick in zip(frames, ticks):
        for name in CAMERAS:
            frame, given = synced[name], tick.cameras[name]
            np.testing.assert_array_equal(frame.color, given.color)
            assert frame.depth_m.dtype == np.float32
            np.testing.assert_array_equal(np.isnan(frame.depth_m), given.depth_mm == 0)
            np.testing.assert_array_equal(frame.depth_m, depth_mm_u16_to_m(given.depth_mm))
            assert frame.intrinsics == given.intrinsics
            assert frame.frame_id == f"{name}_color_optical_frame" and frame.stamp_ns == tick.stamp_ns


def test_robot_and_groundtruth_streams(recorded, ticks):
    with Recording(recorded) as rec:
        static = rec.static_transforms()
        assert [(t.parent, t.child) for t in static] == [(t.parent, t.child) for t in STATIC_TRANSFORMS]
        for got, want in zip(static, STATIC_TRANSFORMS):
            np.testing.assert_allclose(got.matrix, want.matrix, atol=1e-12)
        tf = list(rec.transforms())
        assert [m.stamp_ns for m in tf] == [t.stamp_ns for t in ticks]
        np.testing.assert_allclose(tf[3].transforms[0].matrix, ticks[3].tf[0].matrix, atol=1e-12)
        joints = list(rec.joint_states())
        assert joints[2].names == ticks[2].joint_names and joints[2].positions == pytest.approx(ticks[2].joint_positions)
        assert rec.groundtruth_keys() == ("agents", "cameras", "objects")
        objects = [g for g in rec.groundtruth(["objects"])]
        assert [g.data for g in objects] == [eval_json(t.groundtruth["objects"]) for t in ticks]


def eval_json(value):
    return json.loads(groundtruth_json(value))


# ----------------------------------------------------------------------------- foreign files
COLOR_CASES = {
    "rgb8": lambda rgb: rgb,
    "bgr8": lambda rgb: rgb[:, :, ::-1],
    "rgba8": lambda rgb: np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]),
    "bgra8": lambda rgb: np.dstack([rgb[:, :, ::-1], np.full(rgb.shape[:2], 7, np.uint8)]),
}
DEPTH_CASES = {  # name -> (encoding, dtype with byte order, big endian flag, metres -> stored value)
    "16UC1": ("16UC1", "<u2", 0, lambda m: np.rint(m * 1000)),
    "16UC1-be": ("16UC1", ">u2", 1, lambda m: np.rint(m * 1000)),
    "32FC1": ("32FC1", "<f4", 0, lambda m: m),
    "32FC1-be": ("32FC1", ">f4", 1, lambda m: m),
}


def write_realsense_file(path, color_encoding: str, depth_case: str, pad: int, frames: int = 3, seed: int = 0):
    """A RealSense-driver-style file: BGR/aligned depth/etc., rows padded by `pad` bytes."""
    rng = np.random.default_rng(seed)
    k = intrinsics(10, 6)
    truth = []
    encoding, dtype, bigendian, encode = DEPTH_CASES[depth_case]
    with ForeignWriter(path) as w:
        for i in range(frames):
            stamp = 1_700_000_000 * 10**9 + i * 33_333_333  # wall-clock stamps, 30 Hz
            rgb = rng.integers(0, 256, (k.height, k.width, 3), dtype=np.uint8)
            depth_m = rng.uniform(0.3, 3.0, (k.height, k.width))
            depth_m[0, :3] = 0.0  # no depth
            stored = encode(depth_m)
            depth_m = stored.astype(np.float64) / 1000 if encoding == "16UC1" else depth_m
            color_pixels = COLOR_CASES[color_encoding](rgb)
            color_data, color_step = padded_rows(color_pixels, pad, "u1")
            depth_data, depth_step = padded_rows(stored, pad, dtype)
            frame = "camera_color_optical_frame"
            w.write("/camera/color/camera_info", w.info, camera_info_msg(stamp, frame, k), stamp + 1000)
            w.write("/camera/color/image_raw", w.image, image_msg(stamp, frame, k.height, k.width, color_encoding, color_data, color_step), stamp + 2000)
            w.write("/camera/aligned_depth_to_color/image_raw", w.image,
                    image_msg(stamp, frame, k.height, k.width, encoding, depth_data, depth_step, bigendian), stamp + 3000)
            truth.append((stamp, rgb, np.where(depth_m > 0, depth_m, np.nan).astype(np.float32)))
    return truth


@pytest.mark.parametrize("color_encoding", list(COLOR_CASES))
@pytest.mark.parametrize("depth_case", list(DEPTH_CASES))
def test_realsense_layout_encodings_and_row_padding(tmp_path, color_encoding, depth_case):
    path = tmp_path / "realsense.mcap"
    truth = write_realsense_file(path, color_encoding, depth_case, pad=6 if depth_case.endswith("-be") else 0)
    frames = list(iter_synced_frames(path))
    assert len(frames) == len(truth)
    for synced, (stamp, rgb, depth_m) in zip(frames, truth):
        frame = synced["camera"]
        assert synced.stamp_ns == stamp
        np.testing.assert_array_equal(frame.color, rgb)
        np.testing.assert_allclose(frame.depth_m, depth_m, rtol=1e-6, equal_nan=True)


def test_mono8_colour_becomes_grey_rgb(tmp_path):
    k = intrinsics(4, 3)
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    depth = np.full((3, 4), 1000, np.uint16)
    with ForeignWriter(tmp_path / "mono.mcap") as w:
        w.write("/cam/color/camera_info", w.info, camera_info_msg(5, "f", k), 5)
        w.write("/cam/color/image_raw", w.image, image_msg(5, "f", 3, 4, "mono8", grey.tobytes(), 4), 5)
        w.write("/cam/depth/image_raw", w.image, image_msg(5, "f", 3, 4, "16UC1", depth.tobytes(), 8), 5)
    (synced,) = iter_synced_frames(tmp_path / "mono.mcap")
    np.testing.assert_array_equal(synced["cam"].color, np.dstack([grey] * 3))
    np.testing.assert_array_equal(synced["cam"].depth_m, np.ones((3, 4), np.float32))


def test_explicit_topic_names(tmp_path):
    k = intrinsics(4, 3)
    rgb = np.full((3, 4, 3), 9, np.uint8)
    depth = np.full((3, 4), 2.5, np.float32)
    with ForeignWriter(tmp_path / "custom.mcap") as w:
        for i in range(2):
            w.write("/left/info", w.info, camera_info_msg(i, "left", k), i)
            w.write("/left/rgb", w.image, image_msg(i, "left", 3, 4, "rgb8", rgb.tobytes(), 12), i)
            w.write("/left/range", w.image, image_msg(i, "left", 3, 4, "32FC1", depth.tobytes(), 16), i)
    topics = [CameraTopics("left", color="/left/rgb", depth="/left/range", camera_info="/left/info")]
    frames = list(iter_synced_frames(tmp_path / "custom.mcap", cameras=topics, sync_tolerance_ns=0))
    assert [f.stamp_ns for f in frames] == [0, 1]
    np.testing.assert_array_equal(frames[1]["left"].depth_m, depth)
    with Recording(tmp_path / "custom.mcap", cameras=topics) as rec:  # a camera-only file: empty robot streams
        assert rec.static_transforms() == () and list(rec.transforms()) == [] and list(rec.joint_states()) == []
        assert rec.groundtruth_keys() == () and list(rec.groundtruth()) == []


def test_azure_kinect_layout_at_the_root(tmp_path):
    k, k_depth = intrinsics(4, 3), intrinsics(6, 5)
    rgb = np.full((3, 4, 3), 40, np.uint8)
    registered = np.full((3, 4), 1500, np.uint16)
    with ForeignWriter(tmp_path / "k4a.mcap") as w:
        w.write("/rgb/camera_info", w.info, camera_info_msg(5, "rgb_camera_link", k), 5)
        w.write("/rgb/image_raw", w.image, image_msg(5, "rgb_camera_link", 3, 4, "bgra8", np.dstack([rgb, rgb[:, :, :1]]).tobytes(), 16), 5)
        w.write("/depth_to_rgb/image_raw", w.image, image_msg(5, "rgb_camera_link", 3, 4, "16UC1", registered.tobytes(), 8), 5)
        # The driver's depth in the depth camera's own frame and size: not registered, not used.
        w.write("/depth/camera_info", w.info, camera_info_msg(5, "depth_camera_link", k_depth), 5)
        w.write("/depth/image_raw", w.image, image_msg(5, "depth_camera_link", 5, 6, "16UC1", bytes(60), 12), 5)
    with Recording(tmp_path / "k4a.mcap") as rec:
        assert rec.cameras == (CameraTopics("camera", "/rgb/image_raw", "/depth_to_rgb/image_raw", "/rgb/camera_info"),)
        (synced,) = rec.frames()
    np.testing.assert_array_equal(synced["camera"].color, rgb)
    np.testing.assert_array_equal(synced["camera"].depth_m, np.full((3, 4), 1.5, np.float32))


def test_intrinsics_fall_back_to_p_when_k_is_all_zeros(tmp_path):
    k = intrinsics(4, 3)
    info = camera_info_msg(5, "f", k)
    info["k"] = [0.0] * 9
    with ForeignWriter(tmp_path / "p_only.mcap") as w:
        w.write("/cam/color/camera_info", w.info, info, 5)
        w.write("/cam/color/image_raw", w.image, image_msg(5, "f", 3, 4, "rgb8", bytes(36), 12), 5)
        w.write("/cam/depth/image_raw", w.image, image_msg(5, "f", 3, 4, "16UC1", bytes(24), 8), 5)
    with Recording(tmp_path / "p_only.mcap") as rec:
        got = rec.intrinsics["cam"]
    assert (got.fx, got.fy, got.cx, got.cy) == (k.fx, k.fy, k.cx, k.cy)


def test_groundtruth_json_has_no_nan(tmp_path):
    value = {"a": float("nan"), "b": np.array([1.0, np.inf]), "c": np.float32("-inf"), "d": [{"e": (2, float("nan"))}], "f": np.int64(3)}
    assert groundtruth_json(value) == '{"a":null,"b":[1.0,null],"c":null,"d":[{"e":[2,null]}],"f":3}'
    (tick,) = synthetic_ticks(1)
    tick.groundtruth["agents"]["robot"]["confidence"] = float("nan")
    write_episode(tmp_path / "nan.mcap", [tick])

    def strict(token):
        raise ValueError(f"non-standard JSON token {token}")

    with open(tmp_path / "nan.mcap", "rb") as f:
        (raw,) = [m.decoded_message.data for m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(["/groundtruth/agents"])]
    assert json.loads(raw, parse_constant=strict)["robot"]["confidence"] is None


# ----------------------------------------------------------------------------- sync
def test_sync_pairs_jittered_cameras_and_skips_incomplete_sets(tmp_path):
    """Camera b's stamps jitter by up to ±30 ms at 10 Hz and it drops frame 4; a's depth
    lags its colour by 4 ms; messages arrive with random latency (out of stamp order
    across cameras). Each reference frame must pair with b's frame of the same index."""
    rng = np.random.default_rng(3)
    k = intrinsics(4, 3)
    messages = []
    b_stamps = []
    for i in range(10):
        base = 10**9 + i * PERIOD_NS
        for cam, stamp in (("a", base), ("b", base + int(rng.integers(-30, 31)) * 1_000_000)):
            if cam == "b" and i == 4:
                continue
            if cam == "b":
                b_stamps.append(stamp)
            rgb = np.full((3, 4, 3), i, np.uint8)
            depth_stamp = stamp + (4_000_000 if cam == "a" else 0)
            depth = np.full((3, 4), 1000 + i, np.uint16)
            latency = int(rng.integers(0, 20_000_000))
            messages.append((stamp + latency, f"/{cam}/color/camera_info", "info", camera_info_msg(stamp, cam, k)))
            messages.append((stamp + latency, f"/{cam}/color/image_raw", "image", image_msg(stamp, cam, 3, 4, "rgb8", rgb.tobytes(), 12)))
            messages.append((depth_stamp + latency, f"/{cam}/depth/image_raw", "image", image_msg(depth_stamp, cam, 3, 4, "16UC1", depth.tobytes(), 8)))
    path = tmp_path / "jitter.mcap"
    with ForeignWriter(path) as w:
        for log_time, topic, kind, msg in sorted(messages, key=lambda m: m[0]):
            w.write(topic, w.info if kind == "info" else w.image, msg, log_time)
    with Recording(path) as rec:
        # The tolerance is half the period of the slowest stream: b's, whose jitter and
        # dropped frame make its median step over the first 8 frames longer than 100 ms.
        b_period = int(np.median(np.diff(b_stamps[:8])))
        assert b_period > PERIOD_NS
        assert rec.camera_names == ("a", "b") and rec.sync_tolerance_ns == b_period // 2
        frames = list(rec.frames())
        assert rec.unmatched_frames == 1
    indices = [int(f["a"].color[0, 0, 0]) for f in frames]
    assert indices == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    for f in frames:
        i = int(f["a"].color[0, 0, 0])
        assert int(f["b"].color[0, 0, 0]) == i
        assert f["a"].depth_m[0, 0] == pytest.approx((1000 + i) / 1000)
        assert abs(f["b"].stamp_ns - f.stamp_ns) <= 30_000_000
    with Recording(path, sync_tolerance_ns=10_000_000) as strict:
        tight = list(strict.frames())
        assert len(tight) + strict.unmatched_frames == 10 and strict.unmatched_frames > 1


def peak_memory_reading(path) -> tuple[int, int]:
    with Recording(path) as rec:
        tracemalloc.start()
        count = sum(1 for _ in rec.frames())
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return count, peak


def test_frames_stream_in_constant_memory(tmp_path):
    """Peak memory while reading does not grow with the file's length."""
    peaks = {}
    for n in (40, 160):
        path = tmp_path / f"long_{n}.mcap"
        write_episode(path, synthetic_ticks(n, width=160, height=120), static_transforms=STATIC_TRANSFORMS, compression="none")
        count, peaks[n] = peak_memory_reading(path)
        assert count == n
    # 160 ticks decode to 46 MB of pixels; reading holds about one 4 MiB chunk.
    assert peaks[160] < 1.25 * peaks[40] + 1_000_000, peaks
    assert peaks[160] < 20_000_000, peaks
