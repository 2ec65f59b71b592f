"""Corruption that once passed silently is refused in one line; `--recover` reads what
is provably intact and says what it dropped (issue: fuzzing found these cases)."""

from __future__ import annotations

import json
from pathlib import Path
import struct
import zlib

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.errors import BadInputError
from hrcdata.frames import JOINT_STATES
from hrcdata.recording import Recording
from hrcdata.recording.fuzzing import chunk_spans, digest, reference_counts, regions, without_crcs, without_summary
from hrcdata.recording.mcap_layout import ChunkGroup, McapLayout
from hrcdata.recording.mcap_file import McapFile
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


# ----------------------------------------------------------------------------- structure
# Files rewritten whole (McapLayout: offsets, indexes and CRCs recomputed), so that one
# declaration lies consistently and only a cross-check against the chunks shows it.
def inputs(original) -> dict[str, bytes]:
    data = original.read_bytes()
    return {"as written": data, "without summary": without_summary(data), "without CRCs": without_crcs(data)}


def channel_of(path, topic: str) -> int:
    mcap = McapFile(path)
    try:
        return next(cid for cid, ch in mcap.channels.items() if ch.topic == topic)
    finally:
        mcap.close()


def joints_group(layout: McapLayout, channel: int) -> ChunkGroup:
    """A chunk, not the first, that holds /joint_states messages."""
    return [g for g in layout.chunks() if channel in g.indexes][1]


def joint_states_refused(path) -> None:
    """Reading /joint_states alone (a chunk skipped for its channels) must not drop any."""
    with pytest.raises(BadInputError, match="corrupt"):
        with Recording(path) as rec:
            list(rec.joint_states())


@pytest.mark.parametrize("which", ["as written", "without summary", "without CRCs"])
@pytest.mark.parametrize("edit", ["empty", "drop"])
def test_a_message_index_emptied_or_dropped_is_refused(original, tmp_path, capsys, which, edit):
    data = inputs(original)[which]
    channel = channel_of(original, JOINT_STATES)
    layout = McapLayout.parse(data)
    group = joints_group(layout, channel)
    if edit == "empty":  # the index says 0 messages, the chunk holds one
        group.indexes[channel] = b""
    else:  # the chunk holds a channel its indexes do not list
        del group.indexes[channel]
    path = variant(tmp_path, layout.build())
    info_error(path, capsys, "corrupt")
    joint_states_refused(path)


def test_a_message_index_entry_that_points_elsewhere_is_refused(original, tmp_path, capsys):
    channel = channel_of(original, JOINT_STATES)
    layout = McapLayout.parse(without_crcs(original.read_bytes()))
    group = joints_group(layout, channel)
    log_time, offset = struct.unpack("<QQ", group.indexes[channel])
    group.indexes[channel] = struct.pack("<QQ", log_time, offset + 1)
    info_error(variant(tmp_path, layout.build()), capsys, f"message index for channel {channel}", "log times or offsets")


@pytest.mark.parametrize("which", ["as written", "without summary"])
def test_chunks_without_message_indexes_read_identically(original, tmp_path, which):
    layout = McapLayout.parse(inputs(original)[which])
    for group in layout.chunks():
        group.indexes.clear()  # message indexes are optional; an empty chunk index map says so
    assert digest(variant(tmp_path, layout.build())) == digest(original)


def reference_info(path):
    """What the `mcap` library reads from `path`: topic -> messages, first and last log time."""
    ref = reference_counts(path)
    return ref["topics"], (ref["start_ns"], ref["end_ns"])


@pytest.mark.parametrize("which", ["as written", "without summary", "without CRCs"])
def test_two_identical_chunks_are_a_valid_file(original, tmp_path, capsys, which):
    """The same block of messages written twice (statistics counting both) is valid MCAP:
    read as the mcap library reads it, the repetition said in record info."""
    layout = McapLayout.parse(inputs(original)[which])
    group = layout.chunks()[2]
    layout.data.insert(layout.data.index(group) + 1, ChunkGroup(group.chunk, dict(group.indexes)))
    path = variant(tmp_path, layout.build(statistics=layout.recounted_statistics() if layout.summary else None))
    assert main(["record", "info", "--json", str(path)]) == 0
    info = json.loads(capsys.readouterr().out)
    counts, span = reference_info(path)
    assert {t["topic"]: t["count"] for t in info["topics"] if t["count"]} == counts
    assert (info["start_ns"], info["end_ns"]) == span and info["message_count"] == sum(counts.values())
    assert sum(counts.values()) > sum(reference_info(original)[0].values())  # the copy is read, not dropped
    assert any("repeats the chunk at byte" in note for note in info["notes"])


@pytest.mark.parametrize("which", ["as written", "without CRCs"])
def test_a_chunk_overwritten_by_another_and_reindexed_is_refused(original, tmp_path, capsys, which):
    """Chunk 1 replaced by chunk 3 with every index rebuilt to match: only the
    statistics (the messages per channel) still describe what was recorded."""
    layout = McapLayout.parse(inputs(original)[which])
    groups = layout.chunks()
    layout.data[layout.data.index(groups[1])] = ChunkGroup(groups[3].chunk, dict(groups[3].indexes))
    info_error(variant(tmp_path, layout.build()), capsys, "the statistics count")


@pytest.mark.parametrize("field", ["start_time", "end_time"])
def test_a_flipped_chunk_index_time_is_refused_where_the_summary_crc_holds(original, tmp_path, capsys, field):
    layout = McapLayout.parse(original.read_bytes())

    def edit(index, fields):
        return {**fields, field: fields[field] ^ (1 << 33)} if index == 2 else fields

    info_error(variant(tmp_path, layout.build(chunk_index_edit=edit)), capsys, "chunk index", f"message_{field}")


@pytest.mark.parametrize("which", ["as written", "without summary", "without CRCs"])
@pytest.mark.parametrize("field, bit", [("start", 40), ("start", 0), ("end", 40), ("end", 0)])
def test_a_chunk_time_flipped_in_its_header_and_index_alike_is_refused(original, tmp_path, capsys, which, field, bit):
    """Wider (messages inside but the range not theirs) or narrower (messages outside)."""
    layout = McapLayout.parse(inputs(original)[which])
    group = layout.chunks()[3]
    chunk = bytearray(group.chunk)
    at = 9 if field == "start" else 17
    struct.pack_into("<Q", chunk, at, struct.unpack_from("<Q", chunk, at)[0] ^ (1 << bit))
    group.chunk = bytes(chunk)
    info_error(variant(tmp_path, layout.build()), capsys, "corrupt")


# Offsets in the Statistics record: message_count, chunk_count, start, end, 1st channel count.
STATISTICS_FIELDS = {"message_count": (0, 8), "chunk_count": (22, 4), "message_start_time": (26, 8),
                     "message_end_time": (34, 8), "a channel's count": (48, 8)}


@pytest.mark.parametrize("field", sorted(STATISTICS_FIELDS))
@pytest.mark.parametrize("bit", [0, 20])
def test_a_flipped_statistic_is_refused_where_the_summary_crc_holds(original, tmp_path, capsys, field, bit):
    layout = McapLayout.parse(original.read_bytes())
    stats = bytearray(layout.statistics())
    at, width = STATISTICS_FIELDS[field]
    value = int.from_bytes(stats[at : at + width], "little") ^ (1 << bit)
    stats[at : at + width] = value.to_bytes(width, "little")
    info_error(variant(tmp_path, layout.build(statistics=bytes(stats))), capsys, "statistics")


# ----------------------------------------------------------------------------- --recover on every verb
@pytest.fixture(scope="module")
def jpeg_cut(tmp_path_factory):
    """A compressed sorting-cell episode (64x48, 2 s) whose cam_robot JPEG of frame 2 is
    cut short inside an intact container, and the stamp of that frame."""
    pytest.importorskip("pybullet")
    from rosbags.typesys import Stores, get_typestore

    from hrcdata.recording import record_episodes
    from hrcdata.recording.payload_fuzzing import rewrite
    from hrcdata.sim.cells import CellFactory
    from hrcdata.sim.cells.sorting.config import SortingCellConfig

    folder = tmp_path_factory.mktemp("recover")
    (path,) = record_episodes(folder / "rec", episodes=1, seconds=2.0, seed=5, jobs=1, progress=False,
                              cell_factory=CellFactory("sorting", SortingCellConfig(width=64, height=48))).written
    store, seen, cut = get_typestore(Stores.ROS2_JAZZY), [], {}

    def edit(_, topic, schema, raw):
        if topic != "/cam_robot/color/image_raw/compressed":
            return raw
        seen.append(topic)
        if len(seen) != 3:
            return raw
        msg = store.deserialize_cdr(raw, schema)
        msg.data = msg.data[: len(msg.data) // 2]
        cut["stamp"] = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        return store.serialize_cdr(msg, schema)

    corrupt = folder / "cut.mcap"
    corrupt.write_bytes(rewrite(Path(path).read_bytes(), edit))
    return corrupt, cut["stamp"]


def recovered_lines(err: str, stamp: int) -> list[str]:
    lines = [line for line in err.splitlines() if "recover" in line]
    assert lines and all("Traceback" not in line for line in err.splitlines()), err
    assert any(f"/cam_robot/color/image_raw/compressed at {stamp} ns" in line for line in lines), err
    return lines


@pytest.mark.parametrize("verb", ["perceive", "extract", "inspect"])
def test_every_verb_that_reads_recordings_recovers_a_corrupt_jpeg(jpeg_cut, tmp_path, capsys, verb):
    path, stamp = jpeg_cut
    out = tmp_path / ("out.rrd" if verb == "inspect" else "out")
    args = {"perceive": ["perceive", str(path), "--out", str(out), "--quiet"],
            "extract": ["extract", str(path), "--out", str(out), "--labeler", "rules", "--jobs", "1", "--quiet"],
            "inspect": ["inspect", str(path), "--save", str(out), "--cloud-points", "0", "--quiet"]}[verb]
    assert main(args) != 0
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("hrcdata: error: ")]
    assert any(f"/cam_robot/color/image_raw/compressed at {stamp} ns" in line and "--recover" in line for line in errors), err
    assert main([*args, "--recover"]) == 0, capsys.readouterr().err
    recovered_lines(capsys.readouterr().err, stamp)
    if verb == "perceive":
        (entry,) = json.loads((out / "perceive.json").read_text())["recordings"]
        assert len(entry["dropped"]) == 1 and f"at {stamp} ns" in entry["dropped"][0]
    if verb == "extract":
        provenance = json.loads((out / "dataset.json").read_text())["provenance"]
        assert provenance["options"]["recover"] == "True"
        (entry,) = provenance["recordings"]
        assert f"/cam_robot/color/image_raw/compressed at {stamp} ns" in entry["note"]


@pytest.mark.parametrize("color", ["jpeg", "h264"])
def test_recover_drops_a_corrupt_foxglove_frame_and_a_video_reads_on_from_its_next_key_frame(tmp_path, color):
    pytest.importorskip("foxglove")
    from test_recording_foxglove import stamp, write_foxglove

    # 8 frames, key frames at 0 and 4; frame 1's packet cut short.
    path = write_foxglove(tmp_path / "fox.mcap", color, frames=8, gop=4, corrupt=1)
    with pytest.raises(BadInputError, match="--recover"):
        frames_by_stamp(path)
    kept, dropped = frames_by_stamp(path, recover=True)
    lost = [1] if color == "jpeg" else [1, 2, 3]  # a video's deltas after the bad packet until its next key frame
    assert sorted(kept) == [stamp(i) for i in range(8) if i not in lost]
    assert [f"/front/rgb at {stamp(i)} ns" in d for d, i in zip(dropped, lost)] == [True] * len(lost), dropped
    whole, _ = frames_by_stamp(write_foxglove(tmp_path / "whole.mcap", color, frames=8, gop=4))
    for stamp_ns, synced in kept.items():  # what is kept is what an intact file gives
        np.testing.assert_array_equal(synced.frames["front"].color, whole[stamp_ns].frames["front"].color)


def test_recover_drops_corruption_only_not_a_format_it_cannot_read(tmp_path):
    """32FC1 compressedDepth fails every frame alike: still the recording's one error."""
    from test_recording_compressed import write_bag

    path = write_bag(tmp_path / "bag", "hrcdata", "png", "png", depth_fmt="32FC1; compressedDepth png")
    with pytest.raises(BadInputError, match=r"compressedDepth of '32FC1'.* is not supported"):
        frames_by_stamp(path, recover=True)
