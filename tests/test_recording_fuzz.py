"""Fuzzing: every corrupted copy of a recording ends in one clean error line or reads
identically to the original; never a traceback, a hang, or different data with exit 0.

Seeded variants (hrcdata.recording.fuzzing) of a small recording of several chunks:
byte flips in every region, truncations, zeroed and excised ranges, a chunk inserted
twice, a valid chunk written over another; then the same for the file without its
summary. Without any CRC (writers that leave them out) only chunk payload bytes can
pass unnoticed: a changed pixel is valid data to any reader.
"""

from __future__ import annotations

import collections

import pytest

from hrcdata.cli import main
from hrcdata.recording.fuzzing import BAD_OUTCOMES, GOOD_OUTCOMES, digest, judge, regions, variants, without_crcs, without_summary
from hrcdata.recording.info import summarise
from test_recording_support import write_chunked

SEED = 20240611


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return write_chunked(tmp_path_factory.mktemp("fuzz") / "episode.mcap", 6)


def campaign(tmp_path, data: bytes, count: int, seed: int):
    original = tmp_path / "original.mcap"
    original.write_bytes(data)
    reference, info = digest(original), summarise(original).to_json()
    results = []
    for i, v in enumerate(variants(data, seed, count)):
        path = tmp_path / f"variant_{i}.mcap"
        path.write_bytes(v.data)
        outcome, detail = judge(path, reference, info, main, time_limit_s=60)
        results.append((v, outcome, detail))
        path.unlink()
    return results


def bad(results, allowed_regions=()):
    return [(v.name, o, d) for v, o, d in results if o in BAD_OUTCOMES and v.region not in allowed_regions]


def test_every_variant_is_a_clean_error_or_identical(recording, tmp_path):
    data = recording.read_bytes()
    results = campaign(tmp_path, data, 240, SEED)
    assert not bad(results), bad(results)[:5]
    outcomes = collections.Counter(o for _, o, _ in results)
    assert set(outcomes) <= set(GOOD_OUTCOMES) and outcomes["clean error"] > 150
    assert {v.region for v, _, _ in results} >= set(regions(data)) | {"file", "chunk"}  # every region was hit
    assert {v.kind for v, _, _ in results} == {"flip", "zero", "excise", "truncate", "duplicate chunk", "overwrite chunk"}


def test_without_a_summary(recording, tmp_path):
    results = campaign(tmp_path, without_summary(recording.read_bytes()), 80, SEED + 1)
    assert not bad(results), bad(results)[:5]


def test_without_crcs_only_payload_bytes_can_pass(recording, tmp_path):
    results = campaign(tmp_path, without_crcs(recording.read_bytes()), 100, SEED + 2)
    assert not bad(results, allowed_regions=("chunk payload",)), bad(results, ("chunk payload",))[:5]
