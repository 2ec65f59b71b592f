"""`record` with a given seed writes the same bytes, release after release.

The digests below were taken from the code before the layout change of issue 8 (the
monolithic sorting cell): splitting the cell into shared modules must not change a
byte. A change that means to alter recordings (a new sensor model, a new body)
updates them and says so in its commit.
"""

from __future__ import annotations

import hashlib

import pytest

from hrcdata.recording import record_episodes
from hrcdata.sim.cells import CellFactory
from hrcdata.sim.cells.sorting.config import SortingCellConfig

DIGESTS = {
    "sorting_7_000.mcap": "94fb75cef2dcdea390886d9d2766d1b88f048ffe99ac545161355beb4fd1fddb",
    "sorting_7_001.mcap": "2a29b5b4cb40d803bbec7c934f2407ae82e0d30d15316330eb62d2b8c4179e94",
}


@pytest.mark.slow
def test_record_writes_the_stored_bytes(tmp_path):
    pytest.importorskip("pybullet")
    result = record_episodes(tmp_path, episodes=2, seconds=1.0, seed=7, jobs=1, compression="none", progress=False,
                             cell_factory=CellFactory("sorting", SortingCellConfig(width=32, height=24)))
    got = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in result.written}
    assert got == DIGESTS
