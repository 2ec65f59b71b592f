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
"""

from __future__ import annotations

import collections
import itertools

import pytest

from hrcdata.cli import main
from hrcdata.recording.fuzzing import (
    BAD_OUTCOMES, GOOD_OUTCOMES, STRUCTURAL_KINDS, campaign, regions, structural_variants, variants, without_crcs, without_summary,
)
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
