"""Bad input ends in one clear line and a non-zero exit, through the CLI."""

from __future__ import annotations

import lz4.frame
import numpy as np
import pytest
import zstandard
from mcap.reader import SeekingReader

from hrcdata.cli import main
from hrcdata.errors import BadInputError
from hrcdata.recording import Recording, write_episode
from test_recording_support import STATIC_TRANSFORMS, ForeignWriter, camera_info_msg, image_msg, intrinsics, synthetic_ticks


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hrcdata: error: ") and "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def good_recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "episode.mcap"
    write_episode(path, synthetic_ticks(3), static_transforms=STATIC_TRANSFORMS)
    return path


def assert_info_fails(path, capsys, *fragments) -> str:
    assert main(["record", "info", str(path)]) == 2
    line = one_error_line(capsys)
    assert str(path) in line
    for fragment in fragments:
        assert fragment in line, line
    return line


def test_info_on_a_good_file_succeeds(good_recording, capsys):
    assert main(["record", "info", str(good_recording)]) == 0
    assert "3 synchronised frames" in capsys.readouterr().out


@pytest.mark.parametrize("keep", [0.5, 0.97])
def test_truncated_file(good_recording, tmp_path, capsys, keep):
    data = good_recording.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * keep)])
    assert_info_fails(cut, capsys, "truncated", "re-record")


def test_file_of_only_start_and_end_magic(tmp_path, capsys):
    path = tmp_path / "magic_only.mcap"
    path.write_bytes(b"\x89MCAP0\r\n" * 2)
    assert_info_fails(path, capsys, "truncated", "16 bytes")


# ----------------------------------------------------------------------------- corrupt chunks
@pytest.fixture(scope="module", params=["lz4", "zstd"])
def chunked(request, tmp_path_factory):
    """(file bytes, offset and size of its chunk's compressed data, decompressor) of a one-chunk recording."""
    path = tmp_path_factory.mktemp("chunked") / f"episode_{request.param}.mcap"
    write_episode(path, synthetic_ticks(6, width=32, height=24), static_transforms=STATIC_TRANSFORMS, compression=request.param)
    with open(path, "rb") as f:
        (chunk,) = SeekingReader(f).get_summary().chunk_indexes
    # opcode, record length, start/end time, uncompressed size and CRC, compression, data length
    data_start = chunk.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression) + 8
    codec = {"lz4": lz4.frame.decompress, "zstd": zstandard.ZstdDecompressor().decompress}[request.param]
    return path.read_bytes(), data_start, chunk.compressed_size, codec


def corrupt(chunked, tmp_path, how):
    data, start, size, _ = chunked
    data = bytearray(data)
    middle = start + size // 2
    if how == "flipped":  # 20 bytes flipped, spread over the middle of the compressed data
        for i in range(20):
            data[middle + 7 * i] ^= 0xFF
    else:  # a 4 KB block zeroed
        data[middle - 2048 : middle + 2048] = bytes(4096)
    path = tmp_path / f"{how}.mcap"
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("how", ["flipped", "zeroed"])
def test_corrupt_chunk_is_one_line(chunked, tmp_path, capsys, how):
    assert_info_fails(corrupt(chunked, tmp_path, how), capsys, "cannot read the chunk at byte", "corrupt", "re-record")


def test_corruption_that_still_decompresses_fails_the_chunk_crc(chunked, tmp_path, capsys):
    data, start, size, codec = chunked
    original = codec(data[start : start + size])
    # A one-bit flip in the compressed data that still decompresses (a stored pixel):
    # wrong pixels that only the chunk CRC reveals.
    data = bytearray(data)
    for at in range(start + size // 2, start + size):
        data[at] ^= 0x01
        try:
            if codec(bytes(data[start : start + size])) != original:
                break
        except Exception:
            pass
        data[at] ^= 0x01
    else:
        pytest.fail("no flip that still decompresses")
    path = tmp_path / "one_pixel.mcap"
    path.write_bytes(data)
    assert_info_fails(path, capsys, "CRC mismatch")


def test_foreign_file_that_is_not_mcap(tmp_path, capsys):
    path = tmp_path / "notes.mcap"
    path.write_text("just some text, long enough to have a head and a tail\n")
    assert_info_fails(path, capsys, "not an MCAP file")


def test_missing_file(tmp_path, capsys):
    assert_info_fails(tmp_path / "nope.mcap", capsys, "cannot open")


def test_mcap_without_camera_topics(tmp_path, capsys):
    path = tmp_path / "chatter.mcap"
    with ForeignWriter(path) as w:
        w.write("/chatter", w.string, {"data": "hello"}, 1)
    assert_info_fails(path, capsys, "no camera topics", "explicitly")


def write_two_cameras(path, *, drop_topic=None, color_encoding="rgb8", color_bytes=None):
    k = intrinsics(4, 3)
    with ForeignWriter(path) as w:
        for cam in ("a", "b"):
            color = color_bytes if (color_bytes is not None and cam == "b") else np.zeros((3, 4, 3), np.uint8).tobytes()
            messages = {
                f"/{cam}/color/camera_info": (w.info, camera_info_msg(7, cam, k)),
                f"/{cam}/color/image_raw": (w.image, image_msg(7, cam, 3, 4, color_encoding if cam == "b" else "rgb8", color, 12)),
                f"/{cam}/depth/image_raw": (w.image, image_msg(7, cam, 3, 4, "16UC1", np.zeros((3, 4), np.uint16).tobytes(), 8)),
            }
            for topic, (schema, msg) in messages.items():
                if topic != drop_topic:
                    w.write(topic, schema, msg, 7)


@pytest.mark.parametrize(
    "drop_topic, fragments",
    [
        ("/b/depth/image_raw", ("camera 'b'", "no depth")),
        ("/b/color/camera_info", ("camera 'b'", "/b/color/camera_info")),
        ("/b/color/image_raw", ("camera 'b'", "no colour image /b/color/image_raw")),  # was dropped quietly
    ],
)
def test_file_missing_one_cameras_topic(tmp_path, capsys, drop_topic, fragments):
    path = tmp_path / "missing.mcap"
    write_two_cameras(path, drop_topic=drop_topic)
    assert_info_fails(path, capsys, *fragments)


def test_unsupported_encoding(tmp_path, capsys):
    path = tmp_path / "yuv.mcap"
    write_two_cameras(path, color_encoding="yuv422")
    assert_info_fails(path, capsys, "/b/color/image_raw", "'yuv422'", "not supported")


def test_image_data_length_mismatch(tmp_path, capsys):
    path = tmp_path / "short.mcap"
    write_two_cameras(path, color_bytes=bytes(30))
    assert_info_fails(path, capsys, "/b/color/image_raw", "30 bytes", "36")


def test_info_goes_on_past_a_bad_file(good_recording, tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 64)
    assert main(["record", "info", str(bad), str(good_recording)]) == 1
    captured = capsys.readouterr()
    assert "3 synchronised frames" in captured.out
    assert captured.err.count("hrcdata: error:") == 1 and str(bad) in captured.err


def test_reader_raises_bad_input_error_for_an_unknown_reference_camera(good_recording):
    with Recording(good_recording) as rec:
        with pytest.raises(BadInputError, match="no camera 'nope'"):
            next(rec.frames(reference="nope"))


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--episodes", "0"], "episodes must be"),
        (["--seconds", "0"], "seconds must be"),
        (["--seconds", "-2"], "seconds must be"),
        (["--width", "0"], "--width must be an integer in [8, 4096] px, got 0"),
        (["--height", "99999"], "--height must be an integer in [8, 4096]"),
        (["--fps", "0"], "fps must be"),
        (["--onions", "99"], "--onions must be an integer in [1, 14]"),
        (["--depth-noise", "-1"], "--depth-noise must be >= 0 m"),
        (["--jobs", "0"], "jobs must be"),
        (["--belt-speed", "5"], "--belt-speed must be in [0, 0.1] m/s"),
        (["--episodes", "100001"], "episodes must be an integer in [1, 100000]"),
        (["--seconds", "0.01"], "holds no frame"),  # round(0.01 s * 10 fps) = 0 ticks
        (["--seconds", "0.04", "--fps", "10"], "use --seconds >= 0.1"),
    ],
)
def test_record_rejects_impossible_arguments(tmp_path, capsys, args, fragment):
    assert main(["record", "sorting", "--out", str(tmp_path / "out"), *args]) == 2
    assert fragment in one_error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_record_rejects_an_unwritable_output_directory(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    code = main(["record", "sorting", "--out", str(blocker / "sub"), "--episodes", "1", "--seconds", "0.1", "--width", "16", "--height", "12"])
    assert code == 2
    line = one_error_line(capsys)
    assert "cannot write there" in line and "--out" in line
