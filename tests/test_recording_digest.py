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
  the known variants;
- 2026-12-24 (fourth session): /joint_states header stamps on the episode's clock (they
  kept the unshifted sim clock), which changes both episodes; episode 1 is now held to
  its bytes without the pixels (below; written on the AMD EPYC: the old variants'
  other machine could not be run again, and nothing but pixels is known to differ).
- issue 27: every recording carries its rig (the MCAP metadata record `hrcdata.rig`),
  which changes episode 0's file; its messages are as before (episode 1's digest
  without the pixels, which hashes the messages only, is unchanged).
- issue 28: `record` writes compressed image transport by default (JPEG colour on
  `.../compressed`, compressedDepth PNG on `.../compressedDepth`); the raw layout keeps
  its digests above (`image_transport="raw"`, unchanged bytes), and the compressed one
  is pinned beside it (COMPRESSED_*): episode 0's file, and episode 1 without the
  encoded images (of a CompressedImage its header and format are hashed, not its data);
  then the depth PNG with the "up" filter on every row (faster to encode), which changes
  episode 0's file (episode 1 without the pixels is unchanged).
- issue 29 (occlusion the cell makes): every episode's first guaranteed passer-by stops
  in front of cam_robot on a step there (a new body) for `passerby_stop_s` (15 s), which
  changes both episodes in both layouts (the 1 s episodes are inside the stop).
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
# code and library versions; which kernel a machine takes is not told by one flag). So
# episode 0 is held to its file's bytes, and episode 1 to everything but its pixels:
# every message's bytes, and of each image its header, size, encoding and step
# (`_without_pixels`). The auto-exposure meters the image before the sensor model's noise
# and rounding, where the variants were seen to differ; should another machine's kernels
# reach the ground truth (its exposure), this digest tells, and gets a variant.
FILE_DIGEST = {"sorting_7_000.mcap": "d155929db3820a9ee06dcdc74c0c3c75d1988f5f252ba6c44897853302bb4de0"}
WITHOUT_PIXELS_DIGEST = {"sorting_7_001.mcap": "3255a5e17ff62e68509fe8d2b82e5b0533e90e80cd02271ef126f19f4ccc5013"}
# The same episodes in compressed transport (the default of `record`), JPEG quality 90.
COMPRESSED_FILE_DIGEST = {"sorting_7_000.mcap": "a42c8eb8c157033fa4da39a4c336017fbfd31a453b156aca5cc3dcfc05132189"}
COMPRESSED_WITHOUT_PIXELS_DIGEST = {"sorting_7_001.mcap": "95a7a41ecc71006818abd93fcca881b56c4494fb8e6a1f3de28d162b8644868b"}


def _without_pixels(path) -> str:
    from rosbags.highlevel import AnyReader

    h = hashlib.sha256()
    with AnyReader([path]) as reader:
        for conn, log_time, raw in reader.messages():
            h.update(f"{conn.topic}\0{log_time}\0".encode())
            if conn.msgtype == "sensor_msgs/msg/CompressedImage":  # its size depends on the pixels
                m = reader.deserialize(raw, conn.msgtype)
                h.update(f"{m.header.stamp.sec}.{m.header.stamp.nanosec} {m.header.frame_id} {m.format}".encode())
                continue
            if conn.msgtype != "sensor_msgs/msg/Image":
                h.update(raw)
                continue
            m = reader.deserialize(raw, conn.msgtype)
            h.update(f"{m.header.stamp.sec}.{m.header.stamp.nanosec} {m.header.frame_id} {m.height}x{m.width} "
                     f"{m.encoding} {m.is_bigendian} {m.step} {len(m.data)}".encode())
    return h.hexdigest()


def _record(folder, image_transport: str) -> dict[str, tuple[str, str]]:
    result = record_episodes(folder, episodes=2, seconds=1.0, seed=7, jobs=1, compression="none", progress=False,
                             cell_factory=CellFactory("sorting", SortingCellConfig(width=32, height=24)),
                             image_transport=image_transport)
    return {p.name: (hashlib.sha256(p.read_bytes()).hexdigest(), _without_pixels(p)) for p in result.written}


@pytest.mark.slow
@pytest.mark.parametrize("image_transport", ["raw", "compressed"])
def test_record_writes_the_stored_bytes(tmp_path, image_transport):
    pytest.importorskip("pybullet")
    files, without_pixels = ((FILE_DIGEST, WITHOUT_PIXELS_DIGEST) if image_transport == "raw" else
                             (COMPRESSED_FILE_DIGEST, COMPRESSED_WITHOUT_PIXELS_DIGEST))
    got = _record(tmp_path / "a", image_transport)
    assert _record(tmp_path / "b", image_transport) == got  # a seed gives the same bytes
    assert {name: got[name][0] for name in files} == files, got
    assert {name: got[name][1] for name in without_pixels} == without_pixels, got
