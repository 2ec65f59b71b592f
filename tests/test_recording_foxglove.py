"""MCAP files as Foxglove's own SDK (`foxglove-sdk`, an independent writer) records cameras.

Colour as `foxglove.CompressedImage` (JPEG, PNG, WebP) or `foxglove.CompressedVideo`
(H.264 encoded here with PyAV's libx264, one frame per message, no B-frames; H.265, AV1
and VP9 too), depth as `foxglove.RawImage` (16UC1 millimetres or 32FC1 metres), intrinsics
as `foxglove.CameraCalibration`, on topics named as a user might, paired by frame_id.
Discovery must find them without options and read every frame; depth is exact, PNG and
WebP (lossless) colour exact, JPEG and video colour within the codec's error (JPEG: mean
< 2, max < 24 grey levels; video at CRF 10 / high quality in 4:2:0: mean < 4, max < 40);
a video starting with delta frames is read from its first key frame, with a note; a
corrupt packet or an unpaired stream is one line naming the file, topic and stamp.
"""

from __future__ import annotations

import fractions
from types import SimpleNamespace

import av
import numpy as np
import pytest

foxglove = pytest.importorskip("foxglove")  # the dev extra's independent writer
from foxglove.channels import CameraCalibrationChannel, CompressedImageChannel, CompressedVideoChannel, RawImageChannel  # noqa: E402
from foxglove.messages import CameraCalibration, CompressedImage, CompressedVideo, RawImage, Timestamp  # noqa: E402

from hrcdata.errors import BadInputError  # noqa: E402
from hrcdata.frames import CameraTopics  # noqa: E402
from hrcdata.recording import Recording  # noqa: E402
from hrcdata.recording import foxglove as fox  # noqa: E402
from hrcdata.recording.info import summarise  # noqa: E402
from test_recording_compressed import PERIOD, T0, K, color_rgb, depth_mm  # noqa: E402

FRAMES = 4
FRAME_ID = "front_color_optical_frame"
# Topics as a Foxglove user might name them: nothing in them says colour or depth.
TOPICS = {"color": "/front/rgb", "depth": "/front/range", "calibration": "/front/intrinsics"}
VIDEO_ENCODERS = {  # format -> (PyAV encoder, its options): one frame per packet, key frames every `gop`
    "h264": ("libx264", {"tune": "zerolatency", "preset": "ultrafast", "crf": "10"}),
    "h265": ("libx265", {"preset": "ultrafast", "x265-params": "bframes=0:log-level=none:crf=10"}),
    "av1": ("libsvtav1", {"preset": "12", "svtav1-params": "pred-struct=1:crf=10"}),
    "vp9": ("libvpx-vp9", {"deadline": "realtime", "lag-in-frames": "0", "crf": "10", "b": "0"}),
}


def stamp(i: int) -> int:
    return T0 + i * PERIOD


def timestamp(ns: int) -> Timestamp:
    return Timestamp(ns // 10**9, ns % 10**9)


def encode_video(fmt: str, frames: list[np.ndarray], gop: int = 30) -> list[bytes]:
    name, options = VIDEO_ENCODERS[fmt]
    encoder = av.CodecContext.create(name, "w")
    encoder.width, encoder.height, encoder.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv420p"
    encoder.time_base, encoder.framerate = fractions.Fraction(1, 30), 30
    encoder.gop_size, encoder.max_b_frames = gop, 0
    encoder.options = dict(options, **({"x264-params": f"keyint={gop}:min-keyint={gop}:scenecut=0"} if fmt == "h264" else {}))
    packets = []
    for i, rgb in enumerate(frames):
        frame = av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format="yuv420p")
        frame.pts = i
        packets += [bytes(p) for p in encoder.encode(frame)]
    packets += [bytes(p) for p in encoder.encode(None)]
    assert len(packets) == len(frames)
    return packets


def encode_image(fmt: str, rgb: np.ndarray) -> bytes:
    import cv2

    params = {"jpeg": [cv2.IMWRITE_JPEG_QUALITY, 95], "png": [], "webp": [cv2.IMWRITE_WEBP_QUALITY, 101]}[fmt]  # 101: lossless
    ok, data = cv2.imencode({"jpeg": ".jpg"}.get(fmt, "." + fmt), np.ascontiguousarray(rgb[:, :, ::-1]), params)
    assert ok
    return data.tobytes()


def depth_image(i: int, encoding: str) -> tuple[bytes, int]:
    mm = depth_mm(i)
    if encoding == "16UC1":
        return mm.astype("<u2").tobytes(), K.width * 2
    metres = mm.astype(np.float32) / np.float32(1000.0)
    metres[mm == 0] = np.nan  # as a driver writes no depth in 32FC1
    return metres.astype("<f4").tobytes(), K.width * 4


def expected_depth_m(i: int) -> np.ndarray:
    mm = depth_mm(i)
    expected = mm.astype(np.float32) / np.float32(1000.0)
    expected[mm == 0] = np.nan
    return expected


def calibration(ns: int, frame_id: str) -> CameraCalibration:
    return CameraCalibration(
        timestamp=timestamp(ns), frame_id=frame_id, width=K.width, height=K.height, distortion_model="plumb_bob",
        D=[0.0] * 5, K=[K.fx, 0.0, K.cx, 0.0, K.fy, K.cy, 0.0, 0.0, 1.0], R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        P=[K.fx, 0.0, K.cx, 0.0, 0.0, K.fy, K.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


def write_foxglove(path, color: str = "jpeg", depth: str = "16UC1", *, frames: int = FRAMES, start: int = 0, gop: int = 30,
                   corrupt: int | None = None, with_depth: bool = True, with_calibration: bool = True,
                   cameras=(("front", FRAME_ID),)):
    """A Foxglove MCAP file: per camera (prefix, frame_id), `color` (jpeg, png, webp or a
    video format) on `/<prefix>/rgb`, `depth` RawImage on `/<prefix>/range`, calibration on
    `/<prefix>/intrinsics`, frames `start`..`start + frames - 1` of the test scene (a
    video's packets encoded from frame 0, so `start` > 0 begins without a key frame);
    `corrupt` truncates that frame's colour payload."""
    context = foxglove.Context()
    with foxglove.open_mcap(path, context=context):
        for prefix, frame_id in cameras:
            topic = {role: name.replace("/front/", f"/{prefix}/") for role, name in TOPICS.items()}
            video = color in VIDEO_ENCODERS
            color_channel = (CompressedVideoChannel if video else CompressedImageChannel)(topic["color"], context=context)
            depth_channel = RawImageChannel(topic["depth"], context=context)
            info_channel = CameraCalibrationChannel(topic["calibration"], context=context)
            packets = encode_video(color, [color_rgb(i) for i in range(start + frames)], gop) if video else None
            for i in range(start, start + frames):
                t = stamp(i)
                if with_calibration:
                    info_channel.log(calibration(t, frame_id), log_time=t)
                data = packets[i] if video else encode_image(color, color_rgb(i))
                if i == corrupt:
                    data = data[: len(data) * 2 // 3]
                kind = CompressedVideo if video else CompressedImage
                color_channel.log(kind(timestamp=timestamp(t), frame_id=frame_id, data=data, format=color), log_time=t)
                if with_depth:
                    pixels, step = depth_image(i, depth)
                    image = RawImage(timestamp=timestamp(t + 1000), frame_id=frame_id, width=K.width, height=K.height,
                                     encoding=depth, step=step, data=pixels)
                    depth_channel.log(image, log_time=t + 1000)
    return path


def assert_frames(frames, camera: str, color: str, first: int = 0) -> None:
    for n, synced in enumerate(frames):
        i = first + n
        frame = synced[camera]
        assert frame.stamp_ns == stamp(i)
        assert frame.color.dtype == np.uint8 and frame.color.shape == (K.height, K.width, 3)
        np.testing.assert_array_equal(frame.depth_m, expected_depth_m(i))  # the same floats as raw topics give
        error = np.abs(frame.color.astype(int) - color_rgb(i).astype(int))
        if color in ("png", "webp"):
            assert error.max() == 0
        elif color == "jpeg":
            assert error.mean() < 2.0 and error.max() < 24
        else:
            assert error.mean() < 4.0 and error.max() < 40, (error.mean(), error.max())
        assert np.abs(frame.color.astype(int) - color_rgb(i)[:, :, ::-1].astype(int)).mean() > 40  # no channel swap


@pytest.mark.parametrize("color, depth", [("jpeg", "16UC1"), ("png", "32FC1"), ("webp", "16UC1"), ("h264", "16UC1"), ("h264", "32FC1")])
def test_foxglove_file_reads_every_frame_without_options(tmp_path, color, depth):
    path = write_foxglove(tmp_path / "fox.mcap", color, depth)
    with Recording(path) as rec:
        assert rec.camera_names == ("front",)
        assert rec.cameras[0] == CameraTopics("front", *TOPICS.values())
        assert rec.camera_frames == {"front": FRAME_ID}
        kind = "CompressedVideo" if color == "h264" else "CompressedImage"
        assert rec.transports("front") == (f"foxglove.{kind} {color}", f"foxglove.RawImage {depth}")
        assert rec.intrinsics["front"] == K
        frames = list(rec.frames())
        assert rec.notes == [] and rec.unmatched_frames == 0
    assert len(frames) == FRAMES
    assert_frames(frames, "front", color)


@pytest.mark.parametrize("fmt", ["h265", "av1", "vp9"])
def test_other_video_codecs(tmp_path, monkeypatch, fmt):
    monkeypatch.setenv("SVT_LOG", "0")  # SVT-AV1's banner
    path = write_foxglove(tmp_path / "fox.mcap", fmt, gop=3)
    with Recording(path) as rec:
        assert rec.transports("front")[0] == f"foxglove.CompressedVideo {fmt}"
        frames = list(rec.frames())
    assert len(frames) == FRAMES
    assert_frames(frames, "front", fmt)


def test_video_starting_without_a_key_frame_is_read_from_its_first(tmp_path):
    # Key frames at 0, 3, 6; the file begins at frame 1: frames 1 and 2 cannot decode.
    path = write_foxglove(tmp_path / "fox.mcap", "h264", start=1, frames=5, gop=3)
    with Recording(path) as rec:
        frames = list(rec.frames())
        notes = rec.notes
    assert [f.stamp_ns for f in frames] == [stamp(i) for i in range(3, 6)]
    assert_frames(frames, "front", "h264", first=3)
    (note,) = notes
    assert "/front/rgb" in note and "2 delta frames" in note and f"{stamp(3)} ns" in note
    info = summarise(path)
    assert info.synchronised_frames == 3 and note in info.notes


def test_record_info_reports_transport_and_codec(tmp_path):
    path = write_foxglove(tmp_path / "fox.mcap", "h264")
    info = summarise(path)
    (camera,) = info.cameras
    assert (camera.color_transport, camera.depth_transport) == ("foxglove.CompressedVideo h264", "foxglove.RawImage 16UC1")
    assert info.synchronised_frames == FRAMES
    assert {t.topic: t.type for t in info.topics}["/front/rgb"] == "foxglove.CompressedVideo"
    assert "colour foxglove.CompressedVideo h264, depth foxglove.RawImage 16UC1" in info.render()
    assert type(info).from_json(info.to_json()) == info


def test_two_cameras_are_paired_by_frame_id(tmp_path):
    cameras = (("left", "cam_a_color_optical_frame"), ("right", "cam_b"))
    path = write_foxglove(tmp_path / "fox.mcap", "png", cameras=cameras)
    with Recording(path) as rec:
        assert rec.camera_names == ("cam_a", "cam_b")  # named after the frame, its optical suffix dropped
        assert rec.cameras[1] == CameraTopics("cam_b", "/right/rgb", "/right/range", "/right/intrinsics")
        frames = list(rec.frames())
    assert len(frames) == FRAMES
    for name in ("cam_a", "cam_b"):
        assert_frames(frames, name, "png")


def test_foxglove_topics_passed_explicitly(tmp_path):
    path = write_foxglove(tmp_path / "fox.mcap", "jpeg")
    with Recording(path, cameras=[CameraTopics("mine", *TOPICS.values())]) as rec:
        frames = list(rec.frames())
    assert len(frames) == FRAMES
    assert_frames(frames, "mine", "jpeg")


def error_reading(path, capfd) -> str:
    """The one line that reading every frame of `path` ends in; nothing else on stderr."""
    capfd.readouterr()
    with Recording(path) as rec, pytest.raises(BadInputError) as err:
        list(rec.frames())
    assert capfd.readouterr().err == ""  # no decoder chatter
    assert "\n" not in str(err.value) and str(err.value).startswith(f"{path}: ")
    return str(err.value)


@pytest.mark.parametrize("color", ["jpeg", "png", "h264"])
def test_corrupt_packet_is_one_clear_line(tmp_path, capfd, color):
    message = error_reading(write_foxglove(tmp_path / "fox.mcap", color, corrupt=1), capfd)
    assert f"/front/rgb at {stamp(1)} ns" in message and "corrupt" in message


@pytest.mark.parametrize("missing, expected", [
    ("calibration", rf"frame 'front_color_optical_frame' has /front/rgb, /front/range \(from {T0} ns\) but no foxglove.CameraCalibration"),
    ("depth", rf"frame 'front_color_optical_frame' has /front/rgb, /front/intrinsics \(from {T0} ns\) but no depth \(foxglove.RawImage"),
])
def test_unpaired_streams_are_one_clear_line(tmp_path, missing, expected):
    path = write_foxglove(tmp_path / "fox.mcap", "jpeg", with_calibration=missing != "calibration", with_depth=missing != "depth")
    with pytest.raises(BadInputError, match=expected) as err:
        Recording(path)
    assert "\n" not in str(err.value) and str(err.value).startswith(f"{path}: ")


def test_video_without_any_key_frame_is_refused(tmp_path, capfd):
    message = error_reading(write_foxglove(tmp_path / "fox.mcap", "h264", start=1, frames=3, gop=30), capfd)
    assert "/front/rgb holds 3 video packets and no key frame" in message


def _first(frame_id: str, encoding: str = "16UC1", stamped: bool = True):
    header = SimpleNamespace(frame_id=frame_id, stamp=SimpleNamespace(sec=1, nanosec=0))
    return SimpleNamespace(header=header, encoding=encoding, stamped=stamped)


def test_discovery_rules():
    types = {"/a": fox.COMPRESSED_IMAGE, "/b": fox.RAW_IMAGE, "/c": fox.CAMERA_CALIBRATION, "/d": fox.CAMERA_CALIBRATION}
    first = {"/a": _first("cam"), "/b": _first("cam"), "/c": _first("cam"), "/d": _first("lidar")}
    cameras, notes = fox.discover_cameras(types, first, {})
    assert [c.topics for c in cameras] == [CameraTopics("cam", "/a", "/b", "/c")] and notes == []  # a calibration alone: no camera
    # A frame that ROS topics give is read from those.
    cameras, notes = fox.discover_cameras(types, first, {"cam": "camera"})
    assert cameras == [] and "camera 'camera': read its ROS topics" in notes[0]
    # A RawImage in a colour encoding is colour; a topic without messages is left unread.
    types2 = {**types, "/a": fox.RAW_IMAGE, "/e": fox.COMPRESSED_VIDEO}
    cameras, notes = fox.discover_cameras(types2, {**first, "/a": _first("cam", "rgb8")}, {})
    assert cameras[0].topics.color == "/a" and any("/e" in n and "no messages" in n for n in notes)
    with pytest.raises(BadInputError, match=r"frame 'cam' has 2 color topics \(/a, /e\)"):
        fox.discover_cameras({**types, "/e": fox.COMPRESSED_VIDEO}, {**first, "/e": _first("cam")}, {})
    with pytest.raises(BadInputError, match="no timestamp"):
        fox.discover_cameras(types, {**first, "/a": _first("cam", stamped=False)}, {})


def test_a_schema_that_is_not_foxglove_s_is_refused():
    from google.protobuf import descriptor_pb2

    files = descriptor_pb2.FileDescriptorSet()
    proto = files.file.add(name="raw.proto", package="foxglove", syntax="proto3")
    message = proto.message_type.add(name="RawImage")
    message.field.add(name="frame_id", number=1, type=9, label=1)
    with pytest.raises(BadInputError, match=r"is not Foxglove's: it has no field 'timestamp'"):
        fox.protobuf_decoder(fox.RAW_IMAGE, files.SerializeToString(), "f.mcap: /depth")
    with pytest.raises(BadInputError, match="does not parse"):
        fox.protobuf_decoder(fox.RAW_IMAGE, b"\xff\x01garbage", "f.mcap: /depth")
