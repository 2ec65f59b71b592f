"""Fuzzing: every corrupted copy of a recording ends in one clean error line or reads
identically to the original; never a traceback, a hang, or different data with exit 0.

Seeded variants (hrcdata.recording.fuzzing) of a small recording of several chunks:
byte flips in every region, truncations, zeroed and excised ranges, a chunk inserted
twice, a valid chunk written over another; structural rewrites that lie consistently
(emptied or dropped message indexes, a chunk replaced by another and re-indexed,
flipped chunk and chunk index times, flipped statistics) and valid files the reader
must accept (a chunk written twice, chunks without message indexes); then the same for
the file without its summary. Without any CRC (writers that leave them out) only chunk
payload bytes can pass unnoticed: a changed pixel is valid data to any reader.

Compressed recordings (`record`'s default) also get their images corrupted inside an
intact container (hrcdata.recording.payload_fuzzing): JPEG colour and compressedDepth PNG
payloads flipped, zeroed, cut into and cut short, compressedDepth config headers flipped
and cut. Each is one clean error line (nothing else on stderr, not even the decoders' own
lines on fd 2) or reads identically; a JPEG, which has no checksum, may also decode to
other pixels. `record info --recover` reads every refused one whole but its one frame,
which it lists with its topic and stamp.
"""

from __future__ import annotations

import collections
import itertools

import pytest

from hrcdata.cli import main
from hrcdata.recording.fuzzing import (
    BAD_OUTCOMES, GOOD_OUTCOMES, STRUCTURAL_KINDS, campaign, digest, regions, structural_variants, variants, without_crcs,
    without_summary,
)
from hrcdata.recording.payload_fuzzing import PAYLOAD_KINDS, payload_campaign, rewrite
from test_recording_support import write_chunked

SEED = 20240611


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return write_chunked(tmp_path_factory.mktemp("fuzz") / "episode.mcap", 6)


def run(tmp_path, data: bytes, count: int, seed: int, structural: int = 0):
    both = itertools.chain(variants(data, seed, count), structural_variants(data, seed, structural))
    return campaign(data, tmp_path, both, main, time_limit_s=60)


def bad(results, allowed_regions=()):
    return [(v.name, o, d) for v, o, d in results if o in BAD_OUTCOMES and v.region not in allowed_regions]


def test_every_variant_is_a_clean_error_or_identical(recording, tmp_path):
    data = recording.read_bytes()
    results = run(tmp_path, data, 240, SEED, structural=54)
    assert not bad(results), bad(results)[:5]
    outcomes = collections.Counter(o for _, o, _ in results)
    assert set(outcomes) <= set(GOOD_OUTCOMES) and outcomes["clean error"] > 180
    assert {v.region for v, _, _ in results} >= set(regions(data)) | {"file", "chunk", "structure"}  # every region was hit
    kinds = {v.kind for v, _, _ in results}
    assert kinds == {"flip", "zero", "excise", "truncate", "duplicate chunk", "overwrite chunk", *STRUCTURAL_KINDS}
    valid = [o for v, o, _ in results if v.expect == "valid"]
    assert valid and set(valid) == {"valid, read"}  # a valid file with a chunk written twice is read, not refused


def test_without_a_summary(recording, tmp_path):
    results = run(tmp_path, without_summary(recording.read_bytes()), 80, SEED + 1, structural=28)
    assert not bad(results), bad(results)[:5]


def test_without_crcs_only_payload_bytes_can_pass(recording, tmp_path):
    results = run(tmp_path, without_crcs(recording.read_bytes()), 100, SEED + 2, structural=27)
    assert not bad(results, allowed_regions=("chunk payload",)), bad(results, ("chunk payload",))[:5]


@pytest.fixture(scope="module")
def compressed(tmp_path_factory):
    return write_chunked(tmp_path_factory.mktemp("fuzz") / "compressed.mcap", 6, image_transport="compressed")


def test_corrupt_image_payloads_are_clean_errors_and_recover_drops_just_their_frame(compressed, tmp_path):
    assert digest(compressed) == digest(_rewritten(compressed, tmp_path))  # the rewrite alone changes nothing read
    result = payload_campaign(compressed, 72, SEED, tmp_path, main)
    assert result["defects"] == 0, result["first_defects"]
    assert result["recover_failures"] == 0, result["first_recover_failures"]
    outcomes = {tuple(key.rsplit(": ", 1)): n for key, n in result["outcomes"].items()}  # ("region kind", outcome)
    assert {where for where, _ in outcomes} == {f"{r} {k}" for r in ("jpeg", "png", "compressedDepth header") for k in PAYLOAD_KINDS}
    assert {o for _, o in outcomes} <= set(GOOD_OUTCOMES)
    # Only a JPEG (no checksum) may decode to other pixels; a cut-short one never does.
    assert all(where.startswith("jpeg") and where != "jpeg truncate" for where, o in outcomes if o == "other pixels")
    assert sum(n for (_, o), n in outcomes.items() if o == "clean error") > 50


def _rewritten(path, tmp_path):
    out = tmp_path / "rewritten.mcap"
    out.write_bytes(rewrite(path.read_bytes()))
    return out
