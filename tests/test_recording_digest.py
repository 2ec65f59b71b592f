"""`record` with a given seed writes the same bytes, release after release.

History of the digests below (a change that means to alter recordings - a new sensor
model, a new body - updates them and says so in its commit):
- issue 8 (the cell split into shared modules) kept the bytes of the monolithic cell
  (94fb75ce… / 2a29b5b4…);
- issue 13 starts recordings at a wall-clock epoch (2026-01-01T00:00:00Z by default)
  instead of 0 and records it in the metadata ("start_ns").
"""

from __future__ import annotations

import hashlib

import pytest

from hrcdata.recording import record_episodes
from hrcdata.sim.cells import CellFactory
from hrcdata.sim.cells.sorting.config import SortingCellConfig

DIGESTS = {
    "sorting_7_000.mcap": "489e3da76875753cf969a1849fe58956221f74bc69439ffb474ee1a5f908d226",
    "sorting_7_001.mcap": "afb4fa570626a1a6d455a794929e9131c7df8581b304659ce6be54584fb70cc2",
}


@pytest.mark.slow
def test_record_writes_the_stored_bytes(tmp_path):
    pytest.importorskip("pybullet")
    result = record_episodes(tmp_path, episodes=2, seconds=1.0, seed=7, jobs=1, compression="none", progress=False,
                             cell_factory=CellFactory("sorting", SortingCellConfig(width=32, height=24)))
    got = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in result.written}
    assert got == DIGESTS
