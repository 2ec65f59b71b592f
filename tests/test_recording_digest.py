"""`record` with a given seed writes the same bytes, release after release.

History of the digests below (a change that means to alter recordings - a new sensor
model, a new body - updates them and says so in its commit):
- issue 8 (the cell split into shared modules) kept the bytes of the monolithic cell
  (94fb75ce… / 2a29b5b4…);
- issue 13 starts recordings at a wall-clock epoch (2026-01-01T00:00:00Z by default)
  instead of 0 and records it in the metadata ("start_ns");
- issue 10 (a sorting cell fit to be perceived) changes every byte of the simulation:
  D435-like colour and depth sensor models, lens distortion (camera_info D), a closed
  room with hoods over the belt ends, new camera mounts, the nominal mounts with the
  rig's error on /tf_static, collision-free placements, sized grasps and a gloved
  hand with fingers, new ids for onions fed in again, a person-shaped passer-by,
  guaranteed lamp switches and crossings, the Panda's joint velocity limits, and new
  ground-truth fields (per camera: bodies, objects, D, exposure; per onion: body).
"""

from __future__ import annotations

import hashlib

import pytest

from hrcdata.recording import record_episodes
from hrcdata.sim.cells import CellFactory
from hrcdata.sim.cells.sorting.config import SortingCellConfig

DIGESTS = {
    "sorting_7_000.mcap": "c8726b8ebbd6d3b185a0bbdfbdb2130449dcf7f77233e6622181de06edd20e4f",
    "sorting_7_001.mcap": "10137c5a40d43feb11b4de70a8edbda78096a23fa29b6bcda3e9422c26c13097",
}


@pytest.mark.slow
def test_record_writes_the_stored_bytes(tmp_path):
    pytest.importorskip("pybullet")
    result = record_episodes(tmp_path, episodes=2, seconds=1.0, seed=7, jobs=1, compression="none", progress=False,
                             cell_factory=CellFactory("sorting", SortingCellConfig(width=32, height=24)))
    got = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in result.written}
    assert got == DIGESTS
