"""Corruption that once passed silently is refused in one line; `--recover` reads what
is provably intact and says what it dropped (issue: fuzzing found these cases)."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.recording import Recording
from hrcdata.recording.fuzzing import chunk_spans, digest, regions, without_crcs, without_summary
from test_recording_support import write_chunked

TICKS = 8


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """A recording of several chunks, CRCs on as hrcdata writes them."""
    return write_chunked(tmp_path_factory.mktemp("integrity") / "episode.mcap", TICKS)


@pytest.fixture(scope="module")
def uncompressed(tmp_path_factory):
    """The same without chunk compression: schema copies in chunks are plain bytes."""
    return write_chunked(tmp_path_factory.mktemp("integrity") / "plain.mcap", TICKS, compression="none")


def info_error(path, capsys, *fragments) -> str:
    assert main(["record", "info", str(path)]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("hrcdata: error: ") and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def variant(tmp_path, data: bytes, name: str = "variant.mcap"):
    path = tmp_path / name
    path.write_bytes(data)
    return path


def schema_text_offset(data: bytes, text: bytes) -> int:
    """Where `text` occurs in a schema record of the summary section."""
    for start, end in regions(data)["summary schema"]:
        at = data.find(text, start, end)
        if at >= 0:
            return at
    raise AssertionError(f"{text!r} in no summary schema")


def test_a_flipped_schema_byte_fails_the_summary_crc(original, tmp_path, capsys):
    data = bytearray(original.read_bytes())
    data[schema_text_offset(bytes(data), b"uint32 height") + 9] ^= 0x20
    info_error(variant(tmp_path, bytes(data)), capsys, "summary CRC mismatch")


def test_two_copies_of_a_schema_that_disagree_are_refused(original, tmp_path, capsys):
    """Without CRCs a flip in the summary's copy shows against the data section's."""
    data = bytearray(without_crcs(original.read_bytes()))
    data[schema_text_offset(bytes(data), b"uint32 height") + 10] = ord("x")
    info_error(variant(tmp_path, bytes(data)), capsys, "two different schema records share id")


@pytest.mark.parametrize(
    "text, corrupted, fragments",
    [
        (b"uint32 height", b"uint32 heixht", ("field 2 is 'uint32 heixht', the standard type has 'uint32 height'",)),  # parses, names no known field
        (b"float64[9] k", b"float64[8] k", ("sensor_msgs/msg/CameraInfo", "not the standard one")),  # every message would decode shifted
        (b"float64[9] k", b"float64[9 k]", ("sensor_msgs/msg/CameraInfo", "does not parse")),  # mcap_ros2 printed a line of its own
    ],
)
def test_a_schema_corrupted_in_every_copy_is_refused(uncompressed, tmp_path, capsys, text, corrupted, fragments):
    data = without_crcs(uncompressed.read_bytes())
    assert data.count(text) >= 2  # the summary's copy and the chunk's
    info_error(variant(tmp_path, data.replace(text, corrupted)), capsys, *fragments)


def test_a_flipped_chunk_index_time_is_refused_without_crcs(original, tmp_path, capsys):
    data = bytearray(without_crcs(original.read_bytes()))
    index_at = regions(bytes(data))["chunk index"][1][0]
    start_time = struct.unpack_from("<Q", data, index_at + 9)[0]
    struct.pack_into("<Q", data, index_at + 9, start_time ^ (1 << 40))  # would reorder /tf, joints and ground truth
    info_error(variant(tmp_path, bytes(data)), capsys, "chunk index", "message_start_time")


@pytest.mark.parametrize("crcs", [True, False])
def test_a_valid_chunk_written_over_another_is_refused(original, tmp_path, capsys, crcs):
    data = original.read_bytes() if crcs else without_crcs(original.read_bytes())
    (a0, a1), (b0, _) = chunk_spans(data)[:2]
    copied = data[:b0] + data[a0:a1] + data[b0 + (a1 - a0):]
    info_error(variant(tmp_path, copied), capsys, "corrupt")


def test_the_data_section_crc_protects_what_no_other_crc_covers(original, tmp_path, capsys):
    data = bytearray(original.read_bytes())
    (data_end, _), = regions(bytes(data))["data end"]
    struct.pack_into("<I", data, data_end + 9, zlib.crc32(data[:data_end]))  # the CRC libmcap's enableDataCRC writes
    with_crc = variant(tmp_path, bytes(data), "with_data_crc.mcap")
    assert digest(with_crc) == digest(original)
    index_start, _ = regions(bytes(data))["message index"][0]
    data[index_start + 9 + 2 + 4 + 3] ^= 0x01  # a log time in a message index: nothing reads it, the CRC sees it
    info_error(variant(tmp_path, bytes(data)), capsys, "data section CRC mismatch")


def test_a_summaryless_file_reads_identically(original, tmp_path):
    assert digest(variant(tmp_path, without_summary(original.read_bytes()))) == digest(original)


# ----------------------------------------------------------------------------- recover
def frames_by_stamp(path, **kwargs) -> dict[int, object]:
    with Recording(path, **kwargs) as rec:
        out = {s.stamp_ns: s for s in rec.frames()}
        dropped = rec.dropped
    return out, dropped


def test_recover_reads_the_intact_chunks_and_says_what_it_dropped(original, tmp_path, capsys):
    data = bytearray(original.read_bytes())
    start, end = regions(bytes(data))["chunk payload"][1]
    data[(start + end) // 2] ^= 0xFF
    path = variant(tmp_path, bytes(data))
    info_error(path, capsys, "cannot read the chunk at byte", "--recover")
    assert main(["record", "info", "--recover", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Recovered:" in out and f"cannot read the chunk at byte {chunk_spans(bytes(data))[1][0]}" in out
    whole, _ = frames_by_stamp(original)
    kept, dropped = frames_by_stamp(path, recover=True)
    assert dropped and 0 < len(kept) < len(whole)
    for stamp, synced in kept.items():  # what is kept is exactly what was recorded
        for name, frame in synced.frames.items():
            np.testing.assert_array_equal(frame.color, whole[stamp][name].color)
            np.testing.assert_array_equal(frame.depth_m, whole[stamp][name].depth_m)


def test_recover_reads_a_truncated_file_up_to_the_cut(original, tmp_path, capsys):
    data = original.read_bytes()
    cut = chunk_spans(data)[-1][0] + 20  # inside the last chunk
    path = variant(tmp_path, data[:cut])
    info_error(path, capsys, "truncated")
    kept, dropped = frames_by_stamp(path, recover=True)
    whole, _ = frames_by_stamp(original)
    assert any("truncated" in d for d in dropped) and 0 < len(kept) < len(whole)
    assert set(kept) <= set(whole)
