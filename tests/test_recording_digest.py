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
  ground-truth fields (per camera: bodies, objects, D, exposure; per onion: body);
  then longer hoods over the belt ends with a lower opening (the belt is 2.9 m long),
  and auto-exposure metering on every 8th pixel instead of an area-resized image;
- 2026-12-23: no change of code; the digests are kept per SIMD level of the machine
  (below), after a machine without AVX-512 wrote other bytes for episode 1;
- 2026-12-24: no change of code; an AMD machine with AVX-512 wrote the AMD AVX2 bytes,
  so the variants are not told apart by the SIMD level: a recording must match one of
  the known variants.
"""

from __future__ import annotations

import hashlib

import pytest

from hrcdata.recording import record_episodes
from hrcdata.sim.cells import CellFactory
from hrcdata.sim.cells.sorting.config import SortingCellConfig

# The bytes depend on the machine as well as on the code: numpy and OpenCV pick their
# SIMD kernels at run time, and a float rounded to a uint8 pixel can land one level
# apart between kernels (episode 0 identical everywhere, episode 1 not, with the same
# code and library versions). Which kernel a machine takes is not told by one flag: an
# AMD EPYC with AVX-512 (2026-12-24) writes the bytes of the AVX2-only AMD EPYC of
# 2026-12-23, not those of the development machines of issues 8-13. So the reference
# is the set of variants seen: the recording must be one of them, and a change of code
# that alters recordings makes a new one (and updates this list).
DIGESTS = {
    "issues 8-13 machines": {
        "sorting_7_000.mcap": "e0880af25339d85495aa0c52b7270aed13dc33ae5d95c23d7234b9020099fcc0",
        "sorting_7_001.mcap": "5f4e0bd59e7438911304a9f3ca28cbd519b3a705566d44a148f884f0007c8506",
    },
    "AMD EPYC, 2026-12-23 (AVX2) and 2026-12-24 (AVX-512)": {
        "sorting_7_000.mcap": "e0880af25339d85495aa0c52b7270aed13dc33ae5d95c23d7234b9020099fcc0",
        "sorting_7_001.mcap": "1cbd8747d85bad974730670c7b9d8175538f4bfc4602996b7bca0f684b8e7968",
    },
}


def _record(folder) -> dict[str, str]:
    result = record_episodes(folder, episodes=2, seconds=1.0, seed=7, jobs=1, compression="none", progress=False,
                             cell_factory=CellFactory("sorting", SortingCellConfig(width=32, height=24)))
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in result.written}


@pytest.mark.slow
def test_record_writes_the_stored_bytes(tmp_path):
    pytest.importorskip("pybullet")
    got = _record(tmp_path / "a")
    assert _record(tmp_path / "b") == got                    # a seed gives the same bytes
    assert got in DIGESTS.values(), f"recorded bytes match no known variant ({'; '.join(DIGESTS)}): {got}"
