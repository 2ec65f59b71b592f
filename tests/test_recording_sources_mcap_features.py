"""Every valid MCAP layout reads the same: the conformance suite's feature matrix.

A summary need not repeat schemas and channels, chunks need not be indexed, a file
need not have chunks or statistics at all, and records may carry extra bytes; the
reader must give the same frames and streams for all of them.
"""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.geometry import depth_mm_u16_to_m
from hrcdata.recording import Recording, msgdefs
from mcap_builder import Message, build, valid_feature_sets
from rig_bags import camera_info, image, joint_state, ros2_store
from test_recording_support import intrinsics

K = intrinsics(6, 4)
FRAMES = 3
TOPICS = [
    (1, msgdefs.CAMERA_INFO, "/cam/color/camera_info"), (2, msgdefs.IMAGE, "/cam/color/image_raw"),
    (2, msgdefs.IMAGE, "/cam/depth/image_raw"), (3, msgdefs.JOINT_STATE, "/joint_states"),
]


def recording_parts():
    store, rng = ros2_store(), np.random.default_rng(5)
    schemas = [(i, name, "ros2msg", msgdefs.schema_text(name).encode()) for i, name in {(i, n) for i, n, _ in TOPICS}]
    channels = [(cid, sid, topic, "cdr") for cid, (sid, _, topic) in enumerate(TOPICS, start=1)]
    truth, messages = [], []
    for i in range(FRAMES):
        stamp = 10**9 + i * 100_000_000
        rgb = rng.integers(0, 256, (K.height, K.width, 3), dtype=np.uint8)
        depth = rng.integers(0, 3000, (K.height, K.width), dtype=np.uint16)
        truth.append((stamp, rgb, depth))
        for cid, msg, name in (
            (1, camera_info(store, stamp, "cam", K), msgdefs.CAMERA_INFO),
            (2, image(store, stamp, "cam", rgb, "rgb8"), msgdefs.IMAGE),
            (3, image(store, stamp, "cam", depth, "16UC1"), msgdefs.IMAGE),
            (4, joint_state(store, stamp, ["j"], [0.5 * i]), msgdefs.JOINT_STATE),
        ):
            messages.append(Message(cid, stamp + cid, bytes(store.serialize_cdr(msg, name))))
    return sorted(schemas), channels, messages, truth


FEATURE_SETS = valid_feature_sets()


def test_the_matrix_is_the_conformance_suites():
    # 2^8 combinations; 96 index without chunks; 6 have summary offsets and no summary.
    assert len(FEATURE_SETS) == 256 - 96 - 6
    assert frozenset({"ch", "chx", "st"}) in FEATURE_SETS and frozenset({"chx"}) not in FEATURE_SETS


@pytest.mark.parametrize("features", FEATURE_SETS, ids=lambda f: "-".join(sorted(f)) or "plain")
def test_every_layout_reads_the_same(tmp_path, features):
    schemas, channels, messages, truth = recording_parts()
    path = tmp_path / "variant.mcap"
    path.write_bytes(build(features, schemas, channels, messages))
    with Recording(path) as rec:
        assert rec.camera_names == ("cam",) and rec.intrinsics["cam"] == K
        frames = list(rec.frames())
        joints = [j.positions for j in rec.joint_states()]
    assert [f.stamp_ns for f in frames] == [t[0] for t in truth]
    for synced, (_, rgb, depth) in zip(frames, truth):
        np.testing.assert_array_equal(synced["cam"].color, rgb)
        np.testing.assert_array_equal(synced["cam"].depth_m, depth_mm_u16_to_m(depth))
    assert joints == [(0.0,), (0.5,), (1.0,)]
