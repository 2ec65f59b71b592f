"""The assembly cell's glove through the tracker (`perception.assembly.tracked_gloves`):
synthetic glove detections of one camera, fed frame by frame to the tracker the
assembly pass runs, as it feeds them. A one-frame dropout of the glove is bridged by its
points on either side, a glove-coloured blob seen for one frame is not taken for the
human, and a dropout longer than `glove_bridge_s` stays unseen."""

from __future__ import annotations

import numpy as np

from hrcdata.detectors.base import Detection
from hrcdata.detectors.tracking import MultiObjectTracker
from hrcdata.perception.assembly import tracked_gloves
from hrcdata.perception.config import GLOVE_LABEL, PerceptionConfig
from hrcdata.perception.detections import TrackedDetections

STEP_NS = 100_000_000                        # the cell's 10 Hz
GLOVE_EMBEDDING = np.array([1.0, 0.0, 0.0])  # the detections' appearance (no image here)
BLOB_EMBEDDING = np.array([0.0, 1.0, 0.0])


def glove_at(k: int) -> tuple[Detection, np.ndarray]:
    """The human's glove in frame k: a box drifting 2 px a frame, its base-frame point 1 cm a frame."""
    box = (100.0 + 2 * k, 80.0, 140.0 + 2 * k, 120.0)
    return Detection(box, 0.9, GLOVE_LABEL, GLOVE_EMBEDDING), np.array([0.3 + 0.01 * k, -0.2, 0.1])


BLOB = (Detection((250.0, 190.0, 280.0, 220.0), 0.8, GLOVE_LABEL, BLOB_EMBEDDING), np.array([0.8, 0.4, 0.05]))


def run(frames: int, dropped: set[int], blob_at: set[int], bridge_s: float = 0.35):
    config = PerceptionConfig()
    trackers = {"cam": MultiObjectTracker(config.tracker, report_tentative=config.report_tentative)}
    stamps, rows = [], []
    for k in range(frames):
        stamp = 1_000_000_000 + k * STEP_NS
        stamps.append(stamp)
        seen = ([] if k in dropped else [glove_at(k)]) + ([BLOB] if k in blob_at else [])
        detections = [d for d, _ in seen]
        points = np.array([p for _, p in seen]).reshape(-1, 3)
        tracked = trackers["cam"].update(detections, stamp)
        rows.append(TrackedDetections.of_frame(tracked, detections, points, "cam", stamp, stamp, keep_embeddings=True))
    return tracked_gloves(rows, trackers, stamps, config, bridge_s)


def test_a_one_frame_dropout_is_bridged_and_a_one_frame_blob_ignored():
    gloves = run(14, dropped={6}, blob_at={9})
    for k, glove in enumerate(gloves):
        assert glove is not None, k
        # frame 6 (no detection) between frames 5 and 7: the point half-way; frame 9 the
        # glove's own point, the blob's not in its median.
        np.testing.assert_allclose(glove, glove_at(k)[1], atol=1e-9)
    # The glove's first frames, before its track was confirmed, are the glove too.
    np.testing.assert_allclose(gloves[0], glove_at(0)[1])


def test_a_blob_alone_is_never_the_glove_and_a_long_dropout_stays_unseen():
    alone = run(6, dropped=set(range(6)), blob_at={2})
    assert all(g is None for g in alone)
    gloves = run(16, dropped={6, 7, 8, 9}, blob_at=set())   # 0.5 s between frames 5 and 10
    assert [k for k, g in enumerate(gloves) if g is None] == [6, 7, 8, 9]
    np.testing.assert_allclose(gloves[10], glove_at(10)[1])
