"""The writer's compressed image transport, what `hrcdata record` writes by default.

A compressed recording of a seed must read back through `Recording.frames()` as the raw
recording of the same seed does: depth pixel-exact (16-bit PNG is lossless), colour
within JPEG's error, every other message byte for byte the same. The independent
`rosbags` reader (with the stock ROS 2 definitions too) must open it and deserialise the
CompressedImage messages as image_transport lays them out: `format`, then for depth the
12-byte ConfigHeader and a PNG. Encoding in the worker process gives the same bytes as
encoding inline, also when that process dies mid-episode.
"""

from __future__ import annotations

import hashlib
import json
import struct

import cv2
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from hrcdata.cli import main
from hrcdata.recording import Recording, record_episodes, write_episode
from hrcdata.recording import encoding as encoding_module
from hrcdata.recording.writer import EpisodeWriter
from test_recording_support import CAMERAS, STATIC_TRANSFORMS, FakeCellFactory, synthetic_ticks

COMPRESSED = "sensor_msgs/msg/CompressedImage"
# Mean absolute error per frame of JPEG at the default quality (90) on the sorting cell's
# noisy 64x48 frames: 3.3 on average, 3.7 at most when this was written (it shrinks with
# the size: 2.1-2.3 at 320x240 and 640x480, BENCHMARKS.md "Compressed recording"). Red
# and blue swapped give 6.6 or more, so the bound also tells a wrong channel order.
COLOR_MAE_BOUND = 4.5


@pytest.fixture(scope="module")
def sorting_pair(tmp_path_factory):
    """The same sorting-cell episode (seed 3, 64x48, 0.5 s) written raw and compressed."""
    pytest.importorskip("pybullet")
    from hrcdata.sim.cells import CellFactory
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    folder = tmp_path_factory.mktemp("pair")
    factory = CellFactory("sorting", SortingCellConfig(width=64, height=48))
    paths = {}
    for transport in ("raw", "compressed"):
        result = record_episodes(folder / transport, episodes=1, seconds=0.5, seed=3, jobs=1, progress=False,
                                 cell_factory=factory, image_transport=transport)
        (paths[transport],) = result.written
    return paths


def _messages(path):
    with AnyReader([path]) as reader:
        return [(conn.topic, conn.msgtype, log_time, raw) for conn, log_time, raw in reader.messages()]


def test_compressed_reads_back_as_the_raw_recording_of_the_same_seed(sorting_pair):
    with Recording(sorting_pair["raw"]) as raw, Recording(sorting_pair["compressed"]) as compressed:
        raw_frames, compressed_frames = list(raw.frames()), list(compressed.frames())
        assert compressed.notes == raw.notes == []
    assert len(raw_frames) == len(compressed_frames) == 5
    errors = []
    for a, b in zip(raw_frames, compressed_frames):
        assert a.stamp_ns == b.stamp_ns and set(a.frames) == set(b.frames) == set(CAMERAS)
        for name in CAMERAS:
            np.testing.assert_array_equal(b[name].depth_m, a[name].depth_m)  # NaN where none, both
            assert b[name].intrinsics == a[name].intrinsics and b[name].frame_id == a[name].frame_id
            errors.append(np.abs(b[name].color.astype(int) - a[name].color).mean())
    assert 0 < max(errors) < COLOR_MAE_BOUND, errors

    # Everything but the images carries over byte for byte: /tf, /tf_static, /joint_states,
    # camera_info and the ground truth.
    raw_rest = [m for m in _messages(sorting_pair["raw"]) if m[1] != "sensor_msgs/msg/Image"]
    compressed_msgs = _messages(sorting_pair["compressed"])
    assert [m for m in compressed_msgs if m[1] != COMPRESSED] == raw_rest
    topics = {m[0] for m in compressed_msgs if m[1] == COMPRESSED}
    assert topics == {f"/{c}/color/image_raw/compressed" for c in CAMERAS} | \
        {f"/{c}/depth/image_raw/compressedDepth" for c in CAMERAS}
    assert {t for t, *_ in raw_rest} >= {"/tf", "/tf_static", "/joint_states", "/groundtruth/agents",
                                         "/groundtruth/objects", "/groundtruth/cameras"}


def test_rosbags_deserialises_the_compressed_images_as_image_transport_lays_them_out(sorting_pair):
    raw = {}
    with AnyReader([sorting_pair["raw"]]) as reader:
        for conn, log_time, data in reader.messages():
            if conn.msgtype == "sensor_msgs/msg/Image":
                raw[conn.topic, log_time] = reader.deserialize(data, conn.msgtype)
    stock = get_typestore(Stores.ROS2_HUMBLE)  # the stock definitions, not the file's schemas
    seen = 0
    with AnyReader([sorting_pair["compressed"]]) as reader:
        for conn, log_time, data in reader.messages():
            if conn.msgtype != COMPRESSED:
                continue
            msg = reader.deserialize(data, conn.msgtype)
            assert bytes(stock.deserialize_cdr(data, conn.msgtype).data) == bytes(msg.data)
            camera = conn.topic.split("/")[1]
            assert msg.header.frame_id == f"{camera}_color_optical_frame"
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == log_time
            payload = bytes(msg.data)
            if conn.topic.endswith("/compressedDepth"):
                given = raw[conn.topic.removesuffix("/compressedDepth"), log_time]
                assert msg.format == "16UC1; compressedDepth png"
                assert struct.unpack("<iff", payload[:12]) == (0, 0.0, 0.0)  # ConfigHeader: INV_DEPTH, no quantisation
                png = cv2.imdecode(np.frombuffer(payload[12:], np.uint8), cv2.IMREAD_UNCHANGED)
                assert png.dtype == np.uint16
                np.testing.assert_array_equal(png, given.data.view("<u2").reshape(given.height, given.width))
            else:
                given = raw[conn.topic.removesuffix("/compressed"), log_time]
                assert msg.format == "rgb8; jpeg compressed bgr8"
                assert payload[:2] == b"\xff\xd8" and payload[-2:] == b"\xff\xd9"
                bgr = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_COLOR)  # a JPEG of true colours
                rgb = given.data.reshape(given.height, given.width, 3)
                assert np.abs(bgr[:, :, ::-1].astype(int) - rgb).mean() < COLOR_MAE_BOUND
            seen += 1
    assert seen == 2 * len(CAMERAS) * 5


def test_record_info_says_the_transport(sorting_pair, capsys):
    assert main(["record", "info", "--json", str(sorting_pair["compressed"])]) == 0
    info = json.loads(capsys.readouterr().out)
    text = json.dumps(info)
    assert "compressed jpeg" in text and "compressedDepth png" in text


def test_the_encoding_process_writes_the_bytes_of_inline_encoding_even_when_it_dies(tmp_path):
    ticks = synthetic_ticks(6, width=160, height=120)  # 3 x 160x120: the auto rule's size for the process
    inline, process, killed = tmp_path / "inline.mcap", tmp_path / "process.mcap", tmp_path / "killed.mcap"
    write_episode(inline, ticks, static_transforms=STATIC_TRANSFORMS, encoder="inline")
    write_episode(process, ticks, static_transforms=STATIC_TRANSFORMS, encoder="process")
    assert encoding_module._encoding_process_of_this_process is not None  # it did run there
    assert process.read_bytes() == inline.read_bytes()
    with EpisodeWriter(killed, static_transforms=STATIC_TRANSFORMS, encoder="process") as w:
        for k, tick in enumerate(ticks):
            if k == 2:  # killed with ticks in flight: they and the rest are encoded here
                encoding_module._encoding_process_of_this_process._child.kill()
            w.write_tick(tick)
        w.flush()  # every tick given is written once flush returns
        assert w.stats.ticks == len(ticks)
    assert hashlib.sha256(killed.read_bytes()).digest() == hashlib.sha256(inline.read_bytes()).digest()


def test_image_transport_arguments_are_checked(tmp_path, capsys):
    with pytest.raises(ValueError, match="image transport"):
        EpisodeWriter(tmp_path / "a.mcap", image_transport="jpeg")
    with pytest.raises(ValueError, match="JPEG quality"):
        EpisodeWriter(tmp_path / "a.mcap", jpeg_quality=0)
    assert list(tmp_path.iterdir()) == []
    for bad in (["--jpeg-quality", "0"], ["--image-transport", "jpeg"]):
        assert main(["record", "sorting", "--out", str(tmp_path / "out"), "--seconds", "0.1", *bad]) == 2
        assert "Invalid value" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_manifest_says_how_the_images_were_written(tmp_path):
    record_episodes(tmp_path / "c", episodes=1, seconds=0.2, cell_factory=FakeCellFactory(), jobs=1, progress=False,
                    jpeg_quality=75)
    record_episodes(tmp_path / "r", episodes=1, seconds=0.2, cell_factory=FakeCellFactory(), jobs=1, progress=False,
                    image_transport="raw")
    (compressed,) = json.loads((tmp_path / "c" / "manifest.json").read_text())["runs"]
    (raw,) = json.loads((tmp_path / "r" / "manifest.json").read_text())["runs"]
    assert (compressed["image_transport"], compressed["jpeg_quality"]) == ("compressed", 75)
    assert raw["image_transport"] == "raw" and "jpeg_quality" not in raw


def test_without_an_encoding_process_the_writer_encodes_itself(tmp_path, monkeypatch):
    ticks = synthetic_ticks(4, width=160, height=120)
    write_episode(tmp_path / "inline.mcap", ticks, static_transforms=STATIC_TRANSFORMS, encoder="inline")
    monkeypatch.setattr(encoding_module, "_encoding_process_of_this_process", None)
    for executable in ("/nonexistent/python", "false"):  # cannot start; starts, dies before answering
        import shutil

        monkeypatch.setattr("sys.executable", shutil.which(executable) or executable)
        path = tmp_path / f"{executable.strip('/').replace('/', '_')}.mcap"
        write_episode(path, ticks, static_transforms=STATIC_TRANSFORMS, encoder="process")
        assert path.read_bytes() == (tmp_path / "inline.mcap").read_bytes()
    dead = encoding_module._encoding_process_of_this_process
    assert dead is not None and not dead.alive and not dead.answered
    assert encoding_module.encoding_process() is None  # and it is not started again for every tick
